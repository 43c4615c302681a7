"""A streaming MCAP recorder with the topic layout of ``orchardnav run --bag``.

:class:`StreamRecorder` is a :class:`~orchardnav.io.bagwriter.BagWriter` (same typestore,
topic names and message builders) that writes each message as it comes through
``rosbags.rosbag2.Writer`` instead of collecting them: a long session does not grow in
memory. Messages are written in arrival order (the node's clock is monotonic, so that is
time order). Inputs that came over DDS are written as the CDR bytes received
(:meth:`raw`).

While recording, the bag is a ROS 2 bag directory ``<stem>.recording/`` next to the
target; :meth:`close` moves its MCAP file to the target (``FILE.mcap``) — a recording cut
by a crash stays in that directory. Rotation (``max_bytes``, ``max_seconds``): the
current file is closed and the next one starts as ``<stem>_001.mcap``, ``_002``, ...;
each file begins with the ``/orchardnav/meta`` JSON and the path, so each one replays on
its own.
"""

from __future__ import annotations

import os
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

from orchardnav.errors import UserError
from orchardnav.io.bagwriter import BagWriter, _ns


class StreamRecorder(BagWriter):
    """Writes as it goes; rotates by size [bytes] or time [s] (0: never)."""

    def __init__(
        self,
        path: str | os.PathLike[str],
        overwrite: bool = False,
        max_bytes: float = 0.0,
        max_seconds: float = 0.0,
        on_rotate: Callable[[StreamRecorder], None] | None = None,
    ) -> None:
        target = Path(path)
        if target.suffix != ".mcap":
            raise UserError(f"--record {target}: the recording must be a .mcap file")
        super().__init__(target, overwrite=overwrite)
        self.base = target
        self.max_bytes = float(max_bytes)
        self.max_seconds = float(max_seconds)
        self.on_rotate = on_rotate
        self.index = 0
        self.files: list[Path] = []
        self.count = 0
        self._writer: Any = None
        self._conns: dict[str, Any] = {}
        self._t0: int | None = None
        self._since_check = 0
        self._open()

    # --- files ----------------------------------------------------------------------
    def _target(self) -> Path:
        b = self.base
        return b if self.index == 0 else b.with_name(f"{b.stem}_{self.index:03d}.mcap")

    def _open(self) -> None:
        from rosbags.rosbag2 import StoragePlugin, Writer

        target = self._target()
        if target.exists() and not self.overwrite and self.index > 0:
            raise UserError(f"{target}: exists already (not overwriting)")
        self._dir = target.with_name(f"{target.stem}.recording")
        if self._dir.exists():
            shutil.rmtree(self._dir)
        self._writer = Writer(
            self._dir, version=Writer.VERSION_LATEST, storage_plugin=StoragePlugin.MCAP
        )
        self._writer.open()
        self._conns = {}
        self._t0 = None
        self.path = target

    def _finish(self) -> Path:
        self._writer.close()
        target = self._target()
        if target.exists():
            target.unlink()
        (self._dir / f"{self._dir.name}.mcap").replace(target)
        shutil.rmtree(self._dir, ignore_errors=True)
        self.files.append(target)
        return target

    def rotate(self) -> None:
        """Close the current file and start the next one."""
        self._finish()
        self.index += 1
        self._open()
        if self.on_rotate is not None:
            self.on_rotate(self)

    # --- messages -------------------------------------------------------------------
    def _add(self, topic: str, msgtype: str, t: float, msg: Any) -> None:
        self.raw(topic, msgtype, t, bytes(self.ts.serialize_cdr(msg, msgtype)))

    def raw(self, topic: str, msgtype: str, t: float, data: bytes) -> None:
        """Write CDR bytes ``data`` of ``msgtype`` on ``topic`` at node time ``t`` [s]."""
        known = self._types.setdefault(topic, msgtype)
        if known != msgtype:
            raise ValueError(f"topic {topic} already has type {known}")
        ns = _ns(t)
        if self._t0 is None:
            self._t0 = ns
        elif self._rotate_due(ns):
            self.rotate()
            self._t0 = ns
        conn = self._conns.get(topic)
        if conn is None:
            conn = self._conns[topic] = self._writer.add_connection(
                topic, msgtype, typestore=self.ts
            )
        self._writer.write(conn, ns, data)
        self.count += 1

    def _rotate_due(self, ns: int) -> bool:
        if (
            self.max_seconds > 0
            and self._t0 is not None
            and ns - self._t0 >= self.max_seconds * 1e9
        ):
            return True
        if self.max_bytes > 0:
            self._since_check += 1
            if self._since_check >= 50:
                self._since_check = 0
                size = sum(f.stat().st_size for f in self._dir.glob("*.mcap"))
                return size >= self.max_bytes
        return False

    def close(self) -> Path:
        """Finish the current file; returns it (all files: :attr:`files`)."""
        if self._writer is None:
            return self.path
        out = self._finish()
        self._writer = None
        return out

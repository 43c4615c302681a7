"""A reader thread with a stop flag, a clock and reconnect back-off: the base of the
vehicle links that only deliver inputs (:class:`orchardnav.node.links.VehicleLink`)."""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

from orchardnav.node.events import Bad, Link

Emit = Callable[[Any], None]
Clock = Callable[[], float]


class Backoff:
    """Reconnect delays [s]: ``first``, doubling up to ``cap``; :meth:`reset` on success."""

    def __init__(self, first: float = 0.2, cap: float = 5.0) -> None:
        self.first, self.cap = float(first), float(cap)
        self.delay = self.first

    def next(self) -> float:
        d = self.delay
        self.delay = min(self.cap, self.delay * 2.0)
        return d

    def reset(self) -> None:
        self.delay = self.first


class OutputsNone:
    """No-op outputs for a link that only delivers inputs (mixin)."""

    def command(self, t: float, left: float, right: float, v: float, w: float) -> None:
        return None

    def odometry(self, t: float, x: float, y: float, yaw: float, cov: Any) -> None:
        return None

    def path(self, t: float, path: Any) -> None:
        return None

    def diagnostics(self, t: float, level: int, message: str, values: dict[str, str]) -> None:
        return None


class ReaderThread(OutputsNone, threading.Thread):
    """Base of the transports' threads: ``emit`` puts an event on the node's queue,
    ``clock()`` is the node's clock [s], ``stopping`` is set to end the thread."""

    def __init__(self, name: str, emit: Emit, clock: Clock) -> None:
        super().__init__(name=f"orchardnav-{name}", daemon=True)
        self.source = name
        self.emit = emit
        self.clock = clock
        self.stopping = threading.Event()
        self.backoff = Backoff()

    def stop(self) -> None:
        self.stopping.set()

    def close(self) -> None:
        """Wait (up to 2 s) for the thread to end."""
        if self.is_alive():
            self.join(2.0)

    def wait_retry(self) -> None:
        """Sleep the next back-off delay (returns early when stopping)."""
        self.stopping.wait(self.backoff.next())


class StreamReader(ReaderThread):
    """A reader thread of a byte stream that reconnects with back-off: a subclass gives
    :meth:`_open` (the connection and a detail for the ``Link`` event), :meth:`_recv`
    and a ``decoder`` (``feed(data, t)``, ``poll(t)``, ``close()`` -> events). Emits
    ``Link`` up/down, ``Bad`` ``connect_failed`` and ``disconnects``; flushes the decoder on
    every disconnect."""

    #: Errors of :meth:`_open` that mean "not reachable now, retry".
    open_errors: tuple[type[BaseException], ...] = (OSError,)
    decoder: Any

    def _open(self) -> tuple[Any, str]:
        raise NotImplementedError

    def _recv(self, conn: Any) -> bytes | None:
        """The next bytes (``b""``: none within the timeout; None: the connection is over)."""
        raise NotImplementedError

    def run(self) -> None:
        while not self.stopping.is_set():
            try:
                conn, detail = self._open()
            except self.open_errors as exc:
                self.emit(Bad(self.clock(), self.source, "connect_failed"))
                self.emit(Link(self.clock(), self.source, False, str(exc)))
                self.wait_retry()
                continue
            self.backoff.reset()
            self.emit(Link(self.clock(), self.source, True, detail))
            try:
                self._pump(conn)
            finally:
                try:
                    conn.close()
                except OSError:
                    pass
            for ev in self.decoder.close():
                self.emit(ev)
            if not self.stopping.is_set():
                self.emit(Bad(self.clock(), self.source, "disconnects"))
                self.emit(Link(self.clock(), self.source, False, "disconnected"))
                self.wait_retry()

    def _pump(self, conn: Any) -> None:
        while not self.stopping.is_set():
            data = self._recv(conn)
            if data is None:
                return
            t = self.clock()
            events = self.decoder.feed(data, t) if data else []
            for ev in events + self.decoder.poll(t):
                self.emit(ev)

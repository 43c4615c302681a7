"""ROS 2 over DDS without ROS 2: the ``cyclonedds`` wheel carries rosbags' CDR bytes.

One source of message types: rosbags' typestore for the chosen distro (Humble, Jazzy,
Kilted). From its field definitions :func:`idl_type` builds a Cyclone IDL struct with the
ROS 2 wire name (``<pkg>::msg::dds_::<Type>_``, ``@final`` = XCDR1); that struct only
registers the topic (name, type name, type information). Samples are never converted
through it: a writer sends ``Typestore.serialize_cdr`` bytes as they are and a reader
takes raw CDR bytes and decodes them with ``Typestore.deserialize_cdr`` (specification §11
measured the bytes to be equal). Topic names are ``rt/<namespace>/<name>``.

:func:`cyclone_xml` builds the participant's configuration from the node's ``[dds]``
table: the network interfaces it may use, multicast on or off, unicast peers and the
number of participants to probe. The node puts it in ``CYCLONEDDS_URI`` before the
domain is created, so the participant never strays beyond what the parameter file says.

Never ``take()`` on a ``BuiltinTopicDcpsPublication`` reader (cyclonedds 11.0.1 segfaults
once a publication is discovered).
"""

from __future__ import annotations

import math
import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any
from xml.sax.saxutils import escape

DISTROS = {"humble": "ROS2_HUMBLE", "jazzy": "ROS2_JAZZY", "kilted": "ROS2_KILTED"}


def typestore(distro: str) -> Any:
    """rosbags' typestore of a ROS 2 distro (``humble``, ``jazzy``, ``kilted``)."""
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(getattr(Stores, DISTROS[distro]))


def cyclone_xml(
    interfaces: list[str],
    multicast: bool = False,
    peers: list[str] | None = None,
    max_participants: int = 20,
) -> str:
    """A CYCLONEDDS_URI document: only ``interfaces`` (addresses or names), multicast
    (discovery and data) on or off, unicast discovery of ``peers`` (addresses)."""
    ifs = "".join(
        f'<NetworkInterface address="{escape(i)}"/>'
        if any(c.isdigit() for c in i.split(".")[0]) or ":" in i
        else f'<NetworkInterface name="{escape(i)}"/>'
        for i in interfaces
    )
    ps = "".join(f'<Peer Address="{escape(p)}"/>' for p in (peers or []))
    return (
        '<CycloneDDS><Domain Id="any"><General>'
        f"<Interfaces>{ifs}</Interfaces>"
        f"<AllowMulticast>{'true' if multicast else 'false'}</AllowMulticast>"
        "</General><Discovery>"
        "<ParticipantIndex>auto</ParticipantIndex>"
        f"<MaxAutoParticipantIndex>{int(max_participants)}</MaxAutoParticipantIndex>"
        f"<Peers>{ps}</Peers>"
        "</Discovery></Domain></CycloneDDS>"
    )


def loopback_xml() -> str:
    """127.0.0.1 only, multicast off: what every test uses (specification §11)."""
    return cyclone_xml(["127.0.0.1"], False, ["127.0.0.1"])


_IDL_CACHE: dict[tuple[int, str], Any] = {}


def idl_type(ts: Any, name: str) -> Any:
    """A Cyclone IDL struct for the ROS message ``name`` of typestore ``ts``."""
    from cyclonedds.idl import make_idl_struct
    from cyclonedds.idl import types as t
    from rosbags.typesys.store import Nodetype

    key = (id(ts), name)
    if key in _IDL_CACHE:
        return _IDL_CACHE[key]
    base = {
        "bool": bool, "int8": t.int8, "uint8": t.uint8, "byte": t.uint8, "char": t.uint8,
        "int16": t.int16, "uint16": t.uint16, "int32": t.int32, "uint32": t.uint32,
        "int64": t.int64, "uint64": t.uint64, "float32": t.float32, "float64": t.float64,
        "string": str,
    }  # fmt: skip

    def conv(desc: Any) -> Any:
        kind, rest = desc
        if kind == Nodetype.BASE:
            b, bound = rest
            if b == "string" and bound:
                return t.bounded_str[bound]
            return base[b]
        if kind == Nodetype.NAME:
            return idl_type(ts, rest)
        if kind == Nodetype.ARRAY:
            return t.array[conv(rest[0]), rest[1]]
        if kind == Nodetype.SEQUENCE:
            return t.sequence[conv(rest[0]), rest[1]] if rest[1] else t.sequence[conv(rest[0])]
        raise ValueError(f"{name}: unsupported field {desc!r}")

    _, fields = ts.fielddefs[name]
    members = {n: conv(d) for n, d in fields} or {"structure_needs_at_least_one_member": t.uint8}
    pkg, _, typ = name.split("/")
    cls = make_idl_struct(f"{pkg}_{typ}_", f"{pkg}::msg::dds_::{typ}_", members)
    _IDL_CACHE[key] = cls
    return cls


def topic_name(namespace: str, name: str) -> str:
    """``rt/<namespace>/<name>`` (relative names take the namespace; ``/x`` does not)."""
    if name.startswith("/"):
        return "rt" + name
    ns = namespace.strip("/")
    return f"rt/{ns}/{name}" if ns else f"rt/{name}"


@dataclass
class Received:
    """One raw sample: ROS topic name (relative), type, CDR bytes, source timestamp [s],
    the writer's GUID (hex; empty when unknown)."""

    topic: str
    msgtype: str
    raw: bytes
    source_time: float
    writer: str


class DdsBus:
    """One DDS participant: raw-CDR writers and readers (a reader thread per bus)."""

    def __init__(
        self,
        distro: str = "humble",
        domain_id: int = 0,
        namespace: str = "",
        xml: str | None = None,
    ) -> None:
        if xml is not None:
            os.environ["CYCLONEDDS_URI"] = xml
        from cyclonedds.domain import DomainParticipant

        self.ts = typestore(distro)
        self.namespace = namespace
        self.dp = DomainParticipant(int(domain_id))
        self._topics: dict[str, Any] = {}
        self._writers: dict[str, Any] = {}
        self._readers: list[tuple[Any, str, str]] = []
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._guids: dict[int, str] = {}  # publication handle -> writer GUID

    def _topic(self, name: str, msgtype: str) -> Any:
        from cyclonedds.topic import Topic

        full = topic_name(self.namespace, name)
        if full not in self._topics:
            self._topics[full] = Topic(self.dp, full, idl_type(self.ts, msgtype))
        return self._topics[full]

    @staticmethod
    def qos(kind: str) -> Any:
        """``reliable`` (volatile, depth 10), ``best_effort`` (depth 10) or ``latched``
        (reliable, transient-local, depth 1)."""
        from cyclonedds.qos import Policy, Qos

        if kind == "latched":
            return Qos(
                Policy.Reliability.Reliable(max_blocking_time=100_000_000),
                Policy.Durability.TransientLocal,
                Policy.History.KeepLast(1),
            )
        if kind == "best_effort":
            return Qos(Policy.Reliability.BestEffort, Policy.History.KeepLast(10))
        return Qos(
            Policy.Reliability.Reliable(max_blocking_time=100_000_000),
            Policy.Durability.Volatile,
            Policy.History.KeepLast(10),
        )

    def add_writer(self, name: str, msgtype: str, qos: str = "reliable") -> None:
        from cyclonedds.pub import DataWriter

        self._writers[name] = (
            DataWriter(self.dp, self._topic(name, msgtype), self.qos(qos)),
            msgtype,
        )

    def publish(self, name: str, msg: Any) -> bytes:
        """Serialise ``msg`` (a typestore message) and write it; returns the CDR bytes."""
        _, msgtype = self._writers[name]
        raw = bytes(self.ts.serialize_cdr(msg, msgtype))
        self.publish_raw(name, raw)
        return raw

    def publish_raw(self, name: str, raw: bytes) -> None:
        from cyclonedds._clayer import ddspy_write

        w, _ = self._writers[name]
        ret = ddspy_write(w._ref, raw.ljust((len(raw) + 3) & ~3, b"\0"))
        if ret < 0:
            raise OSError(f"DDS write on {name} failed ({ret})")

    def flush(self, timeout: float = 1.0) -> bool:
        """Wait until every matched reliable reader acknowledged what the writers wrote, for
        at most ``timeout`` [s] in all (best-effort readers need no acknowledgement);
        True when all did."""
        from cyclonedds.util import duration

        end = time.monotonic() + timeout
        ok = True
        for w, _ in self._writers.values():
            left = max(0.0, end - time.monotonic())
            ok = bool(w.wait_for_acks(duration(seconds=left))) and ok
        return ok

    def add_reader(self, name: str, msgtype: str, qos: str = "best_effort") -> None:
        from cyclonedds.sub import DataReader

        self._readers.append(
            (DataReader(self.dp, self._topic(name, msgtype), self.qos(qos)), name, msgtype)
        )

    def decode(self, msgtype: str, raw: bytes) -> Any:
        return self.ts.deserialize_cdr(raw, msgtype)

    def _attach(self) -> Any:
        """The waitset over every reader (made once)."""
        from cyclonedds.core import InstanceState, ReadCondition, SampleState, ViewState, WaitSet

        if getattr(self, "_ws", None) is None:
            self._mask = SampleState.Any | ViewState.Any | InstanceState.Any
            ws = WaitSet(self.dp)
            conds = [ReadCondition(r, self._mask) for r, _, _ in self._readers]
            for c in conds:
                ws.attach(c)
            self._ws = (ws, conds)
        return self._ws[0]

    def _take_pass(self) -> list[tuple[int, int, Received]]:
        from cyclonedds._clayer import ddspy_take

        out = []
        for r, name, msgtype in self._readers:
            got = ddspy_take(r._ref, self._mask, 64)
            if isinstance(got, int):
                continue
            for data, info in got:
                if not info.valid_data:
                    continue
                st = getattr(info, "source_timestamp", 0) or 0
                rec = Received(name, msgtype, bytes(data), st * 1e-9, self._writer(r, info))
                out.append((st, len(out), rec))
        return out

    def take_ordered(self) -> list[Received]:
        """Every sample waiting, in the order it was written (source time stamp), not
        reader by reader: passes are taken until one finds nothing (so a sample written
        before one already taken cannot be left for a later wake-up), then sorted. A
        simulator's encoders, GNSS and clock of one period thus arrive in its order."""
        batch = self._take_pass()
        for _ in range(50):
            if not batch or not (more := self._take_pass()):
                break
            batch += [(st, len(batch) + i, rec) for i, (st, _, rec) in enumerate(more)]
        batch.sort(key=lambda b: (b[0], b[1]))
        return [rec for _, _, rec in batch]

    def wait_take(self, timeout: float) -> list[Received]:
        """Wait up to ``timeout`` [s] for data, then :meth:`take_ordered` (no thread: for a
        caller that polls, such as the simulated vehicle)."""
        ws = self._attach()
        if timeout > 0:
            ws.wait(int(timeout * 1e9))
        return self.take_ordered()

    def start(self, on_sample: Callable[[Received], None], period: float = 0.02) -> None:
        """Start the reader thread: ``on_sample`` for every sample taken (in write order)."""
        ws = self._attach()

        def loop() -> None:
            while not self._stop.is_set():
                ws.wait(int(period * 1e9))
                for rec in self.take_ordered():
                    on_sample(rec)

        self._thread = threading.Thread(target=loop, name="orchardnav-dds", daemon=True)
        self._thread.start()

    def _writer(self, reader: Any, info: Any) -> str:
        """The writer's GUID, looked up once per publication handle (the lookup costs
        ~0.25 ms: per sample it was most of the node's receive time)."""
        h = getattr(info, "publication_handle", None)
        if not h:
            return ""
        cache = self._guids
        if h in cache:
            return cache[h]
        try:
            ep = reader.get_matched_publication_data(h)
        except Exception:  # not matched any more
            return ""
        guid = str(getattr(ep, "key", "")) if ep is not None else ""
        if guid:
            cache[h] = guid
        return guid

    def close(self) -> None:
        """Stop the reader thread, then delete the entities in order (children first):
        left to the garbage collector at interpreter exit, Cyclone can deadlock."""
        import gc

        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        ws = getattr(self, "_ws", None)
        if ws is not None:
            for c in ws[1]:
                ws[0].detach(c)
            self._ws = None
            del ws
        self._writers.clear()
        self._readers.clear()
        self._topics.clear()
        self.dp = None
        gc.collect()


def stamp_seconds(header: Any) -> float:
    """A ROS header stamp [s] (NaN when zero)."""
    s = float(header.stamp.sec) + float(header.stamp.nanosec) * 1e-9
    return s if s > 0 else math.nan

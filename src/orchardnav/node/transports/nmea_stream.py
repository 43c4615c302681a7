"""Live NMEA 0183 (and UBX interleaved, as u-blox ports send) from a byte stream.

:class:`StreamDecoder` is fed bytes as they arrive and resynchronises on garbage: a
sentence runs from ``$`` to CR/LF, a UBX frame from ``0xB5 0x62`` over its length field
and Fletcher checksum; bytes that are neither are counted (``garbage_bytes``), as are
sentences with bad checksums or fields (``checksum``, ``malformed``, ``bad_field``; the
per-sentence parsing is :mod:`orchardnav.io.nmea`'s). Never raises on data.

Epochs: sentences are grouped by their UTC time of day like the file reader does;
untimed sentences (HDT, THS, VTG) join the current epoch. An epoch is complete when a
sentence of another time arrives or when the stream has been idle for ``idle`` [s] (the
receiver's burst is over); it is stamped with the node-clock time its first sentence
arrived. UBX: NAV-PVT (position, fix, hAcc) and NAV-RELPOSNED (heading) by iTOW.

:class:`StreamSource` reads ``tcp://HOST:PORT`` (a plain socket) or any pyserial URL
(``serial:///dev/ttyUSB0?baud=115200``, ``socket://``, ``loop://``) in a thread and
reconnects with back-off when the receiver disconnects.
"""

from __future__ import annotations

import math
import socket
import urllib.parse
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

from orchardnav.errors import UserError
from orchardnav.node.events import Bad, GnssEpoch, Link
from orchardnav.node.transports.base import Clock, Emit, ReaderThread

SYNC = b"\xb5\x62"
MAX_SENTENCE = 256  # NMEA says 82; proprietary sentences run longer
MAX_UBX = 8192


@dataclass
class _Pending:
    key: tuple[str, float]
    t: float
    pos: dict[str, tuple[float, float, float, int, int, float]] = field(default_factory=dict)
    h_acc: float = math.nan
    headings: dict[str, float] = field(default_factory=dict)
    heading_acc: float = math.nan


class StreamDecoder:
    """Bytes in, :class:`GnssEpoch` / :class:`Bad` events out (see the module docstring)."""

    def __init__(self, source: str, idle: float = 0.05) -> None:
        self.source = source
        self.idle = float(idle)
        self.buf = bytearray()
        self.counts: Counter[str] = Counter()
        self.pending: _Pending | None = None
        self.t_last = math.nan

    # --- framing --------------------------------------------------------------------
    def feed(self, data: bytes, t: float) -> list[Any]:
        """Take ``data`` that arrived at node time ``t`` [s]; returns complete epochs and
        bad-input counts."""
        out: list[Any] = []
        self.buf += data
        self.t_last = t
        buf = self.buf
        while buf:
            i_n = buf.find(b"$")
            i_u = buf.find(SYNC)
            starts = [i for i in (i_n, i_u) if i >= 0]
            if not starts:
                keep = 1 if buf[-1:] == SYNC[:1] else 0
                junk = bytes(buf[: len(buf) - keep]).strip(b"\r\n")
                self._bad(out, t, "garbage_bytes", len(junk))
                del buf[: len(buf) - keep]
                break
            i = min(starts)
            if i > 0:
                junk = bytes(buf[:i]).strip(b"\r\n")
                if junk:
                    self._bad(out, t, "garbage_bytes", len(junk))
                del buf[:i]
            if buf[:1] == b"$":
                end = -1
                for j, c in enumerate(buf[: MAX_SENTENCE + 2]):
                    if c in (10, 13):
                        end = j
                        break
                    if j > 0 and c in (0x24, 0xB5):  # a new start inside: this one is cut
                        end = j
                        break
                if end < 0:
                    if len(buf) > MAX_SENTENCE:
                        self._bad(out, t, "too_long", 1)
                        del buf[:1]
                        continue
                    break  # wait for the rest
                line = bytes(buf[:end])
                del buf[:end]
                self._sentence(line, t, out)
            else:
                if len(buf) < 8:
                    break
                n = buf[4] | (buf[5] << 8)
                if n > MAX_UBX:
                    self._bad(out, t, "ubx_garbage", 1)
                    del buf[:2]
                    continue
                if len(buf) < n + 8:
                    break
                frame = bytes(buf[: n + 8])
                from pyubx2.ubxhelpers import calc_checksum

                if calc_checksum(frame[2:-2]) != frame[-2:]:
                    self._bad(out, t, "ubx_checksum", 1)
                    del buf[:2]
                    continue
                del buf[: n + 8]
                self._ubx(frame, t, out)
        return out

    def poll(self, t: float) -> list[Any]:
        """Flush the pending epoch when the stream has been idle for ``idle`` [s]."""
        if self.pending is not None and t - self.t_last >= self.idle:
            return self._flush()
        return []

    def close(self) -> list[Any]:
        """Flush what is pending (end of stream / disconnect)."""
        self.buf.clear()
        return self._flush() if self.pending is not None else []

    def _bad(self, out: list[Any], t: float, reason: str, n: int) -> None:
        if n > 0:
            self.counts[reason] += n
            out.append(Bad(t, self.source, reason, n))

    # --- NMEA -----------------------------------------------------------------------
    def _sentence(self, line: bytes, t: float, out: list[Any]) -> None:
        from orchardnav.io import nmea as N

        line = line.strip()
        if not N._PRINTABLE.match(line):
            self._bad(out, t, "non_ascii", 1)
            return
        how, stype, fields_ = N._decode(line.decode("ascii"))
        if how is None or fields_ is None:
            if not stype.startswith("unused"):
                self._bad(out, t, stype, 1)
            else:
                self.counts[stype] += 1
            return
        parser = N._TALKER[stype] if how == "talker" else N._PROPRIETARY[(stype[:3], stype[3:])]
        try:
            obs = parser(fields_)
        except (ValueError, TypeError, IndexError, OverflowError):
            self._bad(out, t, "bad_field", 1)
            return
        self.counts["sentences"] += 1
        if obs.tod is not None:
            key = ("nmea", round(obs.tod, 3))
            if self.pending is not None and self.pending.key != key:
                out.extend(self._flush())
            if self.pending is None:
                self.pending = _Pending(key, t)
        elif self.pending is None:
            self.counts["no_epoch"] += 1
            return
        ep = self.pending
        if obs.pos is not None:
            ep.pos.setdefault(obs.kind, obs.pos)
        if math.isfinite(obs.h_acc) and not math.isfinite(ep.h_acc):
            ep.h_acc = obs.h_acc
        if obs.heading_deg is not None:
            ep.headings.setdefault(obs.kind, obs.heading_deg)

    # --- UBX ------------------------------------------------------------------------
    def _ubx(self, frame: bytes, t: float, out: list[Any]) -> None:
        from pyubx2 import UBXReader

        from orchardnav.io.ubx import pvt_fix_type

        try:
            msg = UBXReader.parse(frame)
        except Exception:  # pyubx2 raises its own error types on odd payloads
            self._bad(out, t, "ubx_malformed", 1)
            return
        ident = getattr(msg, "identity", "")
        if ident not in ("NAV-PVT", "NAV-RELPOSNED"):
            self.counts[f"unused:{ident}"] += 1
            return
        self.counts["ubx"] += 1
        key = ("ubx", float(getattr(msg, "iTOW", -1)))
        if self.pending is not None and self.pending.key != key:
            out.extend(self._flush())
        if self.pending is None:
            self.pending = _Pending(key, t)
        ep = self.pending
        if ident == "NAV-PVT":
            fix = pvt_fix_type(
                int(msg.fixType), int(msg.gnssFixOk), int(msg.diffSoln), int(msg.carrSoln)
            )
            if int(getattr(msg, "invalidLlh", 0)):
                fix = 0
            pos = (
                float(msg.lat),
                float(msg.lon),
                float(msg.height) / 1000.0,
                int(fix),
                -1,
                math.nan,
            )
            ep.pos.setdefault("PVT", pos)
            ep.h_acc = float(msg.hAcc) / 1000.0
        elif (
            int(getattr(msg, "relPosHeadingValid", 0))
            and int(getattr(msg, "relPosValid", 0))
            and int(getattr(msg, "carrSoln", 0)) in (1, 2)
            and hasattr(msg, "relPosHeading")
        ):
            ep.headings.setdefault("RELPOSNED", float(msg.relPosHeading))
            ep.heading_acc = math.radians(float(msg.accHeading))

    # --- epochs ---------------------------------------------------------------------
    def _flush(self) -> list[Any]:
        from orchardnav.geometry.frames import azimuth_deg_to_yaw
        from orchardnav.io.nmea import HDOP_SIGMA_M, HEADING_SOURCES
        from orchardnav.sensors.fix import FixType

        ep, self.pending = self.pending, None
        if ep is None or not (ep.pos or ep.headings):
            return []
        e = GnssEpoch(ep.t, self.source, rx_time=ep.key[1])
        for k in ("PVT", "GGA", "GNS", "RMC", "GLL"):
            if k in ep.pos:
                lat, lon, h, f, _, hdop = ep.pos[k]
                ok = math.isfinite(lat) and math.isfinite(lon)
                e.lat, e.lon, e.height = lat, lon, h
                e.fix = int(f) if ok else int(FixType.NONE)
                if math.isfinite(ep.h_acc):
                    e.h_acc = ep.h_acc
                elif e.fix > FixType.NONE and math.isfinite(hdop):
                    e.h_acc = hdop * HDOP_SIGMA_M[FixType(e.fix)]
                break
        for k in ("RELPOSNED", *HEADING_SOURCES):
            if k in ep.headings:
                e.heading = float(azimuth_deg_to_yaw(ep.headings[k]))
                e.heading_acc = ep.heading_acc
                break
        self.counts["epochs"] += 1
        return [e]


def parse_url(url: str) -> tuple[str, str, int, dict[str, str]]:
    """(scheme, host, port, query) of ``tcp://``, ``gpsd://``, ``serial://`` URLs."""
    u = urllib.parse.urlsplit(url)
    q = dict(urllib.parse.parse_qsl(u.query))
    try:
        port = u.port or 0
    except ValueError as exc:
        raise UserError(f"bad port in {url!r}") from exc
    return u.scheme, u.hostname or "", port, q


class StreamSource(ReaderThread):
    """Reads a receiver stream (``tcp://HOST:PORT`` or a pyserial URL) into events;
    reconnects with back-off; counts disconnects (``disconnects``)."""

    def __init__(
        self, url: str, emit: Emit, clock: Clock, idle: float = 0.05, name: str = "gnss"
    ) -> None:
        super().__init__(name, emit, clock)
        self.url = url
        self.decoder = StreamDecoder(name, idle)
        self.idle = idle

    def _open(self) -> Any:
        scheme, host, port, q = parse_url(self.url)
        if scheme == "tcp":
            s = socket.create_connection((host, port), timeout=2.0)
            s.settimeout(self.idle / 2.0)
            return s
        import serial

        if scheme == "serial":
            dev = self.url.split("://", 1)[1].split("?", 1)[0]
            baud = int(q.get("baud", q.get("baudrate", "115200")))
            return serial.Serial(dev, baudrate=baud, timeout=self.idle / 2.0)
        return serial.serial_for_url(self.url, timeout=self.idle / 2.0)

    def run(self) -> None:
        while not self.stopping.is_set():
            try:
                conn = self._open()
            except (OSError, ValueError, ImportError) as exc:
                self.emit(Bad(self.clock(), self.source, "connect_failed"))
                self.emit(Link(self.clock(), self.source, False, str(exc)))
                self.wait_retry()
                continue
            self.backoff.reset()
            self.emit(Link(self.clock(), self.source, True, self.url))
            try:
                self._read(conn)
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

    def _read(self, conn: Any) -> None:
        is_sock = isinstance(conn, socket.socket)
        while not self.stopping.is_set():
            try:
                data = conn.recv(4096) if is_sock else conn.read(4096)
                if is_sock and not data:
                    return  # peer closed
            except TimeoutError:
                data = b""
            except OSError:
                return
            except Exception:  # pyserial's SerialException on unplug
                return
            t = self.clock()
            events = self.decoder.feed(data, t) if data else []
            events += self.decoder.poll(t)
            for ev in events:
                self.emit(ev)

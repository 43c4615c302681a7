"""A small gpsd JSON client (``gpsd://HOST:2947``): ``?WATCH`` then TPV and ATT reports.

The PyPI ``gps`` client is broken on Python >= 3.9 (specification §11); gpsd's protocol is
one JSON object per line, so this reads lines. TPV reports of one receiver epoch (gpsd
sends one per NMEA sentence cycle, e.g. after GGA and again after RMC with the same
``time``) are merged: an epoch is complete when a TPV of another ``time`` arrives or the
stream has been idle for ``idle`` [s]; later reports of the same time fill in what the
first lacked (altitude, errors).

TPV -> fix: ``mode`` < 2 -> NONE; ``status`` 2 DGPS, 3 RTK fixed, 4 RTK float, 5/6 dead
reckoning (NONE), else SINGLE. Accuracy: ``eph`` (gpsd's horizontal 95 % figure, metres)
/ 2.45 as the radial 1-sigma, else ``hypot(epx, epy)`` / 2 (epx/epy are 95 % per axis).
ATT -> heading: ``heading`` (true, degrees) -> ENU yaw. Malformed lines, non-finite
numbers and unknown classes are counted, never raised.
"""

from __future__ import annotations

import json
import math
import socket
from typing import Any

from orchardnav.node.events import Bad, GnssEpoch, Heading
from orchardnav.node.transports.base import Clock, Emit, StreamReader

WATCH = b'?WATCH={"enable":true,"json":true};\n'
#: gpsd TPV status -> FixType code
STATUS_TO_FIX = {2: 2, 3: 4, 4: 3, 5: 0, 6: 0}
EPH_95_TO_SIGMA = 2.45  # radial 95 % -> radial 1-sigma (Rayleigh, 2.45 sigma)


def _num(d: dict[str, Any], k: str) -> float:
    v = d.get(k)
    try:
        f = float(v)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return math.nan
    return f if math.isfinite(f) else math.nan


class GpsdDecoder:
    """gpsd JSON lines in, :class:`GnssEpoch` / :class:`Heading` / :class:`Bad` out."""

    def __init__(self, source: str = "gpsd", idle: float = 0.05) -> None:
        self.source = source
        self.idle = float(idle)
        self.buf = bytearray()
        self.pending: GnssEpoch | None = None
        self.pending_time: str | None = None
        self.t_last = math.nan
        self.tpv_with_fix = 0

    def feed(self, data: bytes, t: float) -> list[Any]:
        out: list[Any] = []
        self.buf += data
        self.t_last = t
        while True:
            i = self.buf.find(b"\n")
            if i < 0:
                if len(self.buf) > 65536:
                    out.append(Bad(t, self.source, "too_long"))
                    self.buf.clear()
                break
            line = bytes(self.buf[:i]).strip()
            del self.buf[: i + 1]
            if line:
                self._line(line, t, out)
        return out

    def poll(self, t: float) -> list[Any]:
        if self.pending is not None and t - self.t_last >= self.idle:
            return self._flush()
        return []

    def close(self) -> list[Any]:
        self.buf.clear()
        return self._flush()

    def _flush(self) -> list[Any]:
        ep, self.pending, self.pending_time = self.pending, None, None
        return [ep] if ep is not None else []

    def _line(self, line: bytes, t: float, out: list[Any]) -> None:
        try:
            d = json.loads(line)
        except (ValueError, UnicodeDecodeError):
            out.append(Bad(t, self.source, "malformed"))
            return
        if not isinstance(d, dict):
            out.append(Bad(t, self.source, "malformed"))
            return
        cls = d.get("class")
        if cls == "TPV":
            self._tpv(d, t, out)
        elif cls == "ATT":
            hd = _num(d, "heading")
            if math.isfinite(hd):
                from orchardnav.geometry.frames import azimuth_deg_to_yaw

                out.append(Heading(t, self.source, float(azimuth_deg_to_yaw(hd))))
        elif cls == "ERROR":
            out.append(Bad(t, self.source, "gpsd_error"))

    def _tpv(self, d: dict[str, Any], t: float, out: list[Any]) -> None:
        mode = int(d.get("mode", 0) or 0)
        lat, lon = _num(d, "lat"), _num(d, "lon")
        stamp = str(d.get("time", ""))
        if mode >= 2 and not (math.isfinite(lat) and math.isfinite(lon)):
            out.append(Bad(t, self.source, "non_finite"))
            return
        if mode < 2:
            fix = 0
        else:
            fix = STATUS_TO_FIX.get(int(d.get("status", 1) or 1), 1)
        eph = _num(d, "eph")
        h_acc = eph / EPH_95_TO_SIGMA
        if not math.isfinite(h_acc):
            h_acc = math.hypot(_num(d, "epx"), _num(d, "epy")) / 2.0
        height = _num(d, "altHAE")
        if not math.isfinite(height):
            height = _num(d, "alt")
        if self.pending is not None and stamp and stamp == self.pending_time:
            ep = self.pending  # same epoch: fill in
            if fix and ep.fix == 0:
                ep.fix, ep.lat, ep.lon = fix, lat, lon
            if not math.isfinite(ep.height):
                ep.height = height
            if not math.isfinite(ep.h_acc):
                ep.h_acc = h_acc
            return
        out.extend(self._flush())
        if mode < 2:
            return  # no position: gpsd's "no fix" reports are not epochs
        self.tpv_with_fix += 1
        self.pending = GnssEpoch(t, self.source, lat, lon, height, fix, h_acc)
        self.pending_time = stamp or None


class GpsdSource(StreamReader):
    """Connects to gpsd, sends ``?WATCH``, reads reports; reconnects with back-off."""

    def __init__(self, host: str, port: int, emit: Emit, clock: Clock, idle: float = 0.05) -> None:
        super().__init__("gpsd", emit, clock)
        self.host, self.port = host or "127.0.0.1", port or 2947
        self.decoder = GpsdDecoder("gpsd", idle)
        self.idle = idle

    def _open(self) -> tuple[Any, str]:
        s = socket.create_connection((self.host, self.port), timeout=2.0)
        try:
            s.sendall(WATCH)
            s.settimeout(self.idle / 2.0)
        except OSError:
            s.close()
            raise
        return s, f"{self.host}:{self.port}"

    def _recv(self, conn: Any) -> bytes | None:
        try:
            data = conn.recv(65536)
        except TimeoutError:
            return b""
        except OSError:
            return None
        return data or None


def make(ctx: Any) -> GpsdSource:
    """The ``gpsd`` link of :data:`orchardnav.node.links.LINKS` (``--gnss gpsd://HOST:PORT``)."""
    from orchardnav.node.transports.nmea_stream import parse_url

    _, host, port, _ = parse_url(ctx.cfg.gnss.url)
    return GpsdSource(host, port, ctx.emit, ctx.clock, ctx.cfg.gnss.epoch_idle)

"""The one epoch logic of the GNSS readers, for files and streams alike.

:class:`EpochParts` is what the messages of one epoch said (positions by message kind,
accuracy, headings, speed, date); :func:`epoch_solution` picks the epoch's position,
accuracy and heading from them; :class:`EpochGrouper` groups messages into epochs by
their receiver time. The NMEA file reader (:mod:`orchardnav.io.nmea`), the UBX file
reader (:mod:`orchardnav.io.ubx`) and the byte-fed stream decoder
(:mod:`orchardnav.io.gnss_stream`) all use them; where a file and a stream must differ it
is a parameter here, not a second copy:

* ``merge_apart`` (:class:`EpochGrouper`): a file sees the whole log, so sentences of one
  time that arrive apart (another time between) join the same epoch; a stream cannot wait
  and closes an epoch when a message of another time arrives (or when idle, the
  decoder's :meth:`~orchardnav.io.gnss_stream.GnssDecoder.poll`).
* ``duplicates`` (:meth:`EpochParts.add`): a file counts a second position of the same
  kind in an epoch (``skipped["duplicate:<kind>"]``); a stream keeps the first silently.

:class:`Rollover` unwraps a receiver time that wraps (NMEA time of day at midnight, UBX
iTOW at the end of the GPS week).
"""

from __future__ import annotations

import datetime as _dt
import math
from collections import Counter
from collections.abc import Hashable
from dataclasses import dataclass, field
from typing import Any, NamedTuple

from orchardnav.sensors.fix import FixType

#: A position as a message gives it: lat [deg], lon [deg], height [m], FixType code,
#: satellites (-1 unknown), HDOP (NaN unknown).
Position = tuple[float, float, float, int, int, float]

#: Radial 1-sigma horizontal error [m] at HDOP = 1 per fix type, for ``h_acc`` when the
#: receiver sends no GST. Orders of magnitude of typical receivers, not a calibration.
HDOP_SIGMA_M: dict[FixType, float] = {
    FixType.SINGLE: 2.5,
    FixType.DGPS: 0.7,
    FixType.RTK_FLOAT: 0.3,
    FixType.RTK_FIXED: 0.02,
}


@dataclass
class GnssFix:
    """One receiver epoch as the stream decoder hands it out (and the node's
    :class:`~orchardnav.node.events.GnssEpoch` builds on): time ``t`` [s], the ``source``
    that delivered it, geodetic position [deg, deg, m], FixType code, radial 1-sigma
    ``h_acc`` [m] (NaN unknown), ENU ``heading`` [rad] (NaN none; mounting offset not yet
    applied) with 1-sigma ``heading_acc`` [rad], receiver time ``rx_time`` [s] (NMEA time
    of day, UBX iTOW in ms, gpsd Unix seconds; NaN unknown)."""

    t: float
    source: str = ""
    lat: float = math.nan
    lon: float = math.nan
    height: float = math.nan
    fix: int = 0
    h_acc: float = math.nan
    heading: float = math.nan
    heading_acc: float = math.nan
    rx_time: float = math.nan


@dataclass
class EpochParts:
    """What the messages of one epoch said: ``key`` (its receiver time, as the reader
    groups by), ``t`` [s] (the reader's time of the epoch: its first message's time of day
    in a file, its arrival in a stream), positions by message kind, the first finite
    radial 1-sigma ``h_acc`` [m], headings (true azimuth [deg]) by kind, its 1-sigma
    ``heading_acc`` [rad], (speed [m/s], course [deg]) by kind, the UTC date, and
    ``msgs`` (a reader's raw messages by slot, UBX)."""

    key: Hashable
    t: float
    pos: dict[str, Position] = field(default_factory=dict)
    h_acc: float = math.nan
    headings: dict[str, float] = field(default_factory=dict)
    heading_acc: float = math.nan
    speed: dict[str, tuple[float, float]] = field(default_factory=dict)
    date: _dt.date | None = None
    msgs: dict[str, Any] = field(default_factory=dict)

    def add(
        self,
        kind: str,
        pos: Position | None = None,
        h_acc: float = math.nan,
        heading_deg: float | None = None,
        speed: float = math.nan,
        course_deg: float = math.nan,
        date: _dt.date | None = None,
        duplicates: Counter[str] | None = None,
    ) -> None:
        """Add what one message of ``kind`` said; the first of each kind wins (a second
        position is counted in ``duplicates`` as ``duplicate:<kind>`` when given)."""
        if date is not None and self.date is None:
            self.date = date
        if pos is not None:
            if kind not in self.pos:
                self.pos[kind] = pos
            elif duplicates is not None:
                duplicates[f"duplicate:{kind}"] += 1
        if math.isfinite(speed) or math.isfinite(course_deg):
            self.speed.setdefault(kind, (speed, course_deg))
        if math.isfinite(h_acc) and not math.isfinite(self.h_acc):
            self.h_acc = h_acc
        if heading_deg is not None:
            self.headings.setdefault(kind, heading_deg)

    @property
    def emitted(self) -> bool:
        """True when the epoch has a position message (valid or not) or a valid heading."""
        return bool(self.pos or self.headings)

    def label(self, pos_order: tuple[str, ...], heading_order: tuple[str, ...]) -> str:
        """The position and heading messages of the epoch in order of preference,
        ``"GGA+RMC"``."""
        kinds = [k for k in pos_order if k in self.pos]
        return "+".join(kinds + [k for k in heading_order if k in self.headings])


class EpochSolution(NamedTuple):
    """An epoch's position [deg, deg, m], FixType code, satellites (-1 unknown), HDOP,
    radial 1-sigma ``h_acc`` [m] and heading (true azimuth [deg]; NaN: none)."""

    lat: float
    lon: float
    height: float
    fix: int
    n_sats: int
    hdop: float
    h_acc: float
    heading_deg: float


def epoch_solution(
    parts: EpochParts, pos_order: tuple[str, ...], heading_order: tuple[str, ...]
) -> EpochSolution:
    """One epoch's solution from what its messages said, for the file readers and the
    stream decoder alike: the position of the first of ``pos_order`` present (fix NONE
    without latitude/longitude), ``h_acc`` as given (GST, UBX) or else
    ``HDOP * HDOP_SIGMA_M[fix]``, the heading of the first of ``heading_order`` present."""
    lat = lon = height = hdop = math.nan
    fix, n_sats = int(FixType.NONE), -1
    for k in pos_order:
        if k in parts.pos:
            lat, lon, height, f, n_sats, hdop = parts.pos[k]
            fix = int(f) if math.isfinite(lat) and math.isfinite(lon) else int(FixType.NONE)
            break
    h_acc = parts.h_acc
    if not math.isfinite(h_acc) and fix > FixType.NONE and math.isfinite(hdop):
        h_acc = hdop * HDOP_SIGMA_M[FixType(fix)]
    heading = next((parts.headings[k] for k in heading_order if k in parts.headings), math.nan)
    return EpochSolution(lat, lon, height, fix, n_sats, hdop, h_acc, heading)


class EpochGrouper:
    """Groups messages into :class:`EpochParts` by their ``key`` (receiver time).

    ``merge_apart=True`` (files): every key has one epoch however its messages are spread;
    nothing closes before :meth:`close`. ``merge_apart=False`` (streams): a message of
    another key closes the current epoch (:meth:`timed` returns it). Untimed messages
    join :attr:`current`, the epoch of the latest timed message.
    """

    def __init__(self, merge_apart: bool) -> None:
        self.merge_apart = merge_apart
        self.open: dict[Hashable, EpochParts] = {}
        self.current: EpochParts | None = None

    def timed(self, key: Hashable, t: float) -> tuple[list[EpochParts], EpochParts]:
        """(the epochs this message closes, its epoch) for a message of time ``key`` seen at
        ``t`` [s] (``t`` stamps a new epoch)."""
        closed: list[EpochParts] = []
        if not self.merge_apart and self.current is not None and self.current.key != key:
            closed = self.close()
        ep = self.open.get(key)
        if ep is None:
            ep = self.open[key] = EpochParts(key, t)
        self.current = ep
        return closed, ep

    def close(self) -> list[EpochParts]:
        """Close every open epoch; returns them in the order they were opened."""
        out = list(self.open.values())
        self.open.clear()
        self.current = None
        return out


class Rollover:
    """Unwraps a receiver time of ``period`` (86400 s of a day, a GPS week in ms): a value
    more than half a period below the latest starts the next period, one more than half a
    period above it is a late message of the previous period."""

    def __init__(self, period: float) -> None:
        self.half = period / 2
        self.n = 0
        self.last: float | None = None

    def index(self, value: float) -> int:
        """The period ``value`` belongs to (0 for the first)."""
        if self.last is not None and value < self.last - self.half:
            self.n += 1
            self.last = value
            return self.n
        if self.last is not None and value > self.last + self.half:
            return self.n - 1
        self.last = value
        return self.n


__all__ = [
    "HDOP_SIGMA_M",
    "EpochGrouper",
    "EpochParts",
    "EpochSolution",
    "GnssFix",
    "Position",
    "Rollover",
    "epoch_solution",
]

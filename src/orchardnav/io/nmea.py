"""NMEA 0183 log reader (pynmea2) -> :class:`~orchardnav.io.record.GnssLog`.

Sentences used (any talker: GP, GN, GL, GA, GB, GQ, BD, ...):

* ``GGA`` position, fix quality (:data:`~orchardnav.sensors.fix.GGA_QUALITY_TO_FIX`),
  satellites, HDOP, altitude + geoid separation (= ellipsoidal height; when the
  separation field is empty the altitude is used as sent).
* ``GNS`` like GGA (used when the epoch has no GGA); the best per-constellation mode
  character gives the fix.
* ``RMC`` UTC date; position and fix (mode indicator) only when the epoch has no
  GGA/GNS; speed and course.
* ``GLL`` position and fix (mode indicator) when the epoch has no GGA/GNS/RMC.
* ``VTG`` speed and course over ground (preferred over RMC's).
* ``GST`` latitude/longitude error sigmas -> ``h_acc = hypot(sigma_lat, sigma_lon)``.
* ``ZDA`` UTC date.
* Heading (true azimuth in degrees, converted to ENU yaw with
  :func:`~orchardnav.geometry.frames.azimuth_deg_to_yaw`), in this order of preference
  when an epoch has several: ``THS`` (mode ``A`` only), ``HDT`` (non-empty),
  ``HPR`` (Unicore, quality 4 fixed or 5 float), ``PSTI,036`` (SkyTraq heading/pitch/roll,
  mode not ``N``), ``PTNL,AVR`` (Trimble, quality 2 float or 3 fixed).
  No sentence carries a heading accuracy, so ``heading_acc`` is NaN.

Mode indicator (RMC/GLL/GNS) -> fix: ``A`` autonomous and ``P`` precise -> SINGLE,
``D`` -> DGPS, ``F`` -> RTK_FLOAT, ``R`` -> RTK_FIXED; ``E`` (dead reckoning), ``M``,
``S``, ``N``, ``V`` -> NONE. RMC status ``V`` -> NONE.

Robustness: the input is split on CR/LF; each ``$``-started chunk is one sentence
candidate. Chunks that are not printable ASCII, have no or a wrong checksum
(``pynmea2.parse(line, check=True)``) or do not parse are counted in ``bad_lines`` and in
``skipped`` under their reason (``not_nmea``, ``non_ascii``, ``checksum``,
``no_checksum``, ``malformed``, ``bad_field``) and dropped. Text before the first ``$``
of a line is a logger's prefix (``[11:17:39] $GPGGA,...``), stripped and not bad
(``skipped["logger_prefix"]``, and one note), when it is printable ASCII of at most
:data:`PREFIX_MAX` characters without ``*`` and the sentence after it passes its
checksum; otherwise it counts as one ``not_nmea`` chunk. Lines starting with ``#`` are
comments (``skipped["comment"]``, not bad). Valid sentences that are not used are
counted as ``skipped["unused:<TYPE>"]``. Nothing in the data makes the reader raise.

Epochs (:mod:`orchardnav.io.epochs`, shared with the stream decoder; sentences of one
time that arrive apart join one epoch): sentences are grouped by their UTC time of day
(rounded to the millisecond).
Sentences without a time (VTG, HDT, THS, GSA, ...) belong to the epoch of the latest
timed sentence before them (``skipped["no_epoch"]`` if there is none yet). A time of day
that goes backwards by more than 12 h starts the next day (midnight crossing); one that
jumps forward by more than 12 h is a late sentence of the previous day. An epoch
becomes a row when it has a position sentence (GGA/GNS/RMC/GLL, valid or not) or a
valid heading. :attr:`GnssLog.sentences` names, per row, the position and heading
sentences that formed it (``"GGA+RMC"``, in the order of preference below).

Time: each day of the log takes its date from its first RMC/ZDA/PSTI date; days without
one are counted on from a day that has one. With a date, ``t`` is UTC seconds since the
Unix epoch (``time_base="unix"``); a log without any date gets seconds since midnight
of its first day (``time_base="time_of_day"``), still increasing across midnight.

``h_acc`` without GST: ``HDOP * HDOP_SIGMA_M[fix]`` (a crude 1-sigma radial estimate:
the per-fix-type sigma at HDOP 1 below), NaN without HDOP or fix.
"""

from __future__ import annotations

import datetime as _dt
import math
import os
import re
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from orchardnav.io.epochs import (
    HDOP_SIGMA_M,
    EpochGrouper,
    EpochParts,
    EpochSolution,
    Rollover,
    epoch_solution,
)
from orchardnav.io.record import GnssLog
from orchardnav.io.text import read_bytes
from orchardnav.sensors.fix import GGA_QUALITY_TO_FIX, FixType

#: NMEA 2.3+ mode indicator -> FixType (RMC, GLL, GNS, VTG).
MODE_TO_FIX: dict[str, FixType] = {
    "A": FixType.SINGLE,
    "P": FixType.SINGLE,
    "D": FixType.DGPS,
    "F": FixType.RTK_FLOAT,
    "R": FixType.RTK_FIXED,
    "E": FixType.NONE,
    "M": FixType.NONE,
    "S": FixType.NONE,
    "N": FixType.NONE,
    "V": FixType.NONE,
}

#: Heading sources, most preferred first.
HEADING_SOURCES: tuple[str, ...] = ("THS", "HDT", "HPR", "PSTI036", "PTNLAVR")

#: Longest text before a line's first ``$`` that can be a logger's prefix [characters].
PREFIX_MAX = 64

_KNOT = 1852.0 / 3600.0
_PRINTABLE = re.compile(rb"\A[\x20-\x7e]*\Z")
_LINE_SPLIT = re.compile(rb"[\r\n]+")


# ---------------------------------------------------------------------- field parsing
def _float(s: str) -> float:
    s = s.strip()
    return float(s) if s else math.nan


def _int(s: str, default: int) -> int:
    s = s.strip()
    return int(s) if s else default


def _tod(s: str) -> float | None:
    """'hhmmss[.sss]' -> seconds of day; None for an empty field."""
    s = s.strip()
    if not s:
        return None
    if len(s) < 6 or not s[:6].isdigit():
        raise ValueError(f"bad time {s!r}")
    hh, mm, ss = int(s[0:2]), int(s[2:4]), float(s[4:])
    if hh > 23 or mm > 59 or not 0.0 <= ss < 61.0:
        raise ValueError(f"bad time {s!r}")
    return hh * 3600.0 + mm * 60.0 + ss


def _coord(value: str, hemi: str, lat: bool) -> float:
    """'ddmm.mmmm' / 'dddmm.mmmm' + hemisphere -> signed degrees; NaN when empty."""
    value, hemi = value.strip(), hemi.strip().upper()
    if not value:
        return math.nan
    ip, _, frac = value.partition(".")
    if len(ip) < 3 or not ip.isdigit() or (frac and not frac.isdigit()):
        raise ValueError(f"bad coordinate {value!r}")
    deg = int(ip[:-2])
    minutes = float(ip[-2:] + "." + (frac or "0"))
    if minutes >= 60.0:
        raise ValueError(f"bad coordinate {value!r}")
    v = deg + minutes / 60.0
    ok = ("N", "S") if lat else ("E", "W")
    if hemi not in ok or v > (90.0 if lat else 180.0):
        raise ValueError(f"bad coordinate {value!r} {hemi!r}")
    return -v if hemi in ("S", "W") else v


def _ddmmyy(s: str) -> _dt.date | None:
    s = s.strip()
    if not s:
        return None
    if len(s) != 6 or not s.isdigit():
        raise ValueError(f"bad date {s!r}")
    yy = int(s[4:6])
    return _dt.date(2000 + yy if yy < 80 else 1900 + yy, int(s[2:4]), int(s[0:2]))


def _field(data: list[str], i: int) -> str:
    return data[i] if i < len(data) else ""


# ---------------------------------------------------------------------- observations
@dataclass
class _Obs:
    """What one sentence says: its time (None if untimed), date and payload."""

    kind: str
    tod: float | None
    date: _dt.date | None = None
    pos: tuple[float, float, float, int, int, float] | None = None  # lat lon h fix nsat hdop
    speed: float = math.nan
    course_deg: float = math.nan
    h_acc: float = math.nan
    heading_deg: float | None = None


def _pos_fix_from_mode(mode: str, default: FixType) -> FixType:
    mode = mode.strip().upper()
    return MODE_TO_FIX.get(mode[:1], FixType.NONE) if mode else default


def _gga(d: list[str]) -> _Obs:
    lat = _coord(_field(d, 1), _field(d, 2), True)
    lon = _coord(_field(d, 3), _field(d, 4), False)
    qual = _int(_field(d, 5), 0)
    fix = GGA_QUALITY_TO_FIX.get(qual, FixType.NONE)
    alt, sep = _float(_field(d, 8)), _float(_field(d, 10))
    h = alt + sep if math.isfinite(sep) else alt
    pos = (lat, lon, h, int(fix), _int(_field(d, 6), -1), _float(_field(d, 7)))
    return _Obs("GGA", _tod(_field(d, 0)), pos=pos)


def _gns(d: list[str]) -> _Obs:
    lat = _coord(_field(d, 1), _field(d, 2), True)
    lon = _coord(_field(d, 3), _field(d, 4), False)
    modes = _field(d, 5).strip().upper()
    fix = max((MODE_TO_FIX.get(c, FixType.NONE) for c in modes), default=FixType.NONE)
    alt, sep = _float(_field(d, 8)), _float(_field(d, 9))
    h = alt + sep if math.isfinite(sep) else alt
    pos = (lat, lon, h, int(fix), _int(_field(d, 6), -1), _float(_field(d, 7)))
    return _Obs("GNS", _tod(_field(d, 0)), pos=pos)


def _rmc(d: list[str]) -> _Obs:
    valid = _field(d, 1).strip().upper() == "A"
    lat = _coord(_field(d, 2), _field(d, 3), True)
    lon = _coord(_field(d, 4), _field(d, 5), False)
    fix = _pos_fix_from_mode(_field(d, 11), FixType.SINGLE) if valid else FixType.NONE
    obs = _Obs("RMC", _tod(_field(d, 0)), date=_ddmmyy(_field(d, 8)))
    obs.pos = (lat, lon, math.nan, int(fix), -1, math.nan)
    if valid:
        obs.speed = _float(_field(d, 6)) * _KNOT
        obs.course_deg = _float(_field(d, 7))
    return obs


def _gll(d: list[str]) -> _Obs:
    lat = _coord(_field(d, 0), _field(d, 1), True)
    lon = _coord(_field(d, 2), _field(d, 3), False)
    valid = _field(d, 5).strip().upper() == "A"
    fix = _pos_fix_from_mode(_field(d, 6), FixType.SINGLE) if valid else FixType.NONE
    obs = _Obs("GLL", _tod(_field(d, 4)))
    obs.pos = (lat, lon, math.nan, int(fix), -1, math.nan)
    return obs


def _vtg(d: list[str]) -> _Obs:
    obs = _Obs("VTG", None)
    mode = _field(d, 8).strip().upper()
    if mode and MODE_TO_FIX.get(mode[:1], FixType.NONE) == FixType.NONE:
        return obs
    kmh, kn = _float(_field(d, 6)), _float(_field(d, 4))
    obs.speed = kmh / 3.6 if math.isfinite(kmh) else kn * _KNOT
    obs.course_deg = _float(_field(d, 0))
    return obs


def _gst(d: list[str]) -> _Obs:
    s_lat, s_lon = _float(_field(d, 5)), _float(_field(d, 6))
    obs = _Obs("GST", _tod(_field(d, 0)))
    if s_lat >= 0 and s_lon >= 0:
        obs.h_acc = math.hypot(s_lat, s_lon)
    return obs


def _zda(d: list[str]) -> _Obs:
    obs = _Obs("ZDA", _tod(_field(d, 0)))
    day, month, year = _field(d, 1).strip(), _field(d, 2).strip(), _field(d, 3).strip()
    if day and month and year:
        obs.date = _dt.date(int(year), int(month), int(day))
    return obs


def _hdt(d: list[str]) -> _Obs:
    az = _float(_field(d, 0))
    return _Obs("HDT", None, heading_deg=az if math.isfinite(az) else None)


def _ths(d: list[str]) -> _Obs:
    az = _float(_field(d, 0))
    ok = _field(d, 1).strip().upper() == "A" and math.isfinite(az)
    return _Obs("THS", None, heading_deg=az if ok else None)


def _hpr(d: list[str]) -> _Obs:
    # Unicore: $GNHPR,hhmmss.ss,heading,pitch,roll,QF,satNo,age,stnID*hh
    az = _float(_field(d, 1))
    ok = _int(_field(d, 4), 0) in (4, 5) and math.isfinite(az)
    return _Obs("HPR", _tod(_field(d, 0)), heading_deg=az if ok else None)


def _psti036(d: list[str]) -> _Obs:
    # SkyTraq: $PSTI,036,hhmmss.sss,ddmmyy,heading,pitch,roll,mode*hh  (d[0] is '036')
    az = _float(_field(d, 3))
    ok = _field(d, 6).strip().upper() not in ("", "N") and math.isfinite(az)
    obs = _Obs("PSTI036", _tod(_field(d, 1)), date=_ddmmyy(_field(d, 2)))
    obs.heading_deg = az if ok else None
    return obs


def _ptnlavr(d: list[str]) -> _Obs:
    # Trimble: $PTNL,AVR,hhmmss.ss,yaw,Yaw,tilt,Tilt,roll,Roll,range,quality,pdop,nsat*hh
    # (d[0] is 'AVR')
    az = _float(_field(d, 2))
    ok = _int(_field(d, 9), 0) in (2, 3) and math.isfinite(az)
    return _Obs("PTNLAVR", _tod(_field(d, 1)), heading_deg=az if ok else None)


_TALKER = {
    "GGA": _gga,
    "GNS": _gns,
    "RMC": _rmc,
    "GLL": _gll,
    "VTG": _vtg,
    "GST": _gst,
    "ZDA": _zda,
    "HDT": _hdt,
    "THS": _ths,
    "HPR": _hpr,
}
_PROPRIETARY = {("STI", "036"): _psti036, ("TNL", "AVR"): _ptnlavr}
#: Position sources, most preferred first.
POS_SOURCES: tuple[str, ...] = ("GGA", "GNS", "RMC", "GLL")


# ---------------------------------------------------------------------- epochs
#: Sentences that must carry a time (one without is ``skipped["no_time"]`` in a file).
_TIMED = ("GGA", "GNS", "RMC", "GLL", "GST", "ZDA", "HPR", "PSTI036")


def add_obs(parts: EpochParts, obs: _Obs, duplicates: Counter[str] | None = None) -> None:
    """Add what one sentence said to its epoch (:meth:`EpochParts.add`)."""
    o = obs
    parts.add(o.kind, o.pos, o.h_acc, o.heading_deg, o.speed, o.course_deg, o.date, duplicates)


def decode_sentence(payload: bytes) -> tuple[_Obs | None, str]:
    """``(observation, type)`` of one ``$``-started sentence candidate, or ``(None,
    reason)``: ``unused:<TYPE>`` for an intact sentence that is not used, else the bad-input
    reason (``non_ascii``, ``checksum``, ``no_checksum``, ``malformed``, ``bad_field``)."""
    how, stype, fields_ = _read_sentence(payload)
    if how is None or fields_ is None:
        return None, stype
    parser = _TALKER[stype] if how == "talker" else _PROPRIETARY[(stype[:3], stype[3:])]
    try:
        return parser(fields_), stype
    except (ValueError, TypeError, IndexError, OverflowError):
        return None, "bad_field"


def _candidates(data: bytes):
    """Yield (kind, payload): ('comment', line), ('junk', bytes), ('prefix', bytes) or
    ('sentence', bytes). A 'prefix' (text that may be a logger's, :func:`_may_be_prefix`)
    is always followed by the 'sentence' of its line."""
    for raw in _LINE_SPLIT.split(data):
        line = raw.strip()
        if not line:
            continue
        if line.startswith(b"#"):
            yield "comment", line
            continue
        parts = line.split(b"$")
        if parts[0].strip():
            yield "prefix" if len(parts) > 1 and _may_be_prefix(parts[0]) else "junk", parts[0]
        for p in parts[1:]:
            yield "sentence", b"$" + p.rstrip()


def _may_be_prefix(text: bytes) -> bool:
    """Printable ASCII of at most :data:`PREFIX_MAX` characters without ``*`` (a lost
    ``$`` leaves a sentence's ``*hh`` behind)."""
    return len(text) <= PREFIX_MAX and b"*" not in text and bool(_PRINTABLE.match(text))


def _read_sentence(payload: bytes) -> tuple[str, str, list[str]] | tuple[None, str, None]:
    """:func:`_decode` of a candidate, ``(None, "non_ascii", None)`` if not printable."""
    if not _PRINTABLE.match(payload):
        return None, "non_ascii", None
    return _decode(payload.decode("ascii"))


def _intact(obs: _Obs | None, reason: str) -> bool:
    """True when a decoded sentence passed its checksum (used or not)."""
    return obs is not None or reason == "bad_field" or reason.startswith("unused:")


def _prefix_note(count: int, example: bytes) -> str:
    """The note of a log whose lines carried a logger prefix."""
    shown = example.decode("ascii").strip()
    return f"{count} line(s) carried a logger prefix before '$' (e.g. {shown!r}), stripped"


def _decode(sentence: str) -> tuple[str, str, list[str]] | tuple[None, str, None]:
    """(kind, type, data) of a sentence, or (None, reason, None) when it is bad/unused."""
    import pynmea2

    try:
        msg = pynmea2.parse(sentence, check=True)
    except pynmea2.ChecksumError:
        return None, ("checksum" if "*" in sentence else "no_checksum"), None
    except pynmea2.SentenceTypeError:
        # pynmea2 checks the checksum before looking the type up: the sentence is intact.
        star = sentence.rfind("*")
        parts = sentence[1:star].split(",")
        stype = parts[0][2:].upper() if len(parts[0]) == 5 else parts[0].upper()
        if stype in _TALKER:
            return "talker", stype, parts[1:]
        return None, f"unused:{stype}", None
    except pynmea2.ParseError:
        return None, "malformed", None
    if isinstance(msg, pynmea2.ProprietarySentence):
        data = list(msg.data)
        sub = data[1].strip().upper() if len(data) > 1 else ""
        key = (msg.manufacturer.upper(), sub)
        if key in _PROPRIETARY:
            return "proprietary", key[0] + key[1], data[1:]
        return None, f"unused:P{key[0]}" + (f",{sub}" if sub else ""), None
    stype = getattr(msg, "sentence_type", "") or type(msg).__name__
    stype = stype.upper()
    if stype in _TALKER:
        return "talker", stype, list(msg.data)
    return None, f"unused:{stype}", None


_BAD = {"not_nmea", "non_ascii", "checksum", "no_checksum", "malformed", "bad_field"}


def parse_nmea_bytes(
    data: bytes, *, source: str = "<bytes>", heading_offset: float = 0.0
) -> GnssLog:
    """Parse NMEA 0183 content (bytes) into a :class:`GnssLog` (see the module docstring).

    ``heading_offset`` [rad] is the antenna mounting offset added to every heading.
    """
    import numpy as np

    from orchardnav.geometry.frames import azimuth_deg_to_yaw

    skipped: Counter[str] = Counter()
    grouper = EpochGrouper(merge_apart=True)
    days = Rollover(86400.0)
    prefix: bytes | None = None
    example: bytes | None = None
    for kind, payload in _candidates(bytes(data)):
        if kind == "comment":
            skipped["comment"] += 1
            continue
        if kind == "junk":
            skipped["not_nmea"] += 1
            continue
        if kind == "prefix":
            prefix = payload
            continue
        obs, stype = decode_sentence(payload)
        if prefix is not None:
            ok = _intact(obs, stype)
            skipped["logger_prefix" if ok else "not_nmea"] += 1
            example = example or (prefix if ok else None)
            prefix = None
        if obs is None:
            skipped[stype] += 1
            continue
        if obs.tod is None and obs.kind in _TIMED:
            skipped["no_time"] += 1  # a sentence that should carry a time but has none
            continue
        if obs.tod is None:
            ep = grouper.current
        else:
            _, ep = grouper.timed((days.index(obs.tod), round(obs.tod * 1000.0)), obs.tod)
        if ep is None:
            skipped["no_epoch"] += 1
            continue
        add_obs(ep, obs, skipped)

    epochs = grouper.close()
    rows = sorted((e for e in epochs if e.emitted), key=lambda e: (e.key[0], e.t))
    skipped["epoch_without_position"] += sum(1 for e in epochs if not e.emitted)
    n = len(rows)
    lat = np.full(n, np.nan)
    lon = np.full(n, np.nan)
    height = np.full(n, np.nan)
    fix = np.zeros(n, dtype=np.int64)
    n_sats = np.full(n, -1, dtype=np.int64)
    hdop = np.full(n, np.nan)
    h_acc = np.full(n, np.nan)
    heading_deg = np.full(n, np.nan)
    speed = np.full(n, np.nan)
    course_deg = np.full(n, np.nan)
    for i, e in enumerate(rows):
        sol = epoch_solution(e, POS_SOURCES, HEADING_SOURCES)
        lat[i], lon[i], height[i], fix[i], n_sats[i], hdop[i], h_acc[i], heading_deg[i] = sol
        for k in ("VTG", "RMC"):
            if k in e.speed:
                speed[i], course_deg[i] = e.speed[k]
                break

    # time: a date per day index, counted on from the first dated day
    day_dates: dict[int, _dt.date] = {}
    for e in rows:
        if e.date is not None:
            day_dates.setdefault(e.key[0], e.date)
    tod = np.array([e.t for e in rows], dtype=float)
    day = np.array([e.key[0] for e in rows], dtype=np.int64)
    if day_dates:
        a_day, a_date = next(iter(sorted(day_dates.items())))
        epoch0 = _dt.date(1970, 1, 1)
        base = {}
        for d in set(day.tolist()):
            date = day_dates.get(d, a_date + _dt.timedelta(days=d - a_day))
            base[d] = (date - epoch0).days * 86400.0
        t = np.array([base[d] for d in day.tolist()], dtype=float) + tod
        time_base = "unix"
    else:
        t = day * 86400.0 + tod
        time_base = "time_of_day"

    heading = azimuth_deg_to_yaw(heading_deg, heading_offset)
    course = azimuth_deg_to_yaw(course_deg)
    has_speed = bool(np.any(np.isfinite(speed)))
    bad = sum(v for k, v in skipped.items() if k in _BAD)
    return GnssLog(
        t=t,
        lat=lat,
        lon=lon,
        height=height,
        fix=fix,
        h_acc=h_acc,
        heading=heading,
        heading_acc=np.full(n, np.nan),
        n_sats=n_sats,
        hdop=hdop,
        source=source,
        bad_lines=bad,
        skipped={k: v for k, v in skipped.items() if v},
        time_base=time_base,
        speed=speed if has_speed else None,
        course=course if has_speed else None,
        notes=() if example is None else (_prefix_note(skipped["logger_prefix"], example),),
        sentences=tuple(e.label(POS_SOURCES, HEADING_SOURCES) for e in rows),
    )


def read_nmea(
    source: str | os.PathLike[str] | bytes | bytearray,
    *,
    heading_offset: float = 0.0,
) -> GnssLog:
    """Read an NMEA 0183 log: a file path, or the raw content as bytes.

    Never raises on bad content (see the module docstring); raises :class:`UserError`
    only when the file cannot be read.
    """
    if isinstance(source, bytes | bytearray):
        return parse_nmea_bytes(bytes(source), heading_offset=heading_offset)
    path = Path(source)
    data = read_bytes(path, "NMEA log")
    return parse_nmea_bytes(data, source=str(path), heading_offset=heading_offset)


__all__ = [
    "HDOP_SIGMA_M",
    "HEADING_SOURCES",
    "MODE_TO_FIX",
    "POS_SOURCES",
    "PREFIX_MAX",
    "EpochSolution",
    "add_obs",
    "decode_sentence",
    "epoch_solution",
    "parse_nmea_bytes",
    "read_nmea",
]

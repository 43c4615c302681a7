"""u-blox UBX binary log reader (pyubx2) -> :class:`~orchardnav.io.record.GnssLog`.

Messages used, grouped into epochs by their ``iTOW`` (GPS time of week, ms):

* ``NAV-PVT`` position (``lat``, ``lon``, ``height`` = ellipsoidal), ``hAcc``, ``numSV``,
  ground speed and ``headMot`` (course), UTC date/time, and the fix type:

  ============================================  ==========
  NAV-PVT                                       FixType
  ============================================  ==========
  ``gnssFixOk == 0`` or fixType 0/1/5           NONE (no fix, dead reckoning only, time only)
  ``invalidLlh == 1``                           NONE (and lat/lon/height NaN)
  fixType 2/3/4 and ``carrSoln == 2``           RTK_FIXED
  fixType 2/3/4 and ``carrSoln == 1``           RTK_FLOAT
  fixType 2/3/4 and ``diffSoln == 1``           DGPS
  fixType 2/3/4 otherwise                       SINGLE (2-D fixes included)
  ============================================  ==========

* ``NAV-HPPOSLLH`` high-precision lat/lon/height and ``hAcc`` (0.1 mm); replaces the
  NAV-PVT values of the same epoch unless its ``invalidLlh`` flag is set. An epoch with
  HPPOSLLH but no NAV-PVT has no fix information and is recorded as SINGLE.
* ``NAV-DOP`` ``hDOP``.
* ``NAV-RELPOSNED`` (version 1, moving base): ``relPosHeading`` (azimuth of the
  base -> rover antenna baseline, deg) -> ENU yaw via
  :func:`~orchardnav.geometry.frames.azimuth_deg_to_yaw` (plus ``heading_offset``) and
  ``accHeading`` -> ``heading_acc``. The heading is used only when ``gnssFixOK``,
  ``relPosValid`` and ``relPosHeadingValid`` are set and ``carrSoln`` is 1 (float) or 2
  (fixed) — only 2 with ``heading_fixed_only=True``. Version 0 (M8P) carries no heading.
  An epoch with a valid heading but no position is kept (heading-only row, fix NONE).

``h_acc`` is u-blox's ``hAcc`` as is (u-blox documents it only as the horizontal accuracy
estimate; it is treated as the 1-sigma radial figure of :mod:`orchardnav.io.record`).

Time: ``iTOW`` wrapping back by more than half a week starts the next GPS week. When an
epoch has a NAV-PVT with ``validDate`` and ``validTime``, the offset UTC - GPS of the first
such epoch converts every epoch to UTC Unix seconds (``time_base="unix"``); otherwise
``t`` is GPS seconds from the start of the first week of the log (``time_base="gps_week"``).

Framing is done here: bytes up to the next ``0xB5 0x62`` sync are garbage (counted as
``skipped["garbage"]`` chunks and ``skipped["garbage_bytes"]``), a frame whose Fletcher
checksum fails counts as ``checksum`` (and the scan resumes one byte after its sync, so
a false sync inside garbage costs nothing), a frame cut by the end of the data as
``truncated``; ``bad_lines`` is the number of such bad chunks and frames. Frames that are
intact but cannot be decoded count as ``undecodable``; other messages as
``unused:<identity>``.

Mixed streams (a u-blox port sends NMEA and UBX interleaved by default): NMEA sentences
between the frames (``$`` + an address + printable text up to the line end) are not
garbage; they are read with :func:`orchardnav.io.nmea.parse_nmea_bytes` (their counters
appear as ``nmea:<key>``, ``skipped["nmea_sentences"]`` counts them, a sentence with a
wrong checksum is a bad line). Positions come from UBX (NAV-PVT/HPPOSLLH) when the UBX
part has any; then an NMEA epoch is added only when both parts are in UTC and no UBX
epoch lies within 0.05 s of it (``nmea_epochs_used``), else it is the same epoch told
twice (``nmea_epochs_superseded``) -- nothing is counted twice. A stream whose UBX part
has no position (e.g. only NAV-CLOCK or RXM) gives the NMEA epochs.
"""

from __future__ import annotations

import math
import os
import re
from collections import Counter
from pathlib import Path
from typing import Any, NamedTuple

from orchardnav.io.epochs import EpochGrouper, Rollover
from orchardnav.io.record import GnssLog
from orchardnav.io.text import read_bytes
from orchardnav.sensors.fix import FixType

SYNC = b"\xb5\x62"
_NMEA_SENTENCE = re.compile(rb"\$[A-Z][A-Z0-9]{2,}[,*][\x20-\x7e]*(?:\r?\n|\Z)")
_SAME_EPOCH_S = 0.05
_WEEK_MS = 604_800_000


def pvt_fix_type(fix_type: int, gnss_fix_ok: int, diff_soln: int, carr_soln: int) -> FixType:
    """NAV-PVT ``fixType`` and flags -> :class:`FixType` (table in the module docstring)."""
    if not gnss_fix_ok or fix_type not in (2, 3, 4):
        return FixType.NONE
    if carr_soln == 2:
        return FixType.RTK_FIXED
    if carr_soln == 1:
        return FixType.RTK_FLOAT
    if diff_soln:
        return FixType.DGPS
    return FixType.SINGLE


def pvt_solution(p: Any) -> tuple[float, float, float, int, float]:
    """(lat [deg], lon [deg], ellipsoidal height [m], FixType code, hAcc [m]) of a
    NAV-PVT message; NaN position and accuracy and fix NONE when ``invalidLlh``."""
    fix = pvt_fix_type(int(p.fixType), int(p.gnssFixOk), int(p.diffSoln), int(p.carrSoln))
    if int(getattr(p, "invalidLlh", 0)):
        return math.nan, math.nan, math.nan, int(FixType.NONE), math.nan
    h = float(p.height) / 1000.0
    return float(p.lat), float(p.lon), h, int(fix), float(p.hAcc) / 1000.0


def relpos_heading_valid(rp: Any, fixed_only: bool = False) -> bool:
    """True when a NAV-RELPOSNED carries a usable heading: version 1 (``relPosHeading``),
    ``gnssFixOK``, ``relPosValid``, ``relPosHeadingValid`` and ``carrSoln`` 1 or 2 (only 2
    with ``fixed_only``)."""
    carr = int(getattr(rp, "carrSoln", 0))
    return bool(
        hasattr(rp, "relPosHeading")
        and int(getattr(rp, "gnssFixOK", 0))
        and int(getattr(rp, "relPosValid", 0))
        and int(getattr(rp, "relPosHeadingValid", 0))
        and (carr == 2 if fixed_only else carr in (1, 2))
    )


class _Slots(NamedTuple):
    """The messages of one UBX epoch (None: not sent)."""

    pvt: Any = None
    hp: Any = None
    dop: Any = None
    relpos: Any = None


def _frames(data: bytes, skipped: Counter[str], nmea: list[bytes] | None = None):
    """Yield the intact UBX frames of ``data``; classify the bytes between them.

    A run of bytes between two intact frames (or before the first / after the last) is
    one bad chunk: ``checksum`` if it is exactly one frame whose checksum fails,
    ``truncated`` if it is a frame cut by the end of the data, else ``garbage``.
    """
    from pyubx2.ubxhelpers import calc_checksum

    n = len(data)

    def classify(a: int, b: int) -> None:
        if b <= a:
            return
        if data[a : a + 2] == SYNC and a + 6 <= b:
            end = a + 8 + (data[a + 4] | (data[a + 5] << 8))
            if end == b:
                skipped["checksum"] += 1
                return
            if end > b == n:
                skipped["truncated"] += 1
                return
        elif data[a : a + 2] == SYNC and b == n:
            skipped["truncated"] += 1
            return
        chunk = data[a:b]
        if nmea is not None and b"$" in chunk:
            nmea.extend(m.group(0) for m in _NMEA_SENTENCE.finditer(chunk))
            chunk = _NMEA_SENTENCE.sub(b"", chunk)
            if not chunk:
                return
        skipped["garbage"] += 1
        skipped["garbage_bytes"] += len(chunk)

    last_end = 0
    i = 0
    while True:
        j = data.find(SYNC, i)
        if j < 0:
            break
        if j + 8 <= n:
            end = j + 8 + (data[j + 4] | (data[j + 5] << 8))
            if end <= n and calc_checksum(data[j + 2 : end - 2]) == data[end - 2 : end]:
                classify(last_end, j)
                yield data[j:end]
                last_end = i = end
                continue
        i = j + 1
    classify(last_end, n)


def parse_ubx_bytes(
    data: bytes,
    *,
    source: str = "<bytes>",
    heading_offset: float = 0.0,
    heading_fixed_only: bool = False,
) -> GnssLog:
    """Parse UBX binary content into a :class:`GnssLog` (see the module docstring)."""
    import numpy as np
    from pyubx2 import UBXReader

    from orchardnav.geometry.frames import azimuth_deg_to_yaw

    skipped: Counter[str] = Counter()
    grouper = EpochGrouper(merge_apart=True)
    weeks = Rollover(_WEEK_MS)
    nmea: list[bytes] = []
    for frame in _frames(bytes(data), skipped, nmea):
        try:
            msg = UBXReader.parse(frame)
            ident = msg.identity
        except Exception:  # any pyubx2 failure on an intact frame: skip it
            skipped["undecodable"] += 1
            continue
        slot = {
            "NAV-PVT": "pvt",
            "NAV-HPPOSLLH": "hp",
            "NAV-DOP": "dop",
            "NAV-RELPOSNED": "relpos",
        }.get(ident)
        if slot is None:
            skipped[f"unused:{ident}"] += 1
            continue
        itow = int(getattr(msg, "iTOW", -1))
        if not 0 <= itow < _WEEK_MS:
            skipped["bad_itow"] += 1
            continue
        key = weeks.index(itow) * _WEEK_MS + itow
        _, ep = grouper.timed(key, key / 1000.0)
        if slot in ep.msgs:
            skipped[f"duplicate:{ident}"] += 1
            continue
        ep.msgs[slot] = msg

    rows: list[dict[str, float]] = []
    utc_offset: float | None = None
    for parts in sorted(grouper.close(), key=lambda e: e.key):
        key, ep = parts.key, _Slots(**parts.msgs)
        r = {
            "gps": key / 1000.0,
            "lat": math.nan,
            "lon": math.nan,
            "height": math.nan,
            "fix": float(FixType.NONE),
            "h_acc": math.nan,
            "heading": math.nan,
            "heading_acc": math.nan,
            "n_sats": -1.0,
            "hdop": math.nan,
            "speed": math.nan,
            "course": math.nan,
        }
        has_pos = False
        if ep.pvt is not None:
            p = ep.pvt
            has_pos = True
            r["lat"], r["lon"], r["height"], fix, r["h_acc"] = pvt_solution(p)
            r["fix"] = float(fix)
            r["n_sats"] = float(p.numSV)
            r["speed"] = float(p.gSpeed) / 1000.0
            r["course"] = float(p.headMot)
            if utc_offset is None and int(p.validDate) and int(p.validTime):
                utc = _pvt_utc(p)
                if utc is not None:
                    utc_offset = utc - key / 1000.0
        if ep.hp is not None and not int(getattr(ep.hp, "invalidLlh", 0)):
            h = ep.hp
            r["lat"], r["lon"] = float(h.lat), float(h.lon)
            r["height"] = float(h.height) / 1000.0
            r["h_acc"] = float(h.hAcc) / 1000.0
            if ep.pvt is None:
                r["fix"] = float(FixType.SINGLE)
            has_pos = True
        if ep.dop is not None:
            r["hdop"] = float(ep.dop.hDOP)
        has_heading = False
        if ep.relpos is not None:
            rp = ep.relpos
            if relpos_heading_valid(rp, heading_fixed_only):
                r["heading"] = float(rp.relPosHeading)
                r["heading_acc"] = math.radians(float(rp.accHeading))
                has_heading = True
            else:
                skipped["invalid_heading"] += 1
        if has_pos or has_heading:
            rows.append(r)
        else:
            skipped["epoch_without_position"] += 1

    def col(name: str) -> Any:
        return np.array([r[name] for r in rows], dtype=float)

    gps = col("gps")
    if utc_offset is not None:
        t, time_base = gps + utc_offset, "unix"
    else:
        t, time_base = gps, "gps_week"
    speed = col("speed")
    has_speed = bool(np.any(np.isfinite(speed)))
    bad = sum(skipped[k] for k in ("garbage", "checksum", "truncated"))
    log = GnssLog(
        t=t,
        lat=col("lat"),
        lon=col("lon"),
        height=col("height"),
        fix=col("fix").astype(np.int64),
        h_acc=col("h_acc"),
        heading=azimuth_deg_to_yaw(col("heading"), heading_offset),
        heading_acc=col("heading_acc"),
        n_sats=col("n_sats").astype(np.int64),
        hdop=col("hdop"),
        source=source,
        bad_lines=bad,
        skipped={k: v for k, v in skipped.items() if v},
        time_base=time_base,
        speed=speed if has_speed else None,
        course=azimuth_deg_to_yaw(col("course")) if has_speed else None,
    )
    if not nmea:
        return log
    from orchardnav.io.nmea import parse_nmea_bytes

    nm = parse_nmea_bytes(b"".join(nmea), source=source, heading_offset=heading_offset)
    return _merge(log, nm, len(nmea))


def _merge(ubx: GnssLog, nm: GnssLog, n_sentences: int) -> GnssLog:
    """One log of a mixed stream: UBX positions first, NMEA epochs that UBX lacks."""
    import numpy as np

    from orchardnav.io.record import ARRAY_FIELDS

    skipped = Counter(ubx.skipped)
    skipped["nmea_sentences"] = n_sentences
    skipped.update({f"nmea:{k}": v for k, v in nm.skipped.items()})
    u_pos = np.isfinite(ubx.lat) & np.isfinite(ubx.lon)
    if not u_pos.any():
        keep_u = np.zeros(len(ubx), dtype=bool)
        keep_n = np.ones(len(nm), dtype=bool)
    elif ubx.time_base == nm.time_base == "unix" and len(nm):
        keep_u = np.ones(len(ubx), dtype=bool)
        ut = np.sort(ubx.t[u_pos])
        j = np.searchsorted(ut, nm.t)
        lo, hi = ut[np.clip(j - 1, 0, ut.size - 1)], ut[np.clip(j, 0, ut.size - 1)]
        keep_n = np.minimum(np.abs(nm.t - lo), np.abs(nm.t - hi)) > _SAME_EPOCH_S
    else:
        keep_u = np.ones(len(ubx), dtype=bool)
        keep_n = np.zeros(len(nm), dtype=bool)
    skipped["nmea_epochs_used"] = int(keep_n.sum())
    skipped["nmea_epochs_superseded"] = int((~keep_n).sum())
    if not keep_u.any():
        skipped["ubx_epochs_without_position"] = len(ubx)
    cols: dict[str, Any] = {}
    for name in ARRAY_FIELDS:
        a, b = getattr(ubx, name), getattr(nm, name)
        if a is None and b is None:
            continue
        a = np.full(len(ubx), np.nan) if a is None else a
        b = np.full(len(nm), np.nan) if b is None else b
        cols[name] = np.concatenate([a[keep_u], b[keep_n]])
    order = np.argsort(cols["t"], kind="stable")
    cols = {k: v[order] for k, v in cols.items()}
    t = cols.pop("t")
    base = ubx.time_base if keep_u.any() else nm.time_base
    return GnssLog.from_columns(
        t,
        source=ubx.source,
        bad_lines=ubx.bad_lines + nm.bad_lines,
        skipped={k: v for k, v in skipped.items() if v},
        time_base=base,
        **cols,
    )


def _pvt_utc(p: Any) -> float | None:
    import calendar

    try:
        whole = calendar.timegm(
            (int(p.year), int(p.month), int(p.day), int(p.hour), int(p.min), int(p.second))
        )
    except (ValueError, OverflowError, TypeError):
        return None
    if not 1980 <= int(p.year) <= 2200 or not 1 <= int(p.month) <= 12:
        return None
    return float(whole) + int(p.nano) * 1e-9


def read_ubx(
    source: str | os.PathLike[str] | bytes | bytearray,
    *,
    heading_offset: float = 0.0,
    heading_fixed_only: bool = False,
) -> GnssLog:
    """Read a UBX binary log: a file path, or the raw content as bytes.

    Never raises on bad content; raises :class:`UserError` when the file cannot be read.
    """
    opts = {"heading_offset": heading_offset, "heading_fixed_only": heading_fixed_only}
    if isinstance(source, bytes | bytearray):
        return parse_ubx_bytes(bytes(source), **opts)
    path = Path(source)
    data = read_bytes(path, "UBX log")
    return parse_ubx_bytes(data, source=str(path), **opts)


__all__ = [
    "SYNC",
    "parse_ubx_bytes",
    "pvt_fix_type",
    "pvt_solution",
    "read_ubx",
    "relpos_heading_valid",
]

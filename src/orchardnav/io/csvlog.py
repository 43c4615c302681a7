"""CSV log reader -> :class:`~orchardnav.io.record.GnssLog` (the format ``GnssLog.to_csv`` writes).

A header row names the columns; by default each field is read from the column of the
same name (``t, lat, lon, height, fix, h_acc, heading, heading_acc, n_sats, hdop, x, y,
speed, course``; exact name first, then case-insensitive). ``columns`` maps a field to
another column name, e.g. ``{"t": "time", "lat": "latitude", "lon": "longitude"}``.

Required: ``t`` and either ``lat`` + ``lon`` (degrees) or ``x`` + ``y`` (metres, ENU in
the user's frame; then lat/lon are NaN and the log carries ``x``/``y``). A mapped or
required column that is missing is a :class:`UserError` naming the file and the column.

Values: empty, ``nan`` or ``NA`` cells are unknown (NaN). ``fix`` holds FixType codes
(0 none .. 4 RTK fixed) or names (``rtk_fixed``, ``rtk_float``, ``dgps``, ``single``,
``none``), or GGA qualities with ``fix_codes="gga"``. Without a fix column every row
with a position gets ``default_fix`` (SINGLE unless told: "a position of unknown
quality"). ``heading``/``course`` are ENU yaw in radians, or azimuth degrees (clockwise
from north) with ``heading_unit="azimuth_deg"``. ``t`` is used as given
(``time_base="as_given"``; pass ``time_base="unix"`` when it is UTC Unix time).

Lines starting with ``#`` are comments. A row with the wrong number of cells or an
unreadable ``t``/position value is skipped and counted in ``bad_lines``
(``skipped["bad_row"]``); an unreadable optional value becomes NaN
(``skipped["bad_value:<field>"]``). The delimiter (``,`` ``;`` tab) is sniffed from the
header unless given.
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections import Counter
from collections.abc import Mapping
from pathlib import Path

from orchardnav import limits
from orchardnav.errors import UserError
from orchardnav.io.record import ARRAY_FIELDS, TIME_BASES, GnssLog
from orchardnav.io.text import NAN_TOKENS, data_lines, parse_float, read_text, sniff_delimiter
from orchardnav.sensors.fix import GGA_QUALITY_TO_FIX, FixType

_FIX_NAMES = {ft.key: ft for ft in FixType} | {
    "fixed": FixType.RTK_FIXED,
    "float": FixType.RTK_FLOAT,
}


def _parse_fix(cell: str, codes: str) -> int:
    s = cell.strip().lower()
    if s in _FIX_NAMES:
        return int(_FIX_NAMES[s])
    v = int(float(s))
    if codes == "gga":
        return int(GGA_QUALITY_TO_FIX.get(v, FixType.NONE))
    if not FixType.NONE <= v <= FixType.RTK_FIXED:
        raise ValueError(f"fix code {v} out of range")
    return v


def read_csv(
    path: str | os.PathLike[str],
    *,
    columns: Mapping[str, str] | None = None,
    delimiter: str | None = None,
    default_fix: FixType | str | int = FixType.SINGLE,
    fix_codes: str = "fixtype",
    heading_unit: str = "rad",
    time_base: str = "as_given",
) -> GnssLog:
    """Read a CSV log (see the module docstring for columns, units and defaults)."""
    import numpy as np

    from orchardnav.geometry.frames import azimuth_deg_to_yaw

    path = Path(path)
    columns = dict(columns or {})
    unknown = sorted(set(columns) - set(ARRAY_FIELDS))
    if unknown:
        raise UserError(
            f"{path}: unknown field(s) in the column mapping: {', '.join(unknown)} "
            f"(fields: {', '.join(ARRAY_FIELDS)})"
        )
    if fix_codes not in ("fixtype", "gga"):
        raise UserError(f"fix_codes must be 'fixtype' or 'gga', not {fix_codes!r}")
    if heading_unit not in ("rad", "azimuth_deg"):
        raise UserError(f"heading_unit must be 'rad' or 'azimuth_deg', not {heading_unit!r}")
    if time_base not in TIME_BASES:
        raise UserError(f"time_base must be one of {', '.join(TIME_BASES)}, not {time_base!r}")
    if isinstance(default_fix, str):
        if default_fix.lower() not in _FIX_NAMES:
            raise UserError(f"unknown fix type {default_fix!r}")
        default_fix = _FIX_NAMES[default_fix.lower()]
    default_fix = FixType(int(default_fix))

    text = read_text(path, "CSV log", limits.LOG_FILE, strict=False)
    lines = [ln for _, ln in data_lines(text)]
    if not lines:
        raise UserError(f"{path}: empty CSV (no header row)")
    if delimiter is None:
        delimiter = sniff_delimiter(lines[0])
    assert delimiter is not None
    limits.check(lines[0].count(delimiter) + 1, limits.CSV_COLUMNS, "header", str(path))
    rows = list(csv.reader(io.StringIO("\n".join(lines)), delimiter=delimiter))
    header = [h.strip() for h in rows[0]]

    def find(name: str) -> int | None:
        if name in header:
            return header.index(name)
        low = [h.lower() for h in header]
        return low.index(name.lower()) if name.lower() in low else None

    idx: dict[str, int] = {}
    for fld in ARRAY_FIELDS:
        col = columns.get(fld, fld)
        i = find(col)
        if i is None and fld in columns:
            raise UserError(
                f"{path}: no column {col!r} (mapped to {fld!r}); columns: {', '.join(header)}"
            )
        if i is not None:
            idx[fld] = i
    if "t" not in idx:
        raise UserError(f"{path}: no time column 't' (columns: {', '.join(header)})")
    geo = "lat" in idx and "lon" in idx
    enu = "x" in idx and "y" in idx
    if not (geo or enu):
        if "x" in idx or "y" in idx:
            missing = "y" if "x" in idx else "x"
        else:
            missing = "lon" if "lat" in idx else "lat"
        raise UserError(
            f"{path}: no column {columns.get(missing, missing)!r} (need lat+lon or x+y; "
            f"columns: {', '.join(header)})"
        )
    if ("x" in idx) != ("y" in idx):  # a lone x or y next to lat/lon: not an ENU pair
        idx.pop("x", None)
        idx.pop("y", None)
    required = ["t"] + (["lat", "lon"] if geo else []) + (["x", "y"] if enu and not geo else [])

    skipped: Counter[str] = Counter()
    data: dict[str, list[float]] = {f: [] for f in idx}
    for row in rows[1:]:
        if len(row) != len(header):
            skipped["bad_row"] += 1
            continue
        vals: dict[str, float] = {}
        ok = True
        for fld, i in idx.items():
            cell = row[i]
            try:
                if fld != "fix":
                    vals[fld] = parse_float(cell)
                elif cell.strip().lower() in NAN_TOKENS - _FIX_NAMES.keys():
                    vals[fld] = math.nan
                else:
                    vals[fld] = float(_parse_fix(cell, fix_codes))
            except (ValueError, OverflowError):
                if fld in required:
                    ok = False
                    break
                skipped[f"bad_value:{fld}"] += 1
                vals[fld] = math.nan
        if not ok or not math.isfinite(vals["t"]):
            skipped["bad_row"] += 1
            continue
        for fld, v in vals.items():
            data[fld].append(v)

    n = len(data["t"])
    arrays = {k: np.asarray(v, dtype=float) for k, v in data.items()}
    has_pos = np.zeros(n, dtype=bool)
    if geo:
        has_pos |= np.isfinite(arrays["lat"]) & np.isfinite(arrays["lon"])
    if enu:
        has_pos |= np.isfinite(arrays["x"]) & np.isfinite(arrays["y"])
    if "fix" in arrays:
        f = arrays["fix"]
        fix = np.where(np.isfinite(f), f, np.where(has_pos, int(default_fix), 0)).astype(int)
    else:
        fix = np.where(has_pos, int(default_fix), int(FixType.NONE))
    arrays["fix"] = np.where(has_pos, fix, int(FixType.NONE))
    if "n_sats" in arrays:
        ns = arrays["n_sats"]
        arrays["n_sats"] = np.where(np.isfinite(ns), ns, -1).astype(int)
    if heading_unit == "azimuth_deg":
        for k in ("heading", "course"):
            if k in arrays:
                arrays[k] = azimuth_deg_to_yaw(arrays[k])
        if "heading_acc" in arrays:
            arrays["heading_acc"] = np.radians(arrays["heading_acc"])
    t = arrays.pop("t")
    return GnssLog.from_columns(
        t,
        source=str(path),
        bad_lines=skipped["bad_row"],
        skipped={k: v for k, v in skipped.items() if v},
        time_base=time_base,
        **arrays,
    )


__all__ = ["read_csv"]

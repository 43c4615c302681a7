"""CSV log reader -> :class:`~orchardnav.io.record.GnssLog` (receiver/terminal CSV logs and
the format ``GnssLog.to_csv`` writes). Full description: docs/field-logs.md, "CSV".

Columns: ``columns`` maps a field to a column name (``{"t": "time"}``); other fields are
looked up under :data:`ALIASES` (``time``/``timestamp``/``stamp``/``utc``, ``latitude``,
``lng``/``longitude``, ``fix_quality``/``quality``/``status``, ``heading_deg``/
``azimuth``, ...; exact, then case-insensitive; each column used once). Required: ``t``
and ``lat`` + ``lon`` (degrees) or ``x`` + ``y`` (metres, ENU in the user's frame, or a
projected CRS with ``crs="EPSG:NNNN"``, converted to lat/lon through pyproj). A mapped
or required column that is missing is a :class:`UserError` naming the file and column.
``log.notes`` say which column went where when any was found under another name.

Values: empty, ``nan`` or ``NA`` cells are unknown (NaN). ``t``: numbers as given
(``time_base``), or ISO 8601 date-times (``T`` or space, with or without an offset --
none is UTC) -> UTC Unix seconds, ``time_base="unix"``. ``fix``: names
(:data:`FIX_NAMES`, case/space/underscore-insensitive: ``RTK Fixed``, ``Float``,
``DGPS``, ``GPS``, ``Invalid``, ``No Fix``, ...) and FixType codes 0-4, GGA qualities
with ``fix_codes="gga"``, names only with ``fix_codes="names"``; an unknown name is a
UserError naming the file, line and value. Without a fix column every row with a
position gets ``default_fix`` (SINGLE unless told). ``heading``/``course``/
``heading_acc``: in orchardnav's own layout (``t`` and field names only) ENU radians;
in any other layout only with ``heading_unit`` (``rad``, ``deg`` ENU yaw, or
``azimuth_deg`` clockwise from north), otherwise ignored with a note -- a heading unit
is never guessed.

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
import re
from collections import Counter
from collections.abc import Mapping
from pathlib import Path

from orchardnav import limits
from orchardnav.errors import UserError
from orchardnav.io.record import ARRAY_FIELDS, TIME_BASES, GnssLog
from orchardnav.io.text import NAN_TOKENS, data_lines, parse_float, read_text, sniff_delimiter
from orchardnav.sensors.fix import GGA_QUALITY_TO_FIX, FixType

#: Column spellings tried, in order, for a field the mapping does not name (after the
#: field's own name; case-insensitive).
ALIASES: dict[str, tuple[str, ...]] = {
    "t": ("t", "time", "timestamp", "stamp", "utc", "time_utc", "utc_time", "datetime"),
    "lat": ("lat", "latitude"),
    "lon": ("lon", "lng", "long", "longitude"),
    "height": ("height", "alt", "altitude", "ellipsoidal_height"),
    "fix": ("fix", "fix_quality", "quality", "status", "fix_type", "fixtype", "solution"),
    "heading": ("heading", "heading_deg", "azimuth", "yaw"),
    "x": ("x", "easting", "east", "e"),
    "y": ("y", "northing", "north", "n"),
}

#: Fix names (lower case, spaces, ``_`` and ``-`` removed) -> FixType: the usual receiver
#: spellings.
FIX_NAMES: dict[str, FixType] = {
    **{ft.key.replace("_", ""): ft for ft in FixType},
    "rtkfixed": FixType.RTK_FIXED,
    "fixedrtk": FixType.RTK_FIXED,
    "rtkfix": FixType.RTK_FIXED,
    "fixed": FixType.RTK_FIXED,
    "rtkint": FixType.RTK_FIXED,
    "rtkfloat": FixType.RTK_FLOAT,
    "floatrtk": FixType.RTK_FLOAT,
    "float": FixType.RTK_FLOAT,
    "dgps": FixType.DGPS,
    "dgnss": FixType.DGPS,
    "differential": FixType.DGPS,
    "sbas": FixType.DGPS,
    "gps": FixType.SINGLE,
    "gnss": FixType.SINGLE,
    "single": FixType.SINGLE,
    "sps": FixType.SINGLE,
    "autonomous": FixType.SINGLE,
    "standalone": FixType.SINGLE,
    "3dfix": FixType.SINGLE,
    "2dfix": FixType.SINGLE,
    "invalid": FixType.NONE,
    "nofix": FixType.NONE,
    "none": FixType.NONE,
    "nosolution": FixType.NONE,
}
FIX_CODES = ("fixtype", "gga", "names")
HEADING_UNITS = ("rad", "deg", "azimuth_deg")


def fix_name(cell: str) -> FixType | None:
    """The FixType of a fix name (case-, space-, ``_``- and ``-``-insensitive), else None."""
    return FIX_NAMES.get(re.sub(r"[\s_\-]+", "", cell.strip().lower()))


class _UnknownFix(ValueError):
    pass


def _parse_fix(cell: str, codes: str) -> int:
    ft = fix_name(cell)
    if ft is not None:
        return int(ft)
    try:
        v = int(float(cell.strip()))
    except ValueError:
        raise _UnknownFix(cell.strip()) from None
    if codes == "names":
        raise _UnknownFix(cell.strip())
    if codes == "gga":
        return int(GGA_QUALITY_TO_FIX.get(v, FixType.NONE))
    if not FixType.NONE <= v <= FixType.RTK_FIXED:
        raise ValueError(f"fix code {v} out of range")
    return v


def parse_time(text: str) -> float:
    """Seconds from a number, or Unix seconds from an ISO 8601 time (``T`` or space;
    ``Z``, ``+hh:mm`` or no offset, which is read as UTC). ValueError otherwise."""
    s = text.strip()
    try:
        return float(s)
    except ValueError:
        pass
    return iso_to_unix(s)


def iso_to_unix(text: str) -> float:
    """Unix seconds [s] of an ISO 8601 date-time (an offset is applied; none means UTC)."""
    from datetime import UTC, datetime

    s = text.strip()
    if len(s) < 10 or not s[:4].isdigit() or s[4] != "-":
        raise ValueError(f"not an ISO 8601 time: {text!r}")
    if s.endswith(("Z", "z")):
        s = s[:-1] + "+00:00"
    d = datetime.fromisoformat(s)
    if d.tzinfo is None:
        d = d.replace(tzinfo=UTC)
    return d.timestamp()


def _is_own_layout(header: list[str]) -> bool:
    """orchardnav's own CSV (GnssLog.to_csv): a ``t`` column and only its field names."""
    return "t" in header and set(header) <= set(ARRAY_FIELDS)


def read_csv(
    path: str | os.PathLike[str],
    *,
    columns: Mapping[str, str] | None = None,
    delimiter: str | None = None,
    default_fix: FixType | str | int = FixType.SINGLE,
    fix_codes: str = "fixtype",
    heading_unit: str | None = None,
    time_base: str = "as_given",
    crs: str | None = None,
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
    if fix_codes not in FIX_CODES:
        raise UserError(f"fix codes must be one of {', '.join(FIX_CODES)}, not {fix_codes!r}")
    if heading_unit is not None and heading_unit not in HEADING_UNITS:
        raise UserError(
            f"heading unit must be one of {', '.join(HEADING_UNITS)}, not {heading_unit!r}"
        )
    if time_base not in TIME_BASES:
        raise UserError(f"time_base must be one of {', '.join(TIME_BASES)}, not {time_base!r}")
    if isinstance(default_fix, str):
        ft = fix_name(default_fix)
        if ft is None:
            raise UserError(f"unknown fix type {default_fix!r}")
        default_fix = ft
    default_fix = FixType(int(default_fix))

    text = read_text(path, "CSV log", limits.LOG_FILE, strict=False)
    numbered = list(data_lines(text))
    if not numbered:
        raise UserError(f"{path}: empty CSV (no header row)")
    line_no = [k for k, _ in numbered]
    if delimiter is None:
        delimiter = sniff_delimiter(numbered[0][1])
    assert delimiter is not None
    limits.check(numbered[0][1].count(delimiter) + 1, limits.CSV_COLUMNS, "header", str(path))
    rows = list(csv.reader(io.StringIO("\n".join(ln for _, ln in numbered)), delimiter=delimiter))
    header = [h.strip() for h in rows[0]]
    idx, notes = _resolve_columns(path, header, columns, heading_unit)
    if "t" not in idx:
        raise UserError(
            f"{path}: no time column (tried {', '.join(ALIASES['t'])}; give --columns "
            f"t=NAME; columns: {', '.join(header)})"
        )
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
    iso: bool | None = None  # decided by the first readable time
    for r, row in enumerate(rows[1:], start=1):
        if len(row) != len(header):
            skipped["bad_row"] += 1
            continue
        vals: dict[str, float] = {}
        ok = True
        for fld, i in idx.items():
            cell = row[i]
            try:
                if fld == "t":
                    vals[fld], iso = _parse_t(cell, iso)
                elif fld != "fix":
                    vals[fld] = parse_float(cell)
                elif cell.strip().lower() in NAN_TOKENS - {"none"}:  # "None": a fix name
                    vals[fld] = math.nan
                else:
                    vals[fld] = float(_parse_fix(cell, fix_codes))
            except _UnknownFix as exc:
                known = "RTK Fixed, Fixed RTK, RTK Float, Float, DGPS, GPS, Single, SPS, "
                raise UserError(
                    f"{path}: line {line_no[r]}: column {header[i]!r}: unknown fix "
                    f"{str(exc)!r} (known: {known}Invalid, No Fix, None"
                    + (", or codes 0-4" if fix_codes == "fixtype" else "")
                    + (", or GGA qualities" if fix_codes == "gga" else "")
                    + ")"
                ) from None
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
    if crs is not None and geo:
        notes.append(f"--crs {crs} not used: the log has lat/lon")
    elif crs is not None:
        if not ("x" in arrays and "y" in arrays):
            raise UserError(f"{path}: --crs {crs} needs x,y (easting, northing) columns")
        from orchardnav.io.rows_io import to_geodetic_from_crs

        arrays["lat"], arrays["lon"] = to_geodetic_from_crs(arrays.pop("x"), arrays.pop("y"), crs)
        geo, enu = True, False
        notes.append(f"x,y read in {crs} and converted to lat/lon")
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
    unit = heading_unit or "rad"
    for k in ("heading", "course"):
        if k in arrays and unit == "azimuth_deg":
            arrays[k] = azimuth_deg_to_yaw(arrays[k])
        elif k in arrays and unit == "deg":
            arrays[k] = np.radians(arrays[k])
    if "heading_acc" in arrays and unit != "rad":
        arrays["heading_acc"] = np.radians(arrays["heading_acc"])
    t = arrays.pop("t")
    return GnssLog.from_columns(
        t,
        source=str(path),
        bad_lines=skipped["bad_row"],
        skipped={k: v for k, v in skipped.items() if v},
        time_base="unix" if iso else time_base,
        notes=tuple(notes),
        **arrays,
    )


def _parse_t(cell: str, iso: bool | None) -> tuple[float, bool | None]:
    """(seconds, ISO mode): the first readable time decides between numbers and ISO 8601."""
    if iso is None:
        try:
            return float(cell.strip()), False
        except ValueError:
            return iso_to_unix(cell), True
    return (iso_to_unix(cell) if iso else float(cell.strip())), iso


def _resolve_columns(
    path: Path, header: list[str], columns: dict[str, str], heading_unit: str | None
) -> tuple[dict[str, int], list[str]]:
    """Column index of every field found, and notes saying which column went where."""
    low = [h.lower() for h in header]

    def find(name: str) -> int | None:
        if name in header:
            return header.index(name)
        return low.index(name.lower()) if name.lower() in low else None

    idx: dict[str, int] = {}
    for fld in ARRAY_FIELDS:
        if fld in columns:
            i = find(columns[fld])
            if i is None:
                raise UserError(
                    f"{path}: no column {columns[fld]!r} (mapped to {fld!r}); columns: "
                    f"{', '.join(header)}"
                )
            idx[fld] = i
    taken = set(idx.values())
    for fld in ARRAY_FIELDS:
        if fld in idx:
            continue
        for name in ALIASES.get(fld, (fld,)):
            i = find(name)
            if i is not None and i not in taken:
                idx[fld] = i
                taken.add(i)
                break
    notes: list[str] = []
    angles = [f for f in ("heading", "course", "heading_acc") if f in idx]
    if angles and heading_unit is None and not _is_own_layout(header):
        cols = ", ".join(repr(header[idx[f]]) for f in angles)
        notes.append(
            f"ignored {cols}: the heading unit is not known (give --heading-unit rad, deg or "
            "azimuth_deg to use it); positions are used"
        )
        for f in angles:
            idx.pop(f)
    if any(header[i] != f for f, i in idx.items()) or heading_unit is not None:
        # said whenever a column was found under another name (or a unit was given)
        used = ", ".join(f"{f}={header[i]}" for f, i in idx.items())
        unit = heading_unit if heading_unit and "heading" in idx else None
        notes.insert(0, f"columns used: {used}" + (f" (headings in {unit})" if unit else ""))
    return idx, notes


__all__ = ["ALIASES", "FIX_NAMES", "fix_name", "iso_to_unix", "parse_time", "read_csv"]

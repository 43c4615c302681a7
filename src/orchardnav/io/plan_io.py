"""Coverage plans on disk: one straight strip per line of a table, or GeoJSON lines.

A coverage plan is the reference of a drive over many strips (scanlines, rows, passes):
:func:`read_plan` returns a :class:`StripPlan` (ENU metres about a datum).

* **strip table** (CSV, ``,`` ``;`` or tab, ``#`` comments), the wide layout of
  :func:`orchardnav.io.rows_io.read_rows`: an id column (``id``, ``strip``, ``scanline``,
  ``row``, ``name``, ``line``; default 1, 2, ...) and ``start_lat, start_lon, end_lat,
  end_lon`` or ``start_x, start_y, end_x, end_y`` (aliases ``lat1 .. lon2``, ``x1 .. y2``),
  or the long layout (``id`` and ``lat, lon`` or ``x, y``, one point a line; the first and
  last point of a strip are its ends). An optional include flag column (``include``,
  ``included``, ``enabled``, ``active``, ``use``): ``1/true/yes/y/x`` include the strip,
  ``0/false/no/n`` or empty leave it out of the statistics (its passes are still
  matched to it, so they are not mistaken for a neighbour's; their epochs count as
  ``excluded_strip``); or an exclusion flag column (``exclude``, ``excluded``, ``skip``),
  the other way round. Other columns are ignored.
* **GeoJSON**: a ``MultiLineString`` (strips 1, 2, ... in order), or a ``Feature`` /
  ``FeatureCollection`` of ``LineString``/``MultiLineString`` features (id from the
  feature's ``properties`` ``id``, ``strip``, ``scanline``, ``name`` or ``row``, else the
  feature ``id``, else its position; ``include: false`` or ``exclude: true`` leaves a
  strip out).
  Coordinates ``[lon, lat]``; with ``crs`` they are x, y in that CRS.

x/y strip tables are local ENU metres, or projected coordinates with ``crs="EPSG:NNNN"``
(pyproj, the ``crs`` extra). The datum is the given one, else the first strip's start.
A strip is the straight line from its first to its last point (intermediate points are
ignored).

Excluded strips are set aside before any check: one without two finite ends, shorter
than :data:`MIN_STRIP_M` or with the id of another strip is dropped (a note says so);
the others stay in the plan (a pass driving one is not given to a neighbour). Of the
included strips, one shorter than :data:`MIN_STRIP_M` (zero length too) is skipped
with a note (``StripPlan.notes``); empty coordinates, a duplicate id or no included
strip left refuse the plan (one line).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from orchardnav._types import Array, BoolArray
from orchardnav.errors import UserError
from orchardnav.geometry.datum import Datum, to_enu
from orchardnav.io.route_io import _find, _read_text, _table, parse_json

_INCLUDE = ("include", "included", "enabled", "active", "use")
_EXCLUDE = ("exclude", "excluded", "skip")
#: Shortest strip of a plan [m]; a shorter included strip is skipped with a note.
MIN_STRIP_M = 1.0
_YES = {"1", "true", "yes", "y", "x", "t"}
_NO = {"0", "false", "no", "n", "f", ""}
_PROP_ID = ("id", "strip", "scanline", "name", "row")


@dataclass(frozen=True, eq=False)
class StripPlan:
    """Straight strips: ``a`` and ``b`` (K, 2) start and end [m, ENU about ``datum``];
    ``notes``: the strips the reader left out, and why."""

    ids: tuple[str, ...]
    a: Array
    b: Array
    datum: Datum | None
    source: str = ""
    include: BoolArray = field(default_factory=lambda: np.ones(0, dtype=bool))
    notes: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if self.include.size == 0:
            object.__setattr__(self, "include", np.ones(len(self.ids), dtype=bool))

    def __len__(self) -> int:
        return len(self.ids)

    @property
    def length(self) -> Array:
        """Strip lengths [m]."""
        return np.hypot(*(self.b - self.a).T)

    @property
    def yaw(self) -> Array:
        """ENU yaw [rad] of each strip, start -> end."""
        d = self.b - self.a
        return np.arctan2(d[:, 1], d[:, 0])


def is_plan_file(path: str | os.PathLike[str]) -> bool:
    """Whether a reference file is a coverage plan (strip table or several lines)."""
    from orchardnav.io.rows_io import _wide_columns

    fp = FsPath(path)
    if not fp.is_file():
        return False
    text = _read_text(fp, "reference file")
    if fp.suffix.lower() in (".geojson", ".json") or text.lstrip().startswith("{"):
        try:
            return len(_geojson_lines(parse_json(text, fp), fp)) > 1
        except UserError:
            return False
    try:
        header = _table(text, fp, _rows_limit(), "plan lines").header
    except UserError:
        return False
    return _wide_columns(header) is not None


def _rows_limit() -> Any:
    from orchardnav import limits

    return limits.WAYPOINTS


def _flag(value: Any, where: str) -> bool:
    if isinstance(value, bool):
        return value
    s = str(value).strip().lower()
    if s in _YES:
        return True
    if s in _NO:
        return False
    raise UserError(f"{where}: include flag {value!r} is not 1/0, true/false or yes/no")


def _geojson_lines(obj: Any, path: FsPath) -> list[tuple[str, list[Any], bool]]:
    """(id, coordinates, include) of every line of a GeoJSON plan."""
    out: list[tuple[str, list[Any], bool]] = []

    def add(g: Any, fid: str | None, inc: bool) -> None:
        if not isinstance(g, dict):
            raise UserError(f"{path}: GeoJSON geometry is not an object")
        kind, c = g.get("type"), g.get("coordinates") or []
        if kind == "LineString":
            out.append((fid or str(len(out) + 1), c, inc))
        elif kind == "MultiLineString":
            for k, line in enumerate(c):
                sub = f"{fid}.{k + 1}" if fid and len(c) > 1 else fid
                out.append((sub or str(len(out) + 1), line, inc))
        else:
            raise UserError(f"{path}: GeoJSON plan geometry {kind!r} is not a (Multi)LineString")

    def feature(f: Any, k: int) -> None:
        if not isinstance(f, dict):
            raise UserError(f"{path}: GeoJSON feature {k + 1} is not an object")
        props = f.get("properties") or {}
        fid = next((str(props[n]) for n in _PROP_ID if props.get(n) not in (None, "")), None)
        if fid is None and f.get("id") is not None:
            fid = str(f["id"])
        where = f"{path}: feature {k + 1}"
        inc = _flag(props.get("include", True), where)
        if "exclude" in props:
            inc = inc and not _flag(props["exclude"], where)
        add(f.get("geometry"), fid, inc)

    kind = obj.get("type") if isinstance(obj, dict) else None
    if kind == "FeatureCollection":
        for k, f in enumerate(obj.get("features") or []):
            feature(f, k)
    elif kind == "Feature":
        feature(obj, 0)
    elif kind in ("LineString", "MultiLineString"):
        add(obj, None, True)
    else:
        raise UserError(f"{path}: GeoJSON type {kind!r} is not a coverage plan")
    return out


def _line_ends(sid: str, coords: Any, path: FsPath) -> Array:
    """(4,) first and last point of a GeoJSON line (NaN for fewer than two points)."""
    try:
        p = np.array([[float(q[0]), float(q[1])] for q in coords], dtype=float).reshape(-1, 2)
    except (TypeError, ValueError, IndexError):
        raise UserError(f"{path}: strip {sid!r}: coordinates must be number pairs") from None
    return np.r_[p[0], p[-1]] if p.shape[0] >= 2 else np.full(4, np.nan)


def _plan_geojson(text: str, path: FsPath, datum: Datum | None, crs: str | None) -> StripPlan:
    lines = _geojson_lines(parse_json(text, path), path)
    if not lines:
        raise UserError(f"{path}: GeoJSON plan has no lines")
    inc = np.array([i for _, _, i in lines], dtype=bool)
    ends = []
    for sid, coords, on in lines:
        try:
            ends.append(_line_ends(sid, coords, path))
        except UserError:
            if on:
                raise
            ends.append(np.full(4, np.nan))  # an excluded strip: dropped, not checked
    e = np.array(ends)  # (K, 4): x/lon, y/lat of start and end
    bad = np.flatnonzero(inc & ~np.all(np.isfinite(e), axis=1))
    if bad.size:
        raise UserError(f"{path}: strip {lines[bad[0]][0]!r} needs two finite points")
    if crs is not None:
        from orchardnav.io.rows_io import to_geodetic_from_crs

        lat_a, lon_a = to_geodetic_from_crs(e[:, 0], e[:, 1], crs)
        lat_b, lon_b = to_geodetic_from_crs(e[:, 2], e[:, 3], crs)
    else:
        lat_a, lon_a, lat_b, lon_b = e[:, 1], e[:, 0], e[:, 3], e[:, 2]
        both = np.r_[lat_a[inc], lat_b[inc]], np.r_[lon_a[inc], lon_b[inc]]
        if np.any(np.abs(both[0]) > 90) or np.any(np.abs(both[1]) > 360):
            raise UserError(f"{path}: coordinates are not [lon, lat] degrees (give --crs)")
    if datum is None:
        k0 = int(np.argmax(inc)) if inc.any() else 0
        datum = (float(lat_a[k0]), float(lon_a[k0]), 0.0)
    a = np.column_stack(to_enu(lat_a, lon_a, datum))
    b = np.column_stack(to_enu(lat_b, lon_b, datum))
    return _checked(path, [s for s, _, _ in lines], a, b, inc, datum)


def _strip_flags(text: str, path: FsPath, first_lines: list[int]) -> BoolArray:
    """Include flag of every strip (its first line's ``include`` and ``exclude`` cells)."""
    table = _table(text, path, _rows_limit(), "plan lines")
    i, j = _find(table.header, _INCLUDE), _find(table.header, _EXCLUDE)
    if i is None and j is None:
        return np.ones(len(first_lines), dtype=bool)
    flag: dict[int, bool] = {}
    for ln, r in table.rows():
        where = f"{path}: line {ln}"
        on = i is None or _flag(r[i] if i < len(r) else "", where)
        flag[ln] = on and not (j is not None and _flag(r[j] if j < len(r) else "", where))
    return np.array([flag[ln] for ln in first_lines], dtype=bool)


def _plan_csv(text: str, fp: FsPath, datum: Datum | None, crs: str | None) -> StripPlan:
    from orchardnav.geometry.datum import to_geodetic
    from orchardnav.io.rows_io import row_points

    got = row_points(fp, text, crs)
    inc = _strip_flags(text, fp, got.lines)
    empty = [ln for ln, on in zip(got.empty_lines, inc, strict=True) if on and ln]
    if empty:
        raise UserError(f"{fp}: line {empty[0]}: empty coordinate")
    a = np.array([p[0] for p in got.points], dtype=float).reshape(-1, 2)
    b = np.array([p[-1] for p in got.points], dtype=float).reshape(-1, 2)
    own = got.datum
    if own is not None and datum is not None and own[:2] != datum[:2]:
        for arr in (a, b):
            lat, lon = to_geodetic(arr[:, 0], arr[:, 1], own)
            arr[:] = np.column_stack(to_enu(lat, lon, datum))
    return _checked(fp, got.ids, a, b, inc, datum or own)


def _checked(
    fp: FsPath, ids: list[str], a: Array, b: Array, inc: BoolArray, datum: Datum | None
) -> StripPlan:
    """The plan of the usable strips (rules in the module docstring), with its notes."""
    length = np.hypot(*(b - a).T)
    ok_len = np.isfinite(length) & (length >= MIN_STRIP_M)
    seen: set[str] = set()
    for sid in (s for s, on in zip(ids, inc, strict=True) if on):
        if sid in seen:
            raise UserError(f"{fp}: strip id {sid!r} appears more than once")
        seen.add(sid)
    keep = inc & ok_len
    notes = [
        f"strip {ids[k]!r} is {length[k]:.3f} m long (at least {MIN_STRIP_M:g} m): skipped"
        for k in np.flatnonzero(inc & ~ok_len)
    ]
    dropped = []
    for k in np.flatnonzero(~inc):
        if ok_len[k] and ids[k] not in seen:
            keep[k] = True
            seen.add(ids[k])
        elif not np.isfinite(length[k]):
            dropped.append(f"{ids[k]!r} (no two ends)")
        else:
            dropped.append(f"{ids[k]!r} ({length[k]:.3f} m long)" if not ok_len[k]
                           else f"{ids[k]!r} (id repeated)")  # fmt: skip
    if dropped:
        notes.append(f"excluded strips left out of the plan: {', '.join(dropped)}")
    if not (inc & ok_len).any():
        why = "excluded by its include flag" if not inc.any() else "excluded or too short"
        raise UserError(f"{fp}: every strip is {why}")
    k = np.flatnonzero(keep)
    return StripPlan(tuple(ids[i] for i in k), a[k], b[k], datum, str(fp), inc[k], tuple(notes))


def read_plan(
    path: str | os.PathLike[str], datum: Datum | None = None, crs: str | None = None
) -> StripPlan:
    """A coverage plan from a strip table or GeoJSON lines (see the module docstring)."""
    fp = FsPath(path)
    text = _read_text(fp, "coverage plan (strip CSV or GeoJSON)")
    if fp.suffix.lower() in (".geojson", ".json") or text.lstrip().startswith("{"):
        return _plan_geojson(text, fp, datum, crs)
    return _plan_csv(text, fp, datum, crs)


def plan_spacing(plan: StripPlan, parallel_deg: float = 20.0) -> float:
    """Median distance [m] between neighbouring strips: for each strip, the nearest
    perpendicular distance of another near-parallel strip's midpoint to its line (NaN
    for a plan of one strip)."""
    k = len(plan)
    if k < 2:
        return math.nan
    yaw, mid = plan.yaw, 0.5 * (plan.a + plan.b)
    nearest = []
    for i in range(k):
        n = np.array([-math.sin(yaw[i]), math.cos(yaw[i])])
        d = np.abs((mid - plan.a[i]) @ n)
        dyaw = np.abs(np.angle(np.exp(2j * (yaw - yaw[i])))) / 2.0  # direction either way
        ok = (np.arange(k) != i) & (dyaw < math.radians(parallel_deg)) & (d > 0.01)
        if ok.any():
            nearest.append(float(d[ok].min()))
    return float(np.median(nearest)) if nearest else math.nan


__all__ = ["MIN_STRIP_M", "StripPlan", "is_plan_file", "plan_spacing", "read_plan"]

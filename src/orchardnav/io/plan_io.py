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
  ``0/false/no/n`` or empty leave it out of the statistics (its epochs are still
  assigned to it, so they are not mistaken for a neighbour's; they count as
  ``excluded_strip``). Other columns are ignored.
* **GeoJSON**: a ``MultiLineString`` (strips 1, 2, ... in order), or a ``Feature`` /
  ``FeatureCollection`` of ``LineString``/``MultiLineString`` features (id from the
  feature's ``properties`` ``id``, ``strip``, ``scanline``, ``name`` or ``row``, else the
  feature ``id``, else its position; ``include: false`` leaves a strip out).
  Coordinates ``[lon, lat]``; with ``crs`` they are x, y in that CRS.

x/y strip tables are local ENU metres, or projected coordinates with ``crs="EPSG:NNNN"``
(pyproj, the ``crs`` extra). The datum is the given one, else the first strip's start.
A strip is the straight line from its first to its last point (intermediate points are
ignored); strips shorter than 1 m are refused.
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
_YES = {"1", "true", "yes", "y", "x", "t"}
_NO = {"0", "false", "no", "n", "f", ""}
_PROP_ID = ("id", "strip", "scanline", "name", "row")


@dataclass(frozen=True, eq=False)
class StripPlan:
    """Straight strips: ``a`` and ``b`` (K, 2) start and end [m, ENU about ``datum``]."""

    ids: tuple[str, ...]
    a: Array
    b: Array
    datum: Datum | None
    source: str = ""
    include: BoolArray = field(default_factory=lambda: np.ones(0, dtype=bool))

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
        inc = _flag(props.get("include", True), f"{path}: feature {k + 1}")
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


def _plan_geojson(text: str, path: FsPath, datum: Datum | None, crs: str | None) -> StripPlan:
    lines = _geojson_lines(parse_json(text, path), path)
    if not lines:
        raise UserError(f"{path}: GeoJSON plan has no lines")
    ends = []
    for sid, coords, _ in lines:
        try:
            p = np.array([[float(q[0]), float(q[1])] for q in coords], dtype=float)
        except (TypeError, ValueError, IndexError):
            raise UserError(f"{path}: strip {sid!r}: coordinates must be number pairs") from None
        if p.shape[0] < 2 or not np.all(np.isfinite(p)):
            raise UserError(f"{path}: strip {sid!r} needs two finite points")
        ends.append((p[0], p[-1]))
    e = np.array([[*a, *b] for a, b in ends])  # (K, 4): x/lon, y/lat of start and end
    if crs is not None:
        from orchardnav.io.rows_io import to_geodetic_from_crs

        lat_a, lon_a = to_geodetic_from_crs(e[:, 0], e[:, 1], crs)
        lat_b, lon_b = to_geodetic_from_crs(e[:, 2], e[:, 3], crs)
    else:
        lat_a, lon_a, lat_b, lon_b = e[:, 1], e[:, 0], e[:, 3], e[:, 2]
        if np.any(np.abs(np.r_[lat_a, lat_b]) > 90) or np.any(np.abs(np.r_[lon_a, lon_b]) > 360):
            raise UserError(f"{path}: coordinates are not [lon, lat] degrees (give --crs)")
    if datum is None:
        datum = (float(lat_a[0]), float(lon_a[0]), 0.0)
    a = np.column_stack(to_enu(lat_a, lon_a, datum))
    b = np.column_stack(to_enu(lat_b, lon_b, datum))
    inc = np.array([i for _, _, i in lines], dtype=bool)
    return StripPlan(tuple(s for s, _, _ in lines), a, b, datum, str(path), inc)


def _include_column(text: str, path: FsPath, n_rows: int, ids: list[str]) -> BoolArray:
    table = _table(text, path, _rows_limit(), "plan lines")
    i = _find(table.header, _INCLUDE)
    if i is None:
        return np.ones(len(ids), dtype=bool)
    from orchardnav.io.rows_io import _ID

    iid = _find(table.header, _ID)
    first: dict[str, bool] = {}
    k = 0
    for k, (ln, r) in enumerate(table.rows()):
        rid = r[iid].strip() if iid is not None and iid < len(r) else str(k + 1)
        if rid not in first:
            first[rid] = _flag(r[i] if i < len(r) else "", f"{path}: line {ln}")
    if len(first) != len(ids):  # wide layout without ids: one strip a line
        return np.array(list(first.values())[: len(ids)], dtype=bool)
    return np.array([first.get(s, True) for s in ids], dtype=bool)


def read_plan(
    path: str | os.PathLike[str], datum: Datum | None = None, crs: str | None = None
) -> StripPlan:
    """A coverage plan from a strip table or GeoJSON lines (see the module docstring)."""
    from orchardnav.geometry.datum import to_geodetic
    from orchardnav.io.rows_io import read_rows

    fp = FsPath(path)
    text = _read_text(fp, "coverage plan (strip CSV or GeoJSON)")
    if fp.suffix.lower() in (".geojson", ".json") or text.lstrip().startswith("{"):
        plan = _plan_geojson(text, fp, datum, crs)
    else:
        rows, own = read_rows(fp, crs=crs)
        ids = [r.id for r in rows]
        a = np.array([r.xy[0] for r in rows], dtype=float)
        b = np.array([r.xy[-1] for r in rows], dtype=float)
        if own is not None and datum is not None and own[:2] != datum[:2]:
            for arr in (a, b):
                lat, lon = to_geodetic(arr[:, 0], arr[:, 1], own)
                arr[:] = np.column_stack(to_enu(lat, lon, datum))
        inc = _include_column(text, fp, len(rows), ids)
        plan = StripPlan(tuple(ids), a, b, datum or own, str(fp), inc)
    if len(set(plan.ids)) != len(plan.ids):
        dup = next(s for s in plan.ids if plan.ids.count(s) > 1)
        raise UserError(f"{fp}: strip id {dup!r} appears more than once")
    short = np.flatnonzero(plan.length < 1.0)
    if short.size:
        k = int(short[0])
        raise UserError(
            f"{fp}: strip {plan.ids[k]!r} is {plan.length[k]:.3f} m long (at least 1 m)"
        )
    if not plan.include.any():
        raise UserError(f"{fp}: every strip is excluded by its include flag")
    return plan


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


__all__ = ["StripPlan", "is_plan_file", "plan_spacing", "read_plan"]

"""A block's rows and headland boundary on disk: ROWS.csv and a boundary GeoJSON.

**ROWS.csv**, one of two layouts (``,`` ``;`` or tab separated, ``#`` comments):

* *wide*, one line per row: an id column (``id``, ``row``, ``name``; optional, default
  1, 2, ...) and the two ends, ``start_lat, start_lon, end_lat, end_lon`` or
  ``start_x, start_y, end_x, end_y`` (aliases ``lat1, lon1, lat2, lon2``, ``x1, y1, x2, y2``);
* *long*, one line per point: ``id`` and ``lat, lon`` (or ``x, y``); the points of a row in
  order along it, first = start, last = end. A row with more than two points is a spline.

Geodetic columns win when both are present; their datum is the first row's start. x/y are
local ENU metres, or coordinates of a projected CRS with ``crs="EPSG:NNNN"`` (through pyproj,
the ``crs`` extra), converted to ENU about the first row's start.

**Boundary**: a GeoJSON ``Polygon`` (outer ring; holes are ignored), bare, in a ``Feature``
or the first polygon of a ``FeatureCollection``. Coordinates ``[lon, lat]`` (RFC 7946) when
the rows have a datum; local x/y metres when the rows are x/y without a CRS; in the CRS's
coordinates with ``crs``. The polygon must be simple (no self-intersection).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path as FsPath
from typing import Any

import numpy as np
from numpy.typing import NDArray

from orchardnav import limits
from orchardnav._types import Array as FloatArray
from orchardnav.errors import UserError
from orchardnav.geometry.polygon import check_polygon
from orchardnav.io.route_io import (
    _LAT,
    _LON,
    _X,
    _Y,
    Datum,
    _find,
    _read_text,
    _table,
    check_datum,
    parse_json,
    to_enu,
)
from orchardnav.paths.block import BlockRoute, Row

_ID = ("id", "row", "row_id", "name", "strip", "strip_id", "scanline", "line")


def _wide_columns(h: list[str]) -> tuple[list[int], bool] | None:
    """Column indices (start a, start b, end a, end b) of the wide layout and whether
    they are geodetic, or None."""
    for names_a, names_b, geodetic in ((_LAT, _LON, True), (_X, _Y, False)):
        for p0, p1, q0, q1 in (("start_", "end_", "", ""), ("", "", "1", "2")):
            cols = [
                _find(h, [p0 + n + q0 for n in names_a]),
                _find(h, [p0 + n + q0 for n in names_b]),
                _find(h, [p1 + n + q1 for n in names_a]),
                _find(h, [p1 + n + q1 for n in names_b]),
            ]
            if all(c is not None for c in cols):
                return [int(c) for c in cols if c is not None], geodetic
    return None


def _to_geodetic_from_crs(x: FloatArray, y: FloatArray, crs: str) -> tuple[FloatArray, FloatArray]:
    try:
        from pyproj import CRS, Transformer  # type: ignore[import-not-found]
    except ImportError:
        raise UserError(f"--crs {crs}: needs pyproj (pip install 'orchardnav[crs]')") from None
    try:
        tr = Transformer.from_crs(CRS.from_user_input(crs), CRS.from_epsg(4326), always_xy=True)
    except Exception as exc:  # pyproj raises its own CRSError
        raise UserError(f"--crs {crs}: not a coordinate reference system ({exc})") from None
    lon, lat = tr.transform(np.asarray(x, float), np.asarray(y, float))
    return np.asarray(lat, float), np.asarray(lon, float)


to_geodetic_from_crs = _to_geodetic_from_crs
"""(lat, lon) [deg] of x/y coordinates in ``crs`` (e.g. ``"EPSG:25832"``), via pyproj."""


@dataclass(frozen=True)
class RowPoints:
    """The rows of a ROWS.csv as read, before any check of their geometry: ``points``
    (one (n, 2) array a row, ENU [m] about ``datum``, NaN where a cell is empty),
    ``lines`` (the file line of each row's first point) and ``empty_lines`` (the first
    line of each row with an empty coordinate, else 0)."""

    ids: list[str]
    points: list[FloatArray]
    lines: list[int]
    empty_lines: list[int]
    datum: Datum | None


def row_points(path: FsPath, text: str, crs: str | None = None) -> RowPoints:
    """Read the rows of a ROWS.csv text (layouts as in the module docstring) without
    checking their geometry; UserError (one line) for missing columns, non-numeric
    cells, the points of a row on lines that are not consecutive, too many rows and
    latitude/longitude out of range. The datum is the first row's start with a fix."""
    table = _table(text, path, limits.WAYPOINTS, "row points")
    h = table.header
    iid = _find(h, _ID)
    wide = _wide_columns(h)
    ids: list[str] = []
    groups: list[NDArray[np.intp]] = []
    if wide is not None:
        cols, geodetic = wide
        want = {f"c{i}": c for i, c in enumerate(cols)}
        got, txt, lines = table.columns(want, {"id": iid} if iid is not None else None)
        a = np.column_stack([got[f"c{i}"] for i in range(4)]).reshape(-1, 2)
        lines = np.repeat(lines, 2)  # two points a line
        n = lines.size // 2
        ids = txt["id"] if iid is not None else [str(i + 1) for i in range(n)]
        groups = [np.array([2 * k, 2 * k + 1]) for k in range(n)]
    else:
        ilat, ilon, ix, iy = _find(h, _LAT), _find(h, _LON), _find(h, _X), _find(h, _Y)
        has_geo = ilat is not None and ilon is not None
        if iid is None or not (has_geo or (ix is not None and iy is not None)):
            raise UserError(
                f"{path}: needs columns id,start_x,start_y,end_x,end_y (or start_lat, ...; "
                f"or id,x,y / id,lat,lon one point a line); found {', '.join(h) or 'none'}"
            )
        geodetic = has_geo
        ia, ib = (ilat, ilon) if geodetic else (ix, iy)
        assert ia is not None and ib is not None
        got, txt, lines = table.columns({"a": ia, "b": ib}, {"id": iid})
        a = np.column_stack([got["a"], got["b"]])
        order: dict[str, list[int]] = {}
        for k, rid in enumerate(txt["id"]):
            order.setdefault(rid, []).append(k)
        for rid, ks in order.items():
            if np.any(np.diff(ks) != 1):
                raise UserError(f"{path}: the points of row {rid!r} are not on consecutive lines")
            ids.append(rid)
            groups.append(np.array(ks))
    limits.check(len(ids), limits.ROWS, "rows", str(path))
    pts = [a[g] for g in groups]
    empty = [int(lines[g][~np.all(np.isfinite(a[g]), axis=1)][:1].sum()) for g in groups]
    datum = _rows_datum(pts, geodetic, crs, path)
    if geodetic and datum is not None:
        pts = [np.column_stack(to_enu(p[:, 0], p[:, 1], datum)) for p in pts]
    elif crs is not None and datum is not None:
        conv = []
        for p in pts:
            lat, lon = _to_geodetic_from_crs(p[:, 0], p[:, 1], crs)
            conv.append(np.column_stack(to_enu(lat, lon, datum)))
        pts = conv
    return RowPoints(ids, pts, [int(lines[g[0]]) for g in groups], empty, datum)


def _rows_datum(
    pts: list[FloatArray], geodetic: bool, crs: str | None, path: FsPath
) -> Datum | None:
    """The datum of rows read as lat/lon (or x/y in ``crs``): the first finite start."""
    if not (geodetic or crs is not None):
        return None
    starts = [p[0] for p in pts if p.size and np.all(np.isfinite(p[0]))]
    if not starts:
        return None
    if geodetic:
        allp = np.concatenate(pts)
        if np.any(np.abs(allp[:, 0]) > 90) or np.any(np.abs(allp[:, 1]) > 360):
            raise UserError(f"{path}: latitude/longitude out of range (expected degrees)")
        lat0, lon0 = float(starts[0][0]), float(starts[0][1])
    else:
        assert crs is not None
        la, lo = _to_geodetic_from_crs(starts[0][:1], starts[0][1:], crs)
        lat0, lon0 = float(la[0]), float(lo[0])
    datum = check_datum(lat0, lon0)
    assert datum is not None
    return datum


def read_rows(
    file: str | os.PathLike[str], crs: str | None = None
) -> tuple[list[Row], Datum | None]:
    """Rows (ENU metres) and the datum (None for local x/y) from a ROWS.csv.

    Raises :class:`UserError` (one line) for a missing or unreadable file, missing
    columns, non-numeric or empty cells, fewer than two rows, or a row with fewer than two
    distinct points."""
    path = FsPath(file)
    got = row_points(path, _read_text(path, "rows CSV"), crs)
    bad = [ln for ln in got.empty_lines if ln]
    if bad:
        raise UserError(f"{path}: line {min(bad)}: empty coordinate")
    if len(got.ids) < 2:
        raise UserError(f"{path}: a block needs at least 2 rows, got {len(got.ids)}")
    rows = []
    for rid, p in zip(got.ids, got.points, strict=True):
        keep = np.r_[True, np.hypot(*np.diff(p, axis=0).T) > 1e-3]
        p = p[keep]
        if p.shape[0] < 2:
            raise UserError(f"{path}: row {rid!r} needs two distinct points (start and end)")
        rows.append(Row(str(rid), p))
    return rows, got.datum


def _polygon_coords(obj: Any, path: FsPath) -> list[Any]:
    kind = obj.get("type") if isinstance(obj, dict) else None
    if kind == "FeatureCollection":
        for f in obj.get("features") or []:
            g = f.get("geometry") if isinstance(f, dict) else None
            if isinstance(g, dict) and g.get("type") in ("Polygon", "MultiPolygon"):
                return _polygon_coords(g, path)
        raise UserError(f"{path}: GeoJSON FeatureCollection has no Polygon")
    if kind == "Feature":
        return _polygon_coords(obj.get("geometry"), path)
    if kind == "Polygon":
        rings = obj.get("coordinates") or []
        if not rings:
            raise UserError(f"{path}: GeoJSON Polygon has no coordinates")
        return rings[0]
    if kind == "MultiPolygon":
        polys = obj.get("coordinates") or []
        if len(polys) != 1 or not polys[0]:
            raise UserError(f"{path}: GeoJSON MultiPolygon must hold exactly one polygon")
        return polys[0][0]
    raise UserError(f"{path}: GeoJSON type {kind!r} is not a Polygon, Feature or FeatureCollection")


def read_boundary(
    file: str | os.PathLike[str], datum: Datum | None = None, crs: str | None = None
) -> FloatArray:
    """The headland boundary (K, 2) in ENU metres from a GeoJSON polygon (see the module
    docstring for its coordinates). Refuses a broken file, another geometry, fewer than 3
    vertices and a self-intersecting polygon (one line)."""
    path = FsPath(file)
    obj = parse_json(_read_text(path, "boundary GeoJSON"), path)
    ring = _polygon_coords(obj, path)
    limits.check(len(ring), limits.WAYPOINTS, "boundary vertices", str(path))
    try:
        arr = np.array([[float(p[0]), float(p[1])] for p in ring], dtype=float)
    except (TypeError, ValueError, IndexError):
        raise UserError(f"{path}: GeoJSON coordinates must be number pairs") from None
    if arr.size and not np.all(np.isfinite(arr)):
        raise UserError(f"{path}: boundary coordinates are not finite")
    if crs is not None:
        if datum is None:
            raise UserError(f"{path}: a boundary in --crs {crs} needs rows in that CRS")
        lat, lon = _to_geodetic_from_crs(arr[:, 0], arr[:, 1], crs)
        arr = np.column_stack(to_enu(lat, lon, datum))
    elif datum is not None:
        if np.any(np.abs(arr[:, 1]) > 90) or np.any(np.abs(arr[:, 0]) > 360):
            raise UserError(f"{path}: boundary coordinates are not [lon, lat] degrees")
        arr = np.column_stack(to_enu(arr[:, 1], arr[:, 0], datum))
    return check_polygon(arr, str(path))


def write_rows_csv(rows: list[Row], out: str | os.PathLike[str]) -> FsPath:
    """Write rows (ENU metres, two or more points each) in the long layout ``id,x,y``."""
    out = FsPath(out)
    with open(out, "w", encoding="utf-8") as fh:
        fh.write("id,x,y\n")
        for r in rows:
            for x, y in r.xy:
                fh.write(f"{r.id},{float(x)!r},{float(y)!r}\n")
    return out


def write_boundary_geojson(
    poly: FloatArray, out: str | os.PathLike[str], datum: Datum | None = None
) -> FsPath:
    """Write a polygon as a GeoJSON Feature: [lon, lat] with a datum, else local x/y."""
    from orchardnav.geometry.datum import to_geodetic

    out = FsPath(out)
    ring = np.asarray(poly, float)
    if datum is not None:
        lat, lon = to_geodetic(ring[:, 0], ring[:, 1], datum)
        ring = np.column_stack([lon, lat])
    coords = [[float(a), float(b)] for a, b in ring]
    coords.append(coords[0])
    feat = {
        "type": "Feature",
        "properties": {"generator": "orchardnav", "kind": "headland boundary"},
        "geometry": {"type": "Polygon", "coordinates": [coords]},
    }
    out.write_text(json.dumps(feat, indent=1, allow_nan=False) + "\n", encoding="utf-8")
    return out


def write_segments_csv(br: BlockRoute, out: str | os.PathLike[str]) -> FsPath:
    """One line per segment of a block route: ``segment, kind, row, turn, turn_type,
    direction, s_start, s_end`` (row id for ``row`` segments, turn index and type for
    ``turn``/``reverse`` segments; direction +1 forwards, -1 backwards; metres)."""
    out = FsPath(out)
    p = br.path
    seg = np.asarray(p.segment)
    cut = np.flatnonzero(np.diff(seg)) + 1
    lo, hi = np.r_[0, cut], np.r_[cut, seg.size] - 1
    with open(out, "w", encoding="utf-8") as fh:
        fh.write("segment,kind,row,turn,turn_type,direction,s_start,s_end\n")
        for a, b in zip(lo.tolist(), hi.tolist(), strict=True):
            sid = int(seg[a])
            kind = p.segment_kinds[sid]
            row = br.segment_rows.get(sid, "")
            turn = br.segment_turns.get(sid)
            ttype = br.turns[turn - 1].chosen.type if turn else ""
            fh.write(
                f"{sid},{kind},{row},{turn or ''},{ttype},{int(p.direction[a])},"
                f"{float(p.s[a])!r},{float(p.s[b])!r}\n"
            )
    return out


__all__ = [
    "RowPoints",
    "read_boundary",
    "read_rows",
    "row_points",
    "write_boundary_geojson",
    "write_rows_csv",
    "write_segments_csv",
]

"""Reference routes on disk: route CSV, surveyed waypoints (CSV, GeoJSON). Previews are in
:mod:`orchardnav.report.routes`, datum and lever arm in :mod:`orchardnav.geometry`.

Formats (see ``docs/field-tools.md``):

* **route CSV** (what :func:`write_route_csv` writes): one row per path sample, columns
  ``lat, lon, x, y, heading, curvature, s, segment, kind`` — degrees WGS-84, ENU metres,
  ENU yaw [rad], curvature [1/m] (positive = left), arc length [m], segment id, segment
  kind (``row``, ``turn``, ``lead``, ``path``; ``reverse``: driven backwards, the heading
  is the direction of motion). ``lat``/``lon`` are empty when the route has no datum.
  Floats are written with ``repr`` so a file reads back exactly.
* **waypoint CSV**: a header with ``lat,lon`` (aliases ``latitude``, ``lng``, ``long``,
  ``longitude``) or ``x,y`` (aliases ``e``/``east``/``easting``, ``n``/``north``/
  ``northing``) columns, ``,`` ``;`` or tab separated, ``#`` comment lines. Geodetic
  columns win when both are present.
* **GeoJSON**: a ``LineString`` (or ``MultiPoint``, or ``Point`` features in order) as a
  bare geometry, a ``Feature`` or a ``FeatureCollection``; coordinates ``[lon, lat(, h)]``.

Heights are not used: every geodetic <-> ENU conversion of a route happens at the datum's
height ``h0`` (``orchardnav`` compares horizontal positions; converting the log at the
same height keeps both on the same surface). The datum of geodetic waypoints is their
first point unless one is given; a route CSV's datum is recovered from its own
``lat/lon`` and ``x/y`` columns, so its ``x``/``y`` stay exactly as written.
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Callable, Sequence
from pathlib import Path as FsPath
from typing import Any

import numpy as np
from numpy.typing import NDArray

from orchardnav import limits
from orchardnav.errors import UserError

# Moved to geometry/ (issue 10); re-exported here for code written against route_io.
from orchardnav.geometry.datum import Datum, check_datum, recover_datum, to_enu, to_geodetic
from orchardnav.geometry.lever_arm import antenna_to_reference, reference_to_antenna
from orchardnav.io.text import CsvTable, read_text
from orchardnav.paths.path import Path

ROUTE_COLUMNS: tuple[str, ...] = (
    "lat",
    "lon",
    "x",
    "y",
    "heading",
    "curvature",
    "s",
    "segment",
    "kind",
)
_LAT = ("lat", "latitude")
_LON = ("lon", "lng", "long", "longitude")
_X = ("x", "e", "east", "easting")
_Y = ("y", "n", "north", "northing")
#: Consecutive waypoints closer than this [m] are duplicates (an error, see read_waypoints).
DUPLICATE_TOL = 1e-3


# ------------------------------------------------------------------------------ writers
def _r(v: float) -> str:
    return "" if not math.isfinite(v) else repr(float(v))


def write_route_csv(
    path: Path,
    out: str | os.PathLike[str],
    datum: Datum | None = None,
    progress: Callable[[float], None] | None = None,
) -> FsPath:
    """Write ``path`` as a route CSV (columns :data:`ROUTE_COLUMNS`); lat/lon need ``datum``.

    Written in blocks of rows, so memory stays at the path plus one block; ``progress``
    (fraction done, 0-1) is called after each block.
    """
    out = FsPath(out)
    n = len(path)
    kinds = path.segment_kinds
    block = 50_000
    with open(out, "w", newline="") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(ROUTE_COLUMNS)
        for a in range(0, n, block):
            b = min(a + block, n)
            if datum is not None:
                lat, lon = to_geodetic(path.x[a:b], path.y[a:b], datum)
                lat_s = [_r(v) for v in lat.tolist()]
                lon_s = [_r(v) for v in lon.tolist()]
            else:
                lat_s = lon_s = [""] * (b - a)
            seg = path.segment[a:b].tolist()
            cols = [
                [_r(v) for v in getattr(path, c)[a:b].tolist()]
                for c in ("x", "y", "heading", "curvature", "s")
            ]
            w.writerows(zip(lat_s, lon_s, *cols, seg, [kinds[i] for i in seg], strict=True))
            if progress is not None:
                progress(b / n)
    return out


def write_route_geojson(
    path: Path,
    out: str | os.PathLike[str],
    datum: Datum,
    properties: dict[str, Any] | None = None,
) -> FsPath:
    """Write ``path`` as a GeoJSON Feature with a WGS-84 LineString ([lon, lat], RFC 7946)."""
    out = FsPath(out)
    lat, lon = to_geodetic(path.x, path.y, datum)
    props = {
        "generator": "orchardnav",
        "length_m": path.length,
        "samples": len(path),
        "segment_kinds": list(path.segment_kinds),
        "datum": {"lat": datum[0], "lon": datum[1], "h": datum[2]},
    }
    props.update(properties or {})
    feature = {
        "type": "Feature",
        "properties": props,
        "geometry": {
            "type": "LineString",
            "coordinates": [[float(a), float(b)] for a, b in zip(lon, lat, strict=True)],
        },
    }
    out.write_text(json.dumps(feature, indent=1, allow_nan=False) + "\n")
    return out


# ------------------------------------------------------------------------------ readers
def _read_text(path: FsPath, what: str) -> str:
    """A route/waypoint/rows file's text (size-limited, UTF-8, not empty) or a UserError."""
    return read_text(path, what, limits.ROUTE_FILE, allow_empty=False)


def _table(text: str, path: FsPath, max_rows: limits.Limit, what: str) -> CsvTable:
    """The CSV table of a route/waypoint/rows file (its header must hold a delimiter)."""
    return CsvTable(
        text, path, max_rows, what, "not a CSV with a header naming lat,lon or x,y columns"
    )


def _find(header: Sequence[str], names: Sequence[str]) -> int | None:
    low = [h.strip().lower() for h in header]
    for n in names:
        if n in low:
            return low.index(n)
    return None


class Waypoints:
    """Points read from a file: ``xy`` (K, 2) ENU metres or ``latlon`` (K, 2) degrees."""

    def __init__(
        self,
        source: str,
        xy: NDArray[np.float64] | None = None,
        latlon: NDArray[np.float64] | None = None,
        height: float | None = None,
    ) -> None:
        self.source = source
        self.xy = xy
        self.latlon = latlon
        self.height = height
        self.dense = False  # a sampled route written by orchardnav (not surveyed points)

    @property
    def geodetic(self) -> bool:
        return self.latlon is not None

    def __len__(self) -> int:
        a = self.latlon if self.latlon is not None else self.xy
        return 0 if a is None else int(a.shape[0])


def _is_route_csv(header: Sequence[str]) -> bool:
    low = {h.strip().lower() for h in header}
    return {"x", "y", "heading", "curvature", "s"} <= low


def _check_waypoints(pts: NDArray[np.float64], path: FsPath) -> None:
    """< 2 points, non-finite values and consecutive duplicates are errors (one line)."""
    if pts.shape[0] == 0:
        raise UserError(f"{path}: no waypoints (header only)")
    bad = ~np.all(np.isfinite(pts), axis=1)
    if bad.any():
        raise UserError(
            f"{path}: waypoint {int(np.flatnonzero(bad)[0]) + 1} has an empty or non-finite "
            "coordinate"
        )
    distinct = np.unique(np.round(pts, 12), axis=0).shape[0]
    if distinct < 2:
        raise UserError(f"{path}: a path needs at least 2 distinct waypoints, got {distinct}")


def _check_duplicates(xy: NDArray[np.float64], path: FsPath) -> None:
    d = np.hypot(*np.diff(xy, axis=0).T)
    dup = np.flatnonzero(d < DUPLICATE_TOL)
    if dup.size:
        i = int(dup[0])
        raise UserError(
            f"{path}: waypoints {i + 1} and {i + 2} are duplicates ({d[i]:.4f} m apart; "
            f"{dup.size} such pair(s)); remove the repeated points"
        )


def read_waypoints(path: str | os.PathLike[str]) -> Waypoints:
    """Surveyed waypoints from a CSV (lat,lon or x,y columns) or a GeoJSON file.

    Raises :class:`UserError` (one line) for a missing, empty or unreadable file, a
    missing column, a non-numeric cell, fewer than two distinct points or non-finite
    coordinates. Duplicates are checked by :func:`read_route` (in metres, after projection).
    """
    path = FsPath(path)
    text = _read_text(path, "waypoint CSV or GeoJSON file")
    if path.suffix.lower() in (".geojson", ".json") or text.lstrip().startswith("{"):
        return _read_geojson(text, path)
    table = _table(text, path, limits.WAYPOINTS, "waypoints")
    header = table.header
    ilat, ilon = _find(header, _LAT), _find(header, _LON)
    ix, iy = _find(header, _X), _find(header, _Y)
    has_xy = ix is not None and iy is not None
    if ilat is not None and ilon is not None:
        got, _, _ = table.columns({header[ilat]: ilat, header[ilon]: ilon})
        lat, lon = got[header[ilat]], got[header[ilon]]
        # lat/lon win, unless they are empty and x/y are there (a route without a datum)
        if not has_xy or np.any(np.isfinite(lat)):
            pts = np.column_stack([lat, lon])
            _check_waypoints(pts, path)
            _check_range(pts, path)
            return Waypoints(str(path), latlon=pts)
    if has_xy:
        assert ix is not None and iy is not None
        got, _, _ = table.columns({header[ix]: ix, header[iy]: iy})
        pts = np.column_stack([got[header[ix]], got[header[iy]]])
        _check_waypoints(pts, path)
        return Waypoints(str(path), xy=pts)
    raise UserError(f"{path}: no lat,lon or x,y columns (columns: {', '.join(header) or 'none'})")


def _check_range(latlon: NDArray[np.float64], path: FsPath) -> None:
    if np.any(np.abs(latlon[:, 0]) > 90.0) or np.any(np.abs(latlon[:, 1]) > 360.0):
        raise UserError(f"{path}: latitude/longitude out of range (expected degrees)")


def parse_json(text: str, path: FsPath) -> Any:
    """JSON of a GeoJSON file; a broken or absurdly nested one is one UserError line."""
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise UserError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from None
    except RecursionError:
        raise UserError(f"{path}: JSON nested too deeply to be GeoJSON") from None


def _read_geojson(text: str, path: FsPath) -> Waypoints:
    obj = parse_json(text, path)
    coords: list[Any] = []

    def geometry(g: Any) -> None:
        if not isinstance(g, dict):
            raise UserError(f"{path}: GeoJSON geometry is not an object")
        kind = g.get("type")
        c = g.get("coordinates")
        if kind == "LineString":
            if coords:
                raise UserError(f"{path}: GeoJSON holds more than one line or point set")
            coords.extend(c or [])
        elif kind == "MultiPoint":
            if coords:
                raise UserError(f"{path}: GeoJSON holds more than one line or point set")
            coords.extend(c or [])
        elif kind == "Point":
            coords.append(c)
        else:
            raise UserError(
                f"{path}: GeoJSON geometry {kind!r} is not a LineString, MultiPoint or Point"
            )

    kind = obj.get("type") if isinstance(obj, dict) else None
    if kind == "FeatureCollection":
        feats = obj.get("features") or []
        geoms = [f.get("geometry") for f in feats if isinstance(f, dict)]
        geoms = [g for g in geoms if g is not None]
        if not geoms:
            raise UserError(f"{path}: GeoJSON FeatureCollection has no geometry")
        types = {g.get("type") for g in geoms if isinstance(g, dict)}
        if len(geoms) > 1 and types != {"Point"}:
            raise UserError(
                f"{path}: GeoJSON FeatureCollection must hold one LineString or Point features "
                f"only (found {', '.join(sorted(str(t) for t in types))})"
            )
        for g in geoms:
            geometry(g)
    elif kind == "Feature":
        geometry(obj.get("geometry"))
    elif kind in ("LineString", "MultiPoint", "Point"):
        geometry(obj)
    else:
        raise UserError(
            f"{path}: GeoJSON type {kind!r} is not a LineString, MultiPoint, Point, Feature "
            "or FeatureCollection"
        )
    try:
        arr = np.array([[float(p[1]), float(p[0])] for p in coords], dtype=float)
        hs = [float(p[2]) for p in coords if len(p) > 2]
    except (TypeError, ValueError, IndexError):
        raise UserError(f"{path}: GeoJSON coordinates must be [lon, lat] number pairs") from None
    arr = arr.reshape(-1, 2)
    _check_waypoints(arr, path)
    _check_range(arr, path)
    height = float(np.mean(hs)) if hs and np.all(np.isfinite(hs)) else None
    wp = Waypoints(str(path), latlon=arr, height=height)
    props = obj.get("properties") if isinstance(obj, dict) else None
    wp.dense = isinstance(props, dict) and props.get("generator") == "orchardnav"
    return wp


def _read_route_csv(
    text: str, path: FsPath, datum: Datum | None, ds: float | None
) -> tuple[Path, Datum | None]:
    table = _table(text, path, limits.PATH_SAMPLES, "route samples")
    low = [h.strip().lower() for h in table.header]
    wanted = {
        name: low.index(name)
        for name in ("lat", "lon", "x", "y", "heading", "curvature", "s", "segment")
        if name in low
    }
    cols, txt, lines = table.columns(wanted, {"kind": low.index("kind")} if "kind" in low else None)
    n = table.n
    if n < 2:
        raise UserError(f"{path}: a route needs at least 2 samples, got {n}")
    for name in ("x", "y", "heading", "curvature", "s"):
        if not np.all(np.isfinite(cols[name])):
            k = int(np.flatnonzero(~np.isfinite(cols[name]))[0])
            raise UserError(f"{path}: line {lines[k]}: column {name!r} is empty or not finite")
    seg = cols.get("segment", np.zeros(n))
    if not np.all(np.isfinite(seg)) or np.any(seg < 0) or np.any(seg != np.round(seg)):
        raise UserError(f"{path}: column 'segment' must hold non-negative integer ids")
    seg = seg.astype(np.intp)
    kinds_col = txt.get("kind")
    n_seg = int(seg.max()) + 1
    limits.check(n_seg, limits.PATH_SAMPLES, "segment ids", str(path))
    kinds = ["path"] * n_seg
    if kinds_col is not None:
        for sid, k in zip(seg.tolist(), kinds_col, strict=True):
            kinds[sid] = k or "path"
    from orchardnav.paths.path import SEGMENT_KINDS

    bad = sorted(set(kinds) - set(SEGMENT_KINDS))
    if bad:
        raise UserError(f"{path}: unknown segment kind(s) {bad} (allowed: {SEGMENT_KINDS})")
    x, y, heading, curv, s = (cols[k] for k in ("x", "y", "heading", "curvature", "s"))

    file_datum: Datum | None = None
    geo = "lat" in cols and "lon" in cols and np.all(np.isfinite(cols["lat"]))
    if geo and np.all(np.isfinite(cols["lon"])):
        file_datum = recover_datum(cols["lat"], cols["lon"], x, y)
        if datum is not None and (datum[0], datum[1]) != (file_datum[0], file_datum[1]):
            # re-express in the requested frame; a frame change is a shift plus a tiny
            # rotation (meridian convergence), applied to the heading too
            xn, yn = to_enu(cols["lat"], cols["lon"], datum)
            rot = math.atan2(yn[-1] - yn[0], xn[-1] - xn[0]) - math.atan2(
                y[-1] - y[0], x[-1] - x[0]
            )
            if math.hypot(x[-1] - x[0], y[-1] - y[0]) < 1.0:
                rot = 0.0
            x, y, heading = xn, yn, heading + rot
            file_datum = datum
    elif datum is not None:
        file_datum = datum
    try:
        p = Path(
            s=s,
            x=x,
            y=y,
            heading=heading,
            curvature=curv,
            segment=seg,
            segment_kinds=tuple(kinds),
        )
        if ds is not None and not math.isclose(p.ds, ds, rel_tol=1e-6):
            raise ValueError("resample")
    except ValueError:
        step = float(np.median(np.diff(s))) if ds is None else float(ds)
        if not (math.isfinite(step) and step > 0):
            raise UserError(f"{path}: column 's' must increase along the route") from None
        from orchardnav.geometry.angles import wrap_angle

        p = Path.from_samples(
            x,
            y,
            heading=wrap_angle(heading),
            curvature=curv,
            segment=seg,
            segment_kinds=tuple(kinds),
            ds=step,
        )
    return p, file_datum


def read_route(
    path: str | os.PathLike[str],
    datum: Datum | None = None,
    ds: float | None = None,
    crs: str | None = None,
) -> tuple[Path, Datum | None]:
    """A reference path from a route CSV, a waypoint CSV or a GeoJSON file.

    Returns ``(Path, datum)``: the datum is the ENU frame the path's x/y are in, or
    ``None`` for a local x/y reference given without a datum.

    * route CSV (columns x, y, heading, curvature, s; written by :func:`write_route_csv`):
      read back as written (resampled only when ``ds`` differs or the samples are not
      uniform); its datum is recovered from the lat/lon columns; a given ``datum`` re-
      expresses the route in that frame.
    * waypoints: cubic B-spline (:meth:`Path.from_waypoints`, ``ds`` default 0.05 m).
      Geodetic waypoints go to ENU about ``datum`` or else their first point (h0 = 0,
      or the mean GeoJSON height). Local x/y waypoints get ``datum`` as their frame.
      Consecutive waypoints closer than 1 mm are an error. With ``crs`` (e.g.
      ``"EPSG:25832"``), x/y waypoints are coordinates of that projected CRS, converted
      to lat/lon through pyproj (the ``crs`` extra) and treated as geodetic waypoints.
    """
    fp = FsPath(path)
    text = _read_text(fp, "route CSV, waypoint CSV or GeoJSON file")
    if fp.suffix.lower() not in (".geojson", ".json") and not text.lstrip().startswith("{"):
        header = _table(text, fp, limits.PATH_SAMPLES, "route samples").header
        if _is_route_csv(header):
            return _read_route_csv(text, fp, datum, ds)
    wp = read_waypoints(fp)
    if crs is not None and wp.xy is not None:
        from orchardnav.io.rows_io import to_geodetic_from_crs

        lat, lon = to_geodetic_from_crs(wp.xy[:, 0], wp.xy[:, 1], crs)
        wp = Waypoints(wp.source, latlon=np.column_stack([lat, lon]))
    xy, datum = _waypoints_enu(wp, fp, datum)
    step = 0.05 if ds is None else ds
    if wp.dense:
        # a route written by write_route_geojson: resample the polyline, no spline (an
        # interpolating spline rings where the curvature jumps between line and arc)
        return Path.from_samples(xy[:, 0], xy[:, 1], ds=step), datum
    return Path.from_waypoints(xy, ds=step), datum


def _waypoints_enu(
    wp: Waypoints, path: FsPath, datum: Datum | None
) -> tuple[NDArray[np.float64], Datum | None]:
    if wp.geodetic:
        assert wp.latlon is not None
        if datum is None:
            h0 = wp.height if wp.height is not None else 0.0
            datum = (float(wp.latlon[0, 0]), float(wp.latlon[0, 1]), h0)
        xy = np.column_stack(to_enu(wp.latlon[:, 0], wp.latlon[:, 1], datum))
    else:
        assert wp.xy is not None
        xy = wp.xy
    _check_duplicates(xy, path)
    return xy, datum


def read_waypoints_enu(
    path: str | os.PathLike[str], datum: Datum | None = None
) -> tuple[NDArray[np.float64], Datum | None]:
    """Waypoints as ENU (K, 2) [m] and the datum used (as :func:`read_route` chooses it).

    Geodetic waypoints go to ENU about ``datum`` or else their first point; local x/y
    waypoints are returned as they are with ``datum`` (possibly None) as their frame.
    Consecutive waypoints closer than :data:`DUPLICATE_TOL` are a :class:`UserError`.
    """
    fp = FsPath(path)
    return _waypoints_enu(read_waypoints(fp), fp, datum)


__all__ = [
    "DUPLICATE_TOL",
    "ROUTE_COLUMNS",
    "Datum",
    "Waypoints",
    "antenna_to_reference",
    "check_datum",
    "read_route",
    "read_waypoints",
    "read_waypoints_enu",
    "recover_datum",
    "reference_to_antenna",
    "to_enu",
    "to_geodetic",
    "write_route_csv",
    "write_route_geojson",
]

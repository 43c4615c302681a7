"""Reference routes on disk: route CSV, surveyed waypoints (CSV, GeoJSON), previews; lever arm.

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
import io
import json
import math
import os
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path as FsPath
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from orchardnav import limits
from orchardnav.errors import UserError
from orchardnav.paths.path import Path

Datum = tuple[float, float, float]
"""(lat0 [deg], lon0 [deg], h0 [m]) of the local ENU frame."""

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
_DATUM_CONSISTENCY_TOL = 0.01  # [m] route CSV: x/y and lat/lon must agree this well

SEGMENT_COLOURS = {
    "row": "tab:green",
    "turn": "tab:blue",
    "lead": "0.5",
    "path": "tab:green",
    "reverse": "tab:purple",
}


# ------------------------------------------------------------------------------ lever arm
def antenna_to_reference(
    x: ArrayLike, y: ArrayLike, yaw: ArrayLike, lever_forward: float, lever_left: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Reference point (e.g. the track centre) from the antenna position, ENU [m].

    The antenna sits ``lever_forward`` [m] ahead of and ``lever_left`` [m] to the left of
    the reference point in the body frame; ``yaw`` [rad] is the vehicle heading. So
    reference = antenna - R(yaw) [lever_forward, lever_left] (the simulator's GNSS model
    puts the antenna at reference + R(yaw) [f, l]). Arrays broadcast.
    """
    x, y, yaw = (np.asarray(v, dtype=float) for v in (x, y, yaw))
    c, s = np.cos(yaw), np.sin(yaw)
    return x - (lever_forward * c - lever_left * s), y - (lever_forward * s + lever_left * c)


def reference_to_antenna(
    x: ArrayLike, y: ArrayLike, yaw: ArrayLike, lever_forward: float, lever_left: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Inverse of :func:`antenna_to_reference`: antenna position from the reference point."""
    return antenna_to_reference(x, y, yaw, -lever_forward, -lever_left)


# ------------------------------------------------------------------------------ datum
def check_datum(lat0: float | None, lon0: float | None, h0: float = 0.0) -> Datum | None:
    """Validate a (lat0, lon0) pair given on the command line; both or neither."""
    if lat0 is None and lon0 is None:
        return None
    if lat0 is None or lon0 is None:
        raise UserError("give both the datum latitude and longitude, or neither")
    lat0, lon0 = float(lat0), float(lon0)
    if not (math.isfinite(lat0) and -90.0 <= lat0 <= 90.0):
        raise UserError(f"datum latitude must be within [-90, 90] degrees, got {lat0}")
    if not (math.isfinite(lon0) and -180.0 <= lon0 <= 360.0):
        raise UserError(f"datum longitude must be within [-180, 360] degrees, got {lon0}")
    return (lat0, lon0, float(h0))


def to_enu(lat: ArrayLike, lon: ArrayLike, datum: Datum) -> tuple[NDArray, NDArray]:
    """Horizontal ENU (x, y) [m] of lat/lon [deg] about ``datum``, at the datum height."""
    from orchardnav.geometry.frames import geodetic_to_enu

    lat = np.asarray(lat, dtype=float)
    e, n, _ = geodetic_to_enu(lat, lon, np.full(lat.shape, datum[2]), *datum)
    return np.asarray(e, dtype=float), np.asarray(n, dtype=float)


def to_geodetic(x: ArrayLike, y: ArrayLike, datum: Datum) -> tuple[NDArray, NDArray]:
    """lat/lon [deg] of ENU (x, y) [m] about ``datum`` (up = 0: the datum height)."""
    from orchardnav.geometry.frames import enu_to_geodetic

    x = np.asarray(x, dtype=float)
    lat, lon, _ = enu_to_geodetic(x, y, np.zeros(x.shape), *datum)
    return np.asarray(lat, dtype=float), np.asarray(lon, dtype=float)


def recover_datum(lat: ArrayLike, lon: ArrayLike, x: ArrayLike, y: ArrayLike) -> Datum:
    """The datum (h0 = 0) about which the points (lat, lon) have ENU coordinates (x, y).

    Starts at the first point shifted by -(x0, y0) and corrects the datum until the first
    point maps onto (x0, y0) (a few fixed-point steps; the ENU map is close to a shift).
    Raises :class:`UserError` when the other points do not agree within 1 cm (the file's
    x/y and lat/lon columns describe different routes).
    """
    lat, lon, x, y = (np.asarray(v, dtype=float) for v in (lat, lon, x, y))
    datum: Datum = (float(lat[0]), float(lon[0]), 0.0)
    la, lo = to_geodetic(-x[0], -y[0], datum)
    datum = (float(la), float(lo), 0.0)
    for _ in range(6):
        e, n = to_enu(lat[0], lon[0], datum)
        rx, ry = float(x[0] - e), float(y[0] - n)
        if math.hypot(rx, ry) < 1e-7:
            break
        la, lo = to_geodetic(-rx, -ry, datum)
        datum = (float(la), float(lo), 0.0)
    e, n = to_enu(lat, lon, datum)
    worst = float(np.max(np.hypot(e - x, n - y)))
    if worst > _DATUM_CONSISTENCY_TOL:
        raise UserError(
            f"the x,y and lat,lon columns disagree by up to {worst:.3f} m; "
            "remove one pair of columns"
        )
    return datum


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


def plot_route(
    path: Path,
    out: str | os.PathLike[str],
    r_min: float | None = None,
    title: str | None = None,
    waypoints: NDArray[np.float64] | None = None,
) -> FsPath:
    """PNG preview: the route coloured by segment kind (violations of ``r_min`` in red,
    waypoints as dots) above its curvature over arc length with the +/- 1/r_min bounds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = FsPath(out)
    fig, (ax, axk) = plt.subplots(
        2, 1, figsize=(10, 8), gridspec_kw={"height_ratios": [3, 1]}, layout="constrained"
    )
    seen: set[str] = set()
    # one run of samples per segment id (ids are contiguous along a route): linear in the
    # samples, not segments x samples
    seg = np.asarray(path.segment)
    cut = np.flatnonzero(np.diff(seg)) + 1
    run_lo = np.r_[0, cut]
    run_hi = np.r_[cut, seg.size]  # exclusive
    first: dict[int, int] = {}
    last: dict[int, int] = {}
    for a, b in zip(run_lo.tolist(), run_hi.tolist(), strict=True):
        sid = int(seg[a])
        first.setdefault(sid, a)
        last[sid] = b - 1
    for sid, kind in enumerate(path.segment_kinds):
        if sid not in first:
            continue
        lo, hi = first[sid], min(last[sid] + 2, len(path))  # close the gap to the next segment
        ax.plot(
            path.x[lo:hi],
            path.y[lo:hi],
            color=SEGMENT_COLOURS.get(kind, "tab:green"),
            lw=1.6,
            label=kind if kind not in seen else None,
        )
        seen.add(kind)
    ax.plot(path.x[0], path.y[0], "k^", ms=8, label="start")
    ax.plot(path.x[-1], path.y[-1], "ks", ms=7, label="end")
    if waypoints is not None:
        ax.plot(waypoints[:, 0], waypoints[:, 1], "k.", ms=5, label="waypoints")
    axk.plot(path.s, path.curvature, color="tab:blue", lw=1.0)
    if r_min is not None:
        bad = np.abs(path.curvature) > 1.0 / r_min + 1e-6
        if bad.any():
            xb = np.where(bad, path.x, np.nan)
            yb = np.where(bad, path.y, np.nan)
            ax.plot(xb, yb, color="tab:red", lw=3.0, label=f"radius < {r_min:g} m")
            axk.plot(path.s, np.where(bad, path.curvature, np.nan), color="tab:red", lw=2.0)
        for k in (1.0 / r_min, -1.0 / r_min):
            axk.axhline(k, color="tab:red", ls="--", lw=0.8)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east x [m]")
    ax.set_ylabel("north y [m]")
    ax.grid(True, lw=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or f"route: {path.length:.1f} m")
    axk.set_xlabel("arc length s [m]")
    axk.set_ylabel("curvature [1/m]")
    axk.grid(True, lw=0.3)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


# ------------------------------------------------------------------------------ readers
def _read_text(path: FsPath, what: str) -> str:
    if path.is_file():
        limits.check_file(path, limits.ROUTE_FILE)
    try:
        data = path.read_bytes()
    except IsADirectoryError:
        raise UserError(f"{path}: is a directory, not a {what}") from None
    except FileNotFoundError:
        raise UserError(f"{path}: no such file") from None
    except OSError as exc:
        raise UserError(f"{path}: cannot read ({exc.strerror or exc})") from None
    if not data.strip():
        raise UserError(f"{path}: empty file")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError:
        raise UserError(f"{path}: not a text file (not UTF-8); expected a {what}") from None


def _num(cell: str, path: FsPath, line: int, col: str) -> float:
    s = cell.strip()
    if s.lower() in ("", "nan", "na", "none", "null"):
        return math.nan
    try:
        return float(s)
    except ValueError:
        raise UserError(f"{path}: line {line}: column {col!r} is not a number: {s!r}") from None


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


def _data_lines(text: str) -> Iterator[tuple[int, str]]:
    """(line number, line) of the non-blank, non-comment lines, without a list of them."""
    for i, ln in enumerate(io.StringIO(text, newline=None), start=1):
        ln = ln.rstrip("\n")
        if ln.strip() and not ln.lstrip().startswith("#"):
            yield i, ln


class _Table:
    """A delimited text table read lazily: the header now, the rows on each pass.

    The header's column count is checked against :data:`orchardnav.limits.CSV_COLUMNS`
    and the number of data rows against ``max_rows`` before any cell is parsed, so a
    hostile file is refused in one cheap scan; the rows are then parsed in one streaming
    pass per call of :meth:`rows` (memory: the text plus the columns asked for).
    """

    def __init__(self, text: str, path: FsPath, max_rows: limits.Limit, what: str) -> None:
        first = next(_data_lines(text), None)
        if first is None:
            raise UserError(f"{path}: empty file (only comments)")
        head = first[1]
        delim = max((",", ";", "\t"), key=head.count)
        if head.count(delim) == 0:
            raise UserError(
                f"{path}: not a CSV with a header naming lat,lon or x,y columns "
                f"(first line: {head[:40]!r})"
            )
        limits.check(head.count(delim) + 1, limits.CSV_COLUMNS, "header", str(path))
        self.text, self.path, self.delim = text, path, delim
        self.header = [h.strip() for h in next(csv.reader([head], delimiter=delim))]
        self.n = sum(1 for _ in _data_lines(text)) - 1
        limits.check(self.n, max_rows, what, str(path))

    def rows(self) -> Iterator[tuple[int, list[str]]]:
        """(line number, cells) of every data row, parsed as the pass goes."""
        line = [0]

        def feed() -> Iterator[str]:
            for i, ln in _data_lines(self.text):
                line[0] = i
                yield ln

        reader = csv.reader(feed(), delimiter=self.delim)
        next(reader, None)  # the header
        for r in reader:
            yield line[0], r

    def columns(
        self, wanted: dict[str, int], strings: dict[str, int] | None = None
    ) -> tuple[dict[str, NDArray[np.float64]], dict[str, list[str]], NDArray[np.intp]]:
        """Numeric columns ``wanted`` (name -> index), string columns ``strings`` and the
        line number of every row, in one pass. One-line UserError for a row whose cell
        count differs from the header's or a non-numeric cell."""
        ncol = len(self.header)
        num = {k: np.empty(self.n) for k in wanted}
        txt: dict[str, list[str]] = {k: [] for k in (strings or {})}
        lines = np.empty(self.n, dtype=np.intp)
        k = 0
        for k, (ln, r) in enumerate(self.rows()):
            if len(r) != ncol:
                raise UserError(f"{self.path}: line {ln}: {len(r)} cells, the header has {ncol}")
            lines[k] = ln
            for name, i in wanted.items():
                num[name][k] = _num(r[i], self.path, ln, name)
            for name, i in (strings or {}).items():
                txt[name].append(r[i].strip())
        return num, txt, lines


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
    table = _Table(text, path, limits.WAYPOINTS, "waypoints")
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
    table = _Table(text, path, limits.PATH_SAMPLES, "route samples")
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
        header = _Table(text, fp, limits.PATH_SAMPLES, "route samples").header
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
    "plot_route",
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

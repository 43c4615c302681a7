"""The ``route`` command group: ``route generate``, ``route fit``, ``route calibration``
and ``route rows`` (CSV, GeoJSON, PNG preview; docs/field-tools.md, docs/routes.md,
docs/calibration.md).

    orchardnav route generate --rows N --length L --spacing D --r-min R --out PREFIX
    orchardnav route fit WAYPOINTS [--r-min R] --out PREFIX
    orchardnav route calibration --out PREFIX [--straight 25] [--radius 4] [--speed 1]
    orchardnav route rows ROWS.csv --out PREFIX [--order ...] [--turn ...]

Heavy imports (numpy, pymap3d, matplotlib) happen inside the commands so that
``orchardnav --help`` stays instant. Bad input is one ``error:`` line and exit code 2.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from orchardnav.cli import _options as opt
from orchardnav.cli.common import Progress
from orchardnav.errors import UserError

route_app = typer.Typer(
    help="Generate or fit reference routes (CSV, GeoJSON, PNG preview).",
    no_args_is_help=True,
    rich_markup_mode=None,  # plain help: "[m]" and "[deg]" stay, flags show as flags
)

_MAX_VIOLATION_LINES = 20


def _prefix(out: Path) -> Path:
    if out.name in ("", ".", ".."):
        raise UserError(f"--out {out}: give a file prefix, e.g. {out / 'route'}")
    if out.is_dir():
        raise UserError(f"--out {out}: is a directory; give a file prefix inside it")
    out.parent.mkdir(parents=True, exist_ok=True)
    return out


def _violation_lines(path: Any, r_min: float) -> list[str]:
    return [
        f"radius violation: s = {a:.2f}-{b:.2f} m, tightest {r:.3f} m < r_min {r_min:g} m"
        for a, b, r in path.radius_violations(r_min)
    ]


def _write_route(
    path: Any,
    out: Path,
    datum: Any,
    r_min: float,
    strict: bool,
    title: str,
    waypoints: Any = None,
) -> None:
    from orchardnav.io.route_io import write_route_csv, write_route_geojson
    from orchardnav.report.console import echo_wrapped, wrote
    from orchardnav.report.routes import plot_route

    if r_min is None or not (r_min > 0):
        raise UserError(f"--r-min must be a positive radius in metres, got {r_min}")
    lines = _violation_lines(path, r_min)
    if strict and lines:
        path.require_min_radius(r_min)
    prefix = _prefix(out)
    prog = Progress(f"writing {len(path)} samples", enabled=sys.stderr.isatty())
    try:
        csv_file = write_route_csv(path, prefix.with_name(prefix.name + ".csv"), datum, prog)
    finally:
        prog.close()
    files = [csv_file]
    if datum is not None:
        files.append(
            write_route_geojson(
                path, prefix.with_name(prefix.name + ".geojson"), datum, {"r_min_m": r_min}
            )
        )
    files.append(plot_route(path, prefix.with_name(prefix.name + ".png"), r_min, title, waypoints))
    kinds = path.segment_kinds
    counts = {k: kinds.count(k) for k in dict.fromkeys(kinds)}
    seg_txt = ", ".join(f"{v} {k}" for k, v in counts.items())
    k_max = float(abs(path.curvature).max())
    echo_wrapped(f"{title}:")
    echo_wrapped(f"  {path.length:.2f} m, {len(kinds)} segment(s) ({seg_txt})", "    ")
    typer.echo(
        f"  {len(path)} samples every {path.ds:.4f} m, "
        f"tightest radius {1.0 / k_max if k_max > 0 else float('inf'):.3f} m"
    )
    if datum is not None:
        typer.echo(f"datum: lat {datum[0]:.9f}, lon {datum[1]:.9f}")
    for line in lines[:_MAX_VIOLATION_LINES]:
        echo_wrapped(line)
    if len(lines) > _MAX_VIOLATION_LINES:
        typer.echo(f"... and {len(lines) - _MAX_VIOLATION_LINES} more violation(s)")
    if lines:
        typer.echo(
            f"warning: {len(lines)} minimum-radius violation(s) (r_min {r_min:g} m)", err=True
        )
    else:
        typer.echo(f"minimum radius {r_min:g} m respected")
    wrote(files)


def _check_route_size(
    rows: int,
    length: float,
    spacing: float,
    r_min: float,
    headland: float,
    lead_in: float,
    lead_out: float,
    ds: float,
) -> None:
    """Refuse a route above the size limits (orchardnav.limits) before generating it."""
    import math

    from orchardnav import limits

    limits.check(rows, limits.ROWS, "--rows")
    limits.check(length, limits.ROW_LENGTH, "--length")
    sizes = (rows, length, spacing, r_min, headland, lead_in, lead_out, ds)
    if all(math.isfinite(v) for v in sizes) and min(rows, length, spacing, r_min, ds) > 0:
        total = limits.route_length(rows, length, spacing, r_min, headland, lead_in, lead_out)
        limits.check_path(total, ds, "route length (--rows x --length, turns, leads)")


@route_app.command("generate")
def route_generate(
    rows: Annotated[int, typer.Option("--rows", help="Number of rows.", show_default=False)],
    length: Annotated[float, typer.Option("--length", help="Row length [m].", show_default=False)],
    spacing: Annotated[
        float, typer.Option("--spacing", help="Row spacing [m].", show_default=False)
    ],
    r_min: Annotated[
        float, typer.Option("--r-min", help="Minimum turning radius [m].", show_default=False)
    ],
    out: opt.RoutePrefix,
    headland: Annotated[
        float, typer.Option("--headland", help="Straight run beyond each row end [m].")
    ] = 5.0,
    lead_in: Annotated[float, typer.Option("--lead-in", help="Straight before row 1 [m].")] = 5.0,
    lead_out: opt.LeadOut = 5.0,
    azimuth: Annotated[
        float,
        typer.Option(
            "--azimuth", help="Row direction [deg, clockwise from north]; 90 = rows run east."
        ),
    ] = 90.0,
    origin_lat: Annotated[
        float | None,
        typer.Option("--origin-lat", help="Latitude of the start of row 1 [deg] (the datum)."),
    ] = None,
    origin_lon: Annotated[
        float | None, typer.Option("--origin-lon", help="Longitude of the start of row 1 [deg].")
    ] = None,
    first_turn: Annotated[
        str, typer.Option("--first-turn", help="left or right: side of the second row.")
    ] = "left",
    ds: opt.SampleSpacing = 0.05,
    strict: opt.Strict = False,
) -> None:
    """Generate a row route: N rows joined by headland turns (omega turns when D < 2 R)."""
    import math

    import numpy as np

    from orchardnav.geometry.angles import wrap_angle
    from orchardnav.geometry.datum import check_datum
    from orchardnav.geometry.frames import azimuth_deg_to_yaw
    from orchardnav.paths import Path as RefPath
    from orchardnav.paths import row_route

    if first_turn not in ("left", "right"):
        raise UserError(f"--first-turn must be 'left' or 'right', not {first_turn!r}")
    if not math.isfinite(azimuth):
        raise UserError("--azimuth must be a finite number of degrees")
    datum = check_datum(origin_lat, origin_lon)
    _check_route_size(rows, length, spacing, r_min, headland, lead_in, lead_out, ds)
    try:
        base = row_route(
            n_rows=rows,
            row_length=length,
            spacing=spacing,
            r_min=r_min,
            headland=headland,
            lead_in=lead_in,
            lead_out=lead_out,
            first_turn=first_turn,
            ds=ds,
        )
    except UserError as exc:  # bad sizes: say which command (a bug propagates)
        raise UserError(f"route generate: {exc}") from None
    yaw = float(azimuth_deg_to_yaw(azimuth))
    c, s_ = math.cos(yaw), math.sin(yaw)
    path = RefPath(
        s=base.s,
        x=c * base.x - s_ * base.y,
        y=s_ * base.x + c * base.y,
        heading=wrap_angle(np.asarray(base.heading) + yaw),
        curvature=base.curvature,
        segment=base.segment,
        segment_kinds=base.segment_kinds,
    )
    title = (
        f"{rows} row(s) x {length:g} m, spacing {spacing:g} m, r_min {r_min:g} m, "
        f"azimuth {azimuth:g} deg"
    )
    _write_route(path, out, datum, r_min, strict, title)


@route_app.command("fit")
def route_fit(
    waypoints: Annotated[
        Path,
        typer.Argument(
            help="Surveyed waypoints: CSV with lat,lon or x,y columns, or GeoJSON "
            "(LineString, MultiPoint or Point features).",
            show_default=False,
        ),
    ],
    out: opt.RoutePrefix,
    r_min: opt.RMin = 2.5,
    datum_lat: Annotated[
        float | None,
        typer.Option(
            "--datum-lat",
            help="Datum latitude [deg]: the ENU origin (default: the first lat/lon waypoint; "
            "for x,y waypoints it places them on the globe).",
        ),
    ] = None,
    datum_lon: opt.DatumLon = None,
    ds: opt.SampleSpacing = 0.05,
    strict: opt.Strict = False,
) -> None:
    """Fit a cubic B-spline through surveyed waypoints and check the minimum radius."""
    from orchardnav.geometry.datum import check_datum
    from orchardnav.io.route_io import read_waypoints_enu
    from orchardnav.paths import Path as RefPath

    if not (ds > 0):
        raise UserError(f"--ds must be a positive spacing in metres, got {ds}")
    xy, datum = read_waypoints_enu(waypoints, check_datum(datum_lat, datum_lon))
    path = RefPath.from_waypoints(xy, ds=ds)
    title = f"B-spline through {xy.shape[0]} waypoints of {waypoints.name}"
    _write_route(path, out, datum, r_min, strict, title, waypoints=xy)


@route_app.command("calibration")
def route_calibration(
    out: Annotated[
        Path,
        typer.Option(
            "--out",
            help="Output prefix: PREFIX.csv, PREFIX.geojson (with a datum), PREFIX.png, "
            "PREFIX.txt (how to drive it).",
            show_default=False,
        ),
    ],
    straight: Annotated[float, typer.Option("--straight", help="Straight length [m].")] = 25.0,
    radius: Annotated[
        float, typer.Option("--radius", help="Turn radius [m] (>= the vehicle's minimum).")
    ] = 4.0,
    speed: Annotated[float, typer.Option("--speed", help="Drive speed [m/s].")] = 1.0,
    origin_lat: Annotated[
        float | None,
        typer.Option("--origin-lat", help="Latitude of the start [deg] (the datum)."),
    ] = None,
    origin_lon: Annotated[
        float | None, typer.Option("--origin-lon", help="Longitude of the start [deg].")
    ] = None,
) -> None:
    """A short drive that makes every calibrated parameter observable."""
    from orchardnav.calibration.route import calibration_route
    from orchardnav.geometry.datum import check_datum
    from orchardnav.report.console import echo_wrapped, wrote

    datum = check_datum(origin_lat, origin_lon)
    route = calibration_route(straight=straight, radius=radius, speed=speed)
    title = (
        f"calibration route: straights {straight:g} m both ways, U-turns and a "
        f"figure-eight of radius {radius:g} m"
    )
    _write_route(route.path, out, datum, radius, False, title)
    note = out.with_name(out.name + ".txt")
    note.write_text(route.note() + "\n", encoding="utf-8")
    echo_wrapped(route.note())
    wrote([note])


_ROWS_OUT_HELP = (
    "Output prefix: PREFIX.csv (route), PREFIX.geojson (with a datum), PREFIX.png, "
    "PREFIX.segments.csv (segment -> row id / turn), PREFIX.report.txt."
)


@route_app.command("rows")
def route_rows(
    rows_csv: Annotated[
        Path,
        typer.Argument(
            help="ROWS.csv: one line per row (id, start and end as lat/lon or x/y), or "
            "one line per point (id, x, y / lat, lon; more than 2 points: a spline).",
            show_default=False,
        ),
    ],
    out: Annotated[Path, typer.Option("--out", help=_ROWS_OUT_HELP, show_default=False)],
    order: Annotated[
        str,
        typer.Option("--order", help="serpentine, skip-N or custom:ID,ID,... (row ids)."),
    ] = "serpentine",
    turn: Annotated[
        str,
        typer.Option("--turn", help="auto, omega, bulb, pivot or three-point (docs/routes.md)."),
    ] = "auto",
    r_min: opt.RMin = 2.5,
    boundary: Annotated[
        Path | None,
        typer.Option(
            "--headland-boundary",
            help="GeoJSON polygon (fence, ditch) every turn must stay inside.",
            show_default=False,
        ),
    ] = None,
    clearance: Annotated[
        float,
        typer.Option("--clearance", help="Smallest distance of a turn to the boundary [m]."),
    ] = 0.5,
    extension: Annotated[
        float,
        typer.Option("--extension", help="Straight beyond the deeper row end before a turn [m]."),
    ] = 0.0,
    lead_in: Annotated[
        float, typer.Option("--lead-in", help="Straight before the first row [m].")
    ] = 5.0,
    lead_out: opt.LeadOut = 5.0,
    crs: Annotated[
        str | None,
        typer.Option(
            "--crs",
            help="x/y are in this projected CRS (e.g. EPSG:32632; needs pyproj, extra 'crs').",
            show_default=False,
        ),
    ] = None,
    ds: opt.SampleSpacing = 0.05,
    strict: Annotated[
        bool,
        typer.Option("--strict", help="A turn that does not fit is an error (exit 2, no files)."),
    ] = False,
) -> None:
    """Route through a real block: rows from their ends, row order, turn types, geofence."""
    from orchardnav.io.route_io import write_route_csv, write_route_geojson
    from orchardnav.io.rows_io import read_boundary, read_rows, write_segments_csv
    from orchardnav.paths.block import block_route
    from orchardnav.report.console import echo_wrapped, width, wrote
    from orchardnav.report.routes import plot_block_route

    rows, datum = read_rows(rows_csv, crs=crs)
    poly = None if boundary is None else read_boundary(boundary, datum, crs)
    br = block_route(
        rows,
        order=order,
        turn=turn,
        r_min=r_min,
        boundary=poly,
        clearance=clearance,
        headland=extension,
        lead_in=lead_in,
        lead_out=lead_out,
        ds=ds,
    )
    typer.echo(br.report_text(width()))
    bad = br.misfits
    if bad and strict:
        t = bad[0]
        raise UserError(
            f"turn {t.index} (row {t.from_row} -> row {t.to_row}, {t.side} headland): "
            f"{t.chosen.type} does not fit: {t.chosen.reason} "
            f"({len(bad)} turn(s) do not fit; no files written)"
        )
    prefix = _prefix(out)

    def named(suffix: str) -> Path:
        return prefix.with_name(prefix.name + suffix)

    files = [write_route_csv(br.path, named(".csv"), datum)]
    if datum is not None:
        props = {
            "r_min_m": r_min,
            "turns": [t.chosen.type for t in br.turns],
            "rows": [r.id for r in br.rows],
        }
        files.append(write_route_geojson(br.path, named(".geojson"), datum, props))
    title = (
        f"{len(br.rows)} rows, {order}, --turn {turn}: {br.path.length:.1f} m, "
        f"{len(br.turns)} turns"
    )
    files.append(plot_block_route(br, named(".png"), title))
    files.append(write_segments_csv(br, named(".segments.csv")))
    rep = named(".report.txt")
    rep.write_text(br.report_text() + "\n", encoding="utf-8")
    files.append(rep)
    if bad:
        echo_wrapped(
            f"warning: {len(bad)} turn(s) do not fit (first: turn {bad[0].index}); "
            "use --strict to make this an error",
            err=True,
        )
    wrote(files)


__all__ = ["route_app", "route_calibration", "route_fit", "route_generate", "route_rows"]

"""Field-tool commands: ``inspect``, ``route generate``, ``route fit``, ``evaluate``, ``replay``.

    orchardnav inspect LOG [--json]
    orchardnav route generate --rows N --length L --spacing D --r-min R --out PREFIX
    orchardnav route fit WAYPOINTS [--r-min R] --out PREFIX
    orchardnav evaluate --reference REF --track LOG [--trim M] [--json] [--out DIR]
    orchardnav replay LOG [--encoders CSV] [--reference REF] [--out DIR]

See docs/field-tools.md. Heavy imports (numpy, pymap3d, pynmea2, pyubx2, rosbags, rich)
happen inside the commands so that ``orchardnav --help`` stays instant. The commands are
module-level functions; :func:`register` adds them to the app. Bad input raises
:class:`~orchardnav.errors.UserError`; ``orchardnav.cli.report_failure`` prints it (one line,
exit 2), and any other exception as a bug (one line, exit 1).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer

from orchardnav import cli_logopts as _lo


def inspect_log(path: Path, fmt: str | None = None, opts: Any = None) -> dict[str, Any]:
    """Summary dict of a log (:meth:`GnssLog.summary` plus ``format``; bags add ``encoders``).
    ``opts``: a :class:`orchardnav.cli_logopts.LogOptions` (CSV columns, time window)."""
    from orchardnav.cli_logopts import LogOptions, read_track
    from orchardnav.errors import UserError
    from orchardnav.io.detect import detect_format

    found = fmt.lower() if fmt else detect_format(path)
    log = read_track(path, found, opts or LogOptions())
    summary = {"format": found, **log.summary()}
    if found == "rosbag":
        from orchardnav.io.rosbag import read_bag

        try:
            enc = read_bag(path, gnss=False).encoders
        except UserError:
            enc = None
        summary["encoders"] = enc.summary() if enc is not None else None
    return summary


def _pct(k: int, n: int) -> str:
    return f"{k}  ({100.0 * k / n:.1f} %)" if n else str(k)


def _epochs_cell(s: dict[str, Any]) -> str:
    """The epoch count and, for NMEA, which sentences formed the epochs:
    ``120 (GGA+RMC 118, GGA only 2)``."""
    n = str(s["epochs"])
    by = s.get("epoch_sentences") or {}
    if not by:
        return n
    parts = [f"{k if '+' in k else k + ' only'} {v}" for k, v in by.items()]
    return f"{n} ({', '.join(parts)})"


def _print_table(s: dict[str, Any]) -> None:
    from rich.table import Table

    from orchardnav.report.console import console, print_titled

    n = s["epochs"]
    table = Table(show_header=True, header_style="bold")
    table.add_column("item", no_wrap=True)
    table.add_column("value")
    table.add_row("format", s["format"])
    table.add_row("time base", s["time_base"])
    if "start_utc" in s:
        table.add_row("start (UTC)", s["start_utc"])
        table.add_row("end (UTC)", s["end_utc"])
    table.add_row("epochs", _epochs_cell(s))
    table.add_row("position epochs", str(s["position_epochs"]))
    table.add_row("time span", f"{s['time_span_s']:.3f} s")
    table.add_row("largest gap", f"{s['max_gap_s']:.3f} s")
    rate = s["rate_hz"]
    table.add_row("rate (median step)", f"{rate:.3f} Hz" if rate is not None else "-")
    for key, count in s["fix_types"].items():
        table.add_row(f"fix {key}", _pct(count, n))
    table.add_row("heading epochs", _pct(s["heading_epochs"], n))
    table.add_row("bad lines", str(s["bad_lines"]))
    skipped = s.get("skipped") or {}
    if skipped:
        top = sorted(skipped.items(), key=lambda kv: (-kv[1], kv[0]))
        table.add_row("skipped", "\n".join(f"{k} {v}" for k, v in top))
    enc = s.get("encoders")
    if enc:
        table.add_row(
            "wheel speeds",
            f"{enc['samples']} ({enc['left_joint']}, {enc['right_joint']})",
        )
    print_titled(console(), str(s["source"]), table)
    _lo.print_notes(s)


# ------------------------------------------------------------------------------ route
route_app = typer.Typer(
    help="Generate or fit reference routes (CSV, GeoJSON, PNG preview).",
    no_args_is_help=True,
    rich_markup_mode=None,  # plain help: "[m]" and "[deg]" stay, flags show as flags
)

_OUT_HELP = "Output prefix: writes PREFIX.csv, PREFIX.geojson (with a datum) and PREFIX.png."
_MAX_VIOLATION_LINES = 20
_STRICT_HELP = "Make a minimum-radius violation an error (exit 2, no files written)."


def _prefix(out: Path) -> Path:
    if out.name in ("", ".", ".."):
        raise _user_error(f"--out {out}: give a file prefix, e.g. {out / 'route'}")
    if out.is_dir():
        raise _user_error(f"--out {out}: is a directory; give a file prefix inside it")
    out.parent.mkdir(parents=True, exist_ok=True)
    return out


def _user_error(msg: str) -> Exception:
    from orchardnav.errors import UserError

    return UserError(msg)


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
        raise _user_error(f"--r-min must be a positive radius in metres, got {r_min}")
    lines = _violation_lines(path, r_min)
    if strict and lines:
        path.require_min_radius(r_min)
    import sys

    from orchardnav.cli_sim import _Progress

    prefix = _prefix(out)
    prog = _Progress(f"writing {len(path)} samples", enabled=sys.stderr.isatty())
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
    out: Annotated[Path, typer.Option("--out", help=_OUT_HELP, show_default=False)],
    headland: Annotated[
        float, typer.Option("--headland", help="Straight run beyond each row end [m].")
    ] = 5.0,
    lead_in: Annotated[float, typer.Option("--lead-in", help="Straight before row 1 [m].")] = 5.0,
    lead_out: Annotated[
        float, typer.Option("--lead-out", help="Straight after the last row [m].")
    ] = 5.0,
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
    ds: Annotated[float, typer.Option("--ds", help="Sample spacing [m].")] = 0.05,
    strict: Annotated[bool, typer.Option("--strict", help=_STRICT_HELP)] = False,
) -> None:
    """Generate a row route: N rows joined by headland turns (omega turns when D < 2 R)."""
    import math

    import numpy as np

    from orchardnav.errors import UserError
    from orchardnav.geometry.angles import wrap_angle
    from orchardnav.geometry.datum import check_datum
    from orchardnav.geometry.frames import azimuth_deg_to_yaw
    from orchardnav.paths import Path as RefPath
    from orchardnav.paths import row_route

    if first_turn not in ("left", "right"):
        raise _user_error(f"--first-turn must be 'left' or 'right', not {first_turn!r}")
    if not math.isfinite(azimuth):
        raise _user_error("--azimuth must be a finite number of degrees")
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
        raise _user_error(f"route generate: {exc}") from None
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
    out: Annotated[Path, typer.Option("--out", help=_OUT_HELP, show_default=False)],
    r_min: Annotated[float, typer.Option("--r-min", help="Minimum turning radius [m].")] = 2.5,
    datum_lat: Annotated[
        float | None,
        typer.Option(
            "--datum-lat",
            help="Datum latitude [deg]: the ENU origin (default: the first lat/lon waypoint; "
            "for x,y waypoints it places them on the globe).",
        ),
    ] = None,
    datum_lon: Annotated[
        float | None, typer.Option("--datum-lon", help="Datum longitude [deg].")
    ] = None,
    ds: Annotated[float, typer.Option("--ds", help="Sample spacing [m].")] = 0.05,
    strict: Annotated[bool, typer.Option("--strict", help=_STRICT_HELP)] = False,
) -> None:
    """Fit a cubic B-spline through surveyed waypoints and check the minimum radius."""
    from orchardnav.geometry.datum import check_datum
    from orchardnav.io.route_io import read_waypoints_enu
    from orchardnav.paths import Path as RefPath

    if not (ds > 0):
        raise _user_error(f"--ds must be a positive spacing in metres, got {ds}")
    xy, datum = read_waypoints_enu(waypoints, check_datum(datum_lat, datum_lon))
    path = RefPath.from_waypoints(xy, ds=ds)
    title = f"B-spline through {xy.shape[0]} waypoints of {waypoints.name}"
    _write_route(path, out, datum, r_min, strict, title, waypoints=xy)


# ------------------------------------------------------------------------------ evaluate
def _print_evaluation(res: dict[str, Any]) -> None:
    """The paper's Table 1 layout: |e_y| in mm and |e_theta| in mrad, per segment and overall."""
    from orchardnav.report.console import compact_table, console, mm, print_titled

    con = console()
    title = (
        f"{Path(res.get('track', 'track')).name} vs "
        f"{Path(res.get('reference_source', 'reference')).name}: |e_y| [mm], |e_θ| [mrad]"
    )
    t = compact_table("")
    cols = ("segment", "n", "max", "min", "mean", "std", "RMSE", "signed")
    for c in (*cols, "θmean", "θstd", "θmax", "fixed"):
        t.add_column(c, justify="left" if c == "segment" else "right", overflow="fold")

    def row(label: str, st: dict[str, Any], style: str | None = None) -> None:
        la, he = st["lateral"], st["heading"]
        n = st.get("epochs", st.get("epochs_used", 0))
        share = st.get("fix_share_used", st.get("fix_share", {})).get("rtk_fixed", 0.0)
        t.add_row(
            label,
            str(n),
            *(mm(la[k]) for k in ("max", "min", "mean", "std", "rmse", "signed_mean")),
            *(mm(he[k]) for k in ("mean", "std", "max")),
            f"{100.0 * share:.0f}%" if n else "-",
            style=style,
        )

    segs = res["segments"]
    if len(segs) > 1:
        for sg in segs:
            row(f"{sg['id']} {sg['kind']}", sg)
        if "rows" in res:
            row("rows", res["rows"], style="bold")
    row("all", res, style="bold")
    print_titled(con, title, t)
    ex = res["excluded"]
    share = ", ".join(f"{k} {100.0 * v:.1f} %" for k, v in res["fix_share"].items() if v > 0)
    con.print(
        f"epochs: {res['epochs_total']} in the log, {res['epochs_used']} used, "
        f"{res['epochs_excluded']} excluded (no fix {ex['no_fix']}, beyond the ends "
        f"{ex['beyond_ends']}, trimmed {ex['trimmed']}; trim {res['trim_m']:g} m)"
    )
    con.print(
        f"fix types (all epochs): {share or '-'}; distance covered {res['distance_m']:.1f} m "
        f"of {res['reference']['length_m']:.1f} m; 'signed' is the mean e_y (left +), "
        "'fixed' the RTK-fixed share"
    )
    if res.get("datum"):
        d = res["datum"]
        con.print(f"datum: lat {d['lat']:.9f}, lon {d['lon']:.9f}")
    _lo.print_notes(res)


def evaluate_files(
    reference: Path,
    track: Path,
    trim: float = 0.0,
    datum_lat: float | None = None,
    datum_lon: float | None = None,
    fmt: str | None = None,
    lever_forward: float = 0.0,
    lever_left: float = 0.0,
    opts: Any = None,
    strip_width: float | None = None,
    strip_angle: float = 20.0,
) -> tuple[dict[str, Any], Any, Any]:
    """(result dict, reference, DriveErrors) of a track file against a reference file.

    The reference is a route (a Path) or, for a coverage plan (strip table, GeoJSON
    lines), a :class:`~orchardnav.io.plan_io.StripPlan` evaluated per strip
    (``res["reference_kind"] == "coverage plan"``). ``opts``: the log options
    (:class:`orchardnav.cli_logopts.LogOptions`)."""
    from orchardnav.cli_logopts import LogOptions, evaluate_plan_files, read_track
    from orchardnav.evaluation.drive import drive_errors, summarize_drive
    from orchardnav.geometry.datum import check_datum
    from orchardnav.io.plan_io import is_plan_file
    from orchardnav.io.route_io import read_route

    opts = opts or LogOptions()
    given = check_datum(datum_lat, datum_lon)
    if is_plan_file(reference):
        return evaluate_plan_files(
            reference, track, trim, given, fmt, lever_forward, lever_left, opts,
            strip_width, strip_angle,
        )  # fmt: skip
    path, datum = read_route(reference, given, crs=opts.crs)
    log = read_track(track, fmt, opts)
    err = drive_errors(path, log, datum, trim, lever_forward, lever_left)
    res = summarize_drive(path, err)
    res.update(
        track=str(track),
        reference_source=str(reference),
        datum=None if datum is None else {"lat": datum[0], "lon": datum[1], "h": datum[2]},
        trim_m=float(trim),
        lever_arm={"forward": float(lever_forward), "left": float(lever_left)},
        reference_kind="route",
        notes=list(log.notes),
    )
    if res["epochs_used"] == 0:
        ex = res["excluded"]
        raise _user_error(
            f"{track}: no epoch can be evaluated against {reference} ({res['epochs_total']} "
            f"epochs: no fix {ex['no_fix']}, beyond the ends {ex['beyond_ends']}, trimmed "
            f"{ex['trimmed']})"
        )
    return res, path, err


def _write_json(res: dict[str, Any], f: Path) -> None:
    f.write_text(json.dumps(res, indent=2, allow_nan=False) + "\n")


# ------------------------------------------------------------------------------ replay
def _load_encoders(enc: Path | None, log_path: Path) -> tuple[Any, str]:
    """Encoders from --encoders (CSV or bag), else from the log itself when it is a bag."""
    from orchardnav.errors import UserError
    from orchardnav.io.detect import detect_format
    from orchardnav.io.rosbag import read_bag

    if enc is not None:
        if enc.exists() and detect_format(enc) == "rosbag":
            got = read_bag(enc, gnss=False).encoders
            if got is None or len(got) == 0:
                raise UserError(f"{enc}: no JointState wheel speeds in the bag")
            return got, str(enc)
        from orchardnav.io.wheel_csv import read_encoder_csv

        return read_encoder_csv(enc), str(enc)
    try:
        if detect_format(log_path) == "rosbag":
            got = read_bag(log_path, gnss=False).encoders
            if got is not None and len(got):
                return got, f"{log_path} (JointState)"
    except UserError:
        pass
    return None, "none (GNSS only)"


def replay_files(
    log_path: Path,
    out: Path,
    encoders: Path | None = None,
    reference: Path | None = None,
    datum_lat: float | None = None,
    datum_lon: float | None = None,
    fmt: str | None = None,
    method: str | None = None,
    vehicle: Path | None = None,
    opts: Any = None,
) -> dict[str, Any]:
    """Replay a log file; writes DIR/estimate.csv, DIR/replay.mcap, DIR/summary.json.
    ``vehicle``: a vehicle.toml whose parameters, lever arm and heading offset the
    navigator uses (for a navigation record: instead of the recorded ones). ``opts``:
    the log options (:class:`orchardnav.cli_logopts.LogOptions`)."""
    from orchardnav.cli_logopts import LogOptions, read_track

    opts = opts or LogOptions()
    vf = None
    if vehicle is not None:
        from orchardnav.vehicle.file import load_vehicle_file

        vf = load_vehicle_file(vehicle)
    from orchardnav.evaluation.replay import replay_log
    from orchardnav.geometry.datum import check_datum
    from orchardnav.io.bagwriter import write_replay_bag
    from orchardnav.io.detect import detect_format
    from orchardnav.io.route_io import read_route

    datum = check_datum(datum_lat, datum_lon)
    if out.exists() and not out.is_dir():  # before the replay, which can take a while
        raise _user_error(f"--out {out}: exists and is not a directory")
    if encoders is None and log_path.exists() and detect_format(log_path) == "rosbag":
        from orchardnav.io.navrecord import is_nav_record

        if is_nav_record(log_path):
            return _replay_record_files(log_path, out, reference, datum, method, vf)
    method = method or "proposed"
    path = None
    if reference is not None:
        path, datum = read_route(reference, datum, crs=opts.crs)
    log = read_track(log_path, fmt, opts)
    if path is not None and datum is None and log.has_geodetic:
        raise _user_error(
            f"{reference}: the reference is in local x,y and the log in lat/lon; give "
            "--datum-lat/--datum-lon (the origin of the reference's x,y)"
        )
    enc, enc_label = _load_encoders(encoders, log_path)
    res = replay_log(log, encoders=enc, reference=path, datum=datum, method=method, vehicle=vf)
    out.mkdir(parents=True, exist_ok=True)
    files = [res.to_csv(out / "estimate.csv")]
    files.append(write_replay_bag(res, out / "replay.mcap", reference=path, overwrite=True))
    summary = res.summary()
    summary.update(
        notes=list(log.notes),
        encoders=enc_label,
        reference=str(reference) if reference is not None else None,
        method=method if enc is not None else f"{method}/gnss-only",
    )
    summary["files"] = [str(f) for f in [*files, out / "summary.json"]]
    _write_json(summary, out / "summary.json")
    return summary


def _replay_record_files(
    log_path: Path,
    out: Path,
    reference: Path | None,
    datum: Any,
    method: str | None,
    vehicle: Any = None,
) -> dict[str, Any]:
    """Replay a navigation record (``run --bag``, the node's ``--record``) as the vehicle."""
    import math

    from orchardnav.evaluation.replay import replay_record
    from orchardnav.io.bagwriter import write_record_bag
    from orchardnav.io.navrecord import read_nav_record
    from orchardnav.io.route_io import read_route

    rec = read_nav_record(log_path)
    path = None
    if reference is not None:
        path, _ = read_route(reference, datum or rec.datum)
    res = replay_record(rec, reference=path, method=method, vehicle=vehicle)
    if out.exists() and not out.is_dir():
        raise _user_error(f"--out {out}: exists and is not a directory")
    out.mkdir(parents=True, exist_ok=True)
    est = out / "estimate.csv"
    with est.open("w") as fh:
        cols = ["t", "x", "y", "theta", "cov_xx", "cov_xy", "cov_yy", "cov_thth",
                "cmd_left", "cmd_right", *(f"mu_{n}" for n in res.mode_names)]  # fmt: skip
        fh.write(",".join(cols) + "\n")
        for k in range(res.t.size):
            P = res.cov[k]
            vals = [res.t[k], *res.pose[k], P[0, 0], P[0, 1], P[1, 1], P[2, 2],
                    *res.commands[k], *res.mode_probs[k]]  # fmt: skip
            fh.write(",".join("" if not math.isfinite(v) else repr(float(v)) for v in vals))
            fh.write("\n")
    meta = dict(rec.meta, source="orchardnav replay", replayed=str(log_path), method=res.method)
    bag = write_record_bag(
        out / "replay.mcap",
        gnss=rec.gnss,
        encoders=rec.encoders,
        t=res.t,
        commands=res.commands,
        pose=res.pose,
        cov=res.cov,
        datum=rec.datum,
        reference=path,
        meta=meta,
        overwrite=True,
    )
    summary = res.summary()
    summary["files"] = [str(f) for f in (est, bag, out / "summary.json")]
    _write_json(summary, out / "summary.json")
    return summary


#: The navigation record's comparison rows of ``replay``: summary key -> label with unit.
_RECORD_DIFFS = {
    "max_command_diff": "max command diff [rad/s]",
    "max_pose_diff": "max pose diff [m, rad]",
}


def _print_replay(s: dict[str, Any]) -> None:
    from rich.markup import escape
    from rich.table import Table

    from orchardnav.report.console import console, print_titled, wrote

    t = Table(show_header=False)
    t.add_column("item", no_wrap=True)
    t.add_column("value", justify="right")
    t.add_row("method", s["method"])
    title = f"replay of {s['source']}"
    if s.get("kind") == "navigation record":
        t.add_row("path", s["path"])
        for k in ("gnss_epochs", "encoder_samples", "commands", "compared"):
            t.add_row(k.replace("_", " "), str(s[k]))
        for k, label in _RECORD_DIFFS.items():
            v = s[k]
            t.add_row(escape(label), "-" if v is None else f"{v:.3g}")
        print_titled(console(), title, t)
        wrote(s["files"])
        return
    enc = s["encoders"]
    if s["encoder_samples"]:
        enc = f"{enc} ({s['encoder_samples']} samples used)"
    t.add_row("encoders", escape(enc))
    t.add_row("reference", escape(s["reference"] or "-"))
    t.add_row("GNSS epochs", str(s["gnss_epochs"]))
    t.add_row("estimates", str(s["estimates"]))
    t.add_row("positions used", str(s["accepted"]))
    for k, v in s["rejected"].items():
        if v:
            t.add_row(f"rejected: {k}", str(v))
    if s["final"]:
        f = s["final"]
        t.add_row(
            "final pose",
            f"x {f['x']:.3f} m, y {f['y']:.3f} m, θ {f['theta']:.4f} rad",
        )
        t.add_row(
            "final 1σ",
            f"{f['sigma_x']:.4f} m, {f['sigma_y']:.4f} m, {f['sigma_theta']:.4f} rad",
        )
    if s["datum"]:
        t.add_row("datum", f"lat {s['datum']['lat']:.9f}, lon {s['datum']['lon']:.9f}")
    print_titled(console(), title, t)
    _lo.print_notes(s)
    wrote(s["files"])


# ------------------------------------------------------------------------------ commands
def inspect_cmd(
    log: Annotated[
        Path,
        typer.Argument(
            help="GNSS log: NMEA, UBX, ROS 1/2 bag (file or directory) or CSV.",
            show_default=False,
        ),
    ],
    as_json: Annotated[
        bool, typer.Option("--json", help="Print the summary as JSON to stdout.")
    ] = False,
    fmt: Annotated[
        str | None,
        typer.Option("--format", help="nmea, ubx, rosbag or csv (default: detected)."),
    ] = None,
    columns: _lo.Columns = None,
    fix_codes: _lo.FixCodes = None,
    heading_unit: _lo.HeadingUnit = None,
    time_base: _lo.TimeBase = None,
    start: _lo.From = None,
    until: _lo.Until = None,
    crs: _lo.Crs = None,
) -> None:
    """Show what is in a log: epochs, time span, rate, fix types, headings, bad lines."""
    opts = _lo.LogOptions(columns, fix_codes, heading_unit, time_base, start, until, crs)
    summary = inspect_log(log, fmt, opts)
    if as_json:
        typer.echo(json.dumps(summary, indent=2, allow_nan=False))
    else:
        _print_table(summary)


def evaluate_cmd(
    reference: Annotated[
        Path,
        typer.Option(
            "--reference",
            help="Reference: route CSV (orchardnav route), waypoint CSV, GeoJSON line, or a "
            "coverage plan (strip table CSV with start/end per strip, or GeoJSON "
            "MultiLineString / lines): then Table 1 per strip.",
            show_default=False,
        ),
    ],
    track: Annotated[
        Path,
        typer.Option(
            "--track", help="Recorded GNSS log (NMEA, UBX, bag, CSV).", show_default=False
        ),
    ],
    trim: Annotated[
        float,
        typer.Option("--trim", help="Drop M metres [m] at each end of every segment or strip."),
    ] = 0.0,
    as_json: Annotated[bool, typer.Option("--json", help="Print the result as JSON.")] = False,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out",
            help="Directory for evaluation.json, errors.csv, path.png, lateral_error.png.",
        ),
    ] = None,
    datum_lat: Annotated[
        float | None,
        typer.Option(
            "--datum-lat", help="Datum latitude [deg] (default: the reference's first point)."
        ),
    ] = None,
    datum_lon: Annotated[
        float | None, typer.Option("--datum-lon", help="Datum longitude [deg].")
    ] = None,
    fmt: Annotated[
        str | None, typer.Option("--format", help="Log format (default: detected).")
    ] = None,
    lever_forward: Annotated[
        float, typer.Option("--lever-forward", help="Antenna ahead of the reference point [m].")
    ] = 0.0,
    lever_left: Annotated[
        float, typer.Option("--lever-left", help="Antenna left of the reference point [m].")
    ] = 0.0,
    vehicle: Annotated[
        Path | None,
        typer.Option(
            "--vehicle",
            help="vehicle.toml (orchardnav calibrate): take the lever arm from it.",
            show_default=False,
        ),
    ] = None,
    strip_width: _lo.StripWidth = None,
    strip_angle: _lo.StripAngle = 20.0,
    columns: _lo.Columns = None,
    fix_codes: _lo.FixCodes = None,
    heading_unit: _lo.HeadingUnit = None,
    time_base: _lo.TimeBase = None,
    start: _lo.From = None,
    until: _lo.Until = None,
    crs: _lo.Crs = None,
) -> None:
    """Lateral and heading errors of a recorded drive against a reference (Table 1)."""
    lf, ll = lever_forward, lever_left
    if vehicle is not None:
        from orchardnav.vehicle.file import load_vehicle_file

        if lf or ll:
            raise _user_error("--vehicle and --lever-forward/--lever-left: give one")
        vf = load_vehicle_file(vehicle)
        lf, ll = vf.lever_forward, vf.lever_left
    opts = _lo.LogOptions(columns, fix_codes, heading_unit, time_base, start, until, crs)
    res, path, err = evaluate_files(
        reference, track, trim, datum_lat, datum_lon, fmt, lf, ll, opts,
        strip_width, strip_angle,
    )  # fmt: skip
    plan = res["reference_kind"] == "coverage plan"
    if out is not None:
        from orchardnav.report.drive import plot_drive
        from orchardnav.report.strips import plot_strips

        if out.exists() and not out.is_dir():
            raise _user_error(f"--out {out}: exists and is not a directory")
        out.mkdir(parents=True, exist_ok=True)
        files = [out / "evaluation.json", err.to_csv(out / "errors.csv")]
        title = f"{track.name} vs {reference.name}"
        files += (plot_strips if plan else plot_drive)(path, err, out, title=title)
        res["files"] = [str(f) for f in files]
        _write_json(res, out / "evaluation.json")
    med = res["lateral"]["mean"]
    if med is not None and med > 5.0:
        typer.echo(
            f"warning: mean |e_y| is {med:.1f} m: wrong reference, datum or log?",
            err=True,
        )
    if as_json:
        typer.echo(json.dumps(res, indent=2, allow_nan=False))
    else:
        (_lo.print_strip_evaluation if plan else _print_evaluation)(res)
        if out is not None:
            from orchardnav.report.console import wrote

            wrote(res["files"])


def replay_cmd(
    log: Annotated[
        Path,
        typer.Argument(help="GNSS log (NMEA, UBX, bag, CSV).", show_default=False),
    ],
    encoders: Annotated[
        Path | None,
        typer.Option(
            "--encoders",
            help="Sprocket speeds: CSV t,omega_left,omega_right [s, rad/s] or a bag with "
            "JointState (default: the log's own JointState when it is a bag).",
        ),
    ] = None,
    reference: Annotated[
        Path | None,
        typer.Option("--reference", help="Reference route (route CSV, waypoints, GeoJSON)."),
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out", help="Output directory (default: ./<log name>_replay).", show_default=False
        ),
    ] = None,
    datum_lat: Annotated[
        float | None, typer.Option("--datum-lat", help="Datum latitude [deg].")
    ] = None,
    datum_lon: Annotated[
        float | None, typer.Option("--datum-lon", help="Datum longitude [deg].")
    ] = None,
    fmt: Annotated[
        str | None, typer.Option("--format", help="Log format (default: detected).")
    ] = None,
    method: Annotated[
        str | None,
        typer.Option(
            "--method",
            help="Method to run (default: the record's own for a navigation record, "
            "else proposed).",
            show_default=False,
        ),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
    vehicle: Annotated[
        Path | None,
        typer.Option(
            "--vehicle",
            help="vehicle.toml (orchardnav calibrate): vehicle parameters, lever arm, "
            "heading offset.",
            show_default=False,
        ),
    ] = None,
    columns: _lo.Columns = None,
    fix_codes: _lo.FixCodes = None,
    heading_unit: _lo.HeadingUnit = None,
    time_base: _lo.TimeBase = None,
    start: _lo.From = None,
    until: _lo.Until = None,
    crs: _lo.Crs = None,
) -> None:
    """Run the on-vehicle pipeline over a log or a navigation record (run --bag): the
    estimate, commands where a path is known, estimate.csv and a ROS 2 bag (MCAP)."""
    target = out if out is not None else Path.cwd() / f"{log.stem or 'log'}_replay"
    opts = _lo.LogOptions(columns, fix_codes, heading_unit, time_base, start, until, crs)
    summary = replay_files(
        log, target, encoders, reference, datum_lat, datum_lon, fmt, method, vehicle, opts
    )
    if as_json:
        typer.echo(json.dumps(summary, indent=2, allow_nan=False))
    else:
        _print_replay(summary)


def register(app: typer.Typer) -> None:
    """Add the field-tool commands to ``app``.

    Typer turns an app with a single command and no callback into that command
    (``orchardnav LOG`` instead of ``orchardnav inspect LOG``); a no-op group callback is
    installed when the app has none, so the command name never depends on how many
    other commands exist.
    """
    if app.registered_callback is None:

        @app.callback()
        def _group() -> None:
            pass

    app.command("inspect")(inspect_cmd)
    app.add_typer(route_app, name="route")
    app.command("evaluate")(evaluate_cmd)
    app.command("replay")(replay_cmd)


__all__ = [
    "evaluate_cmd",
    "evaluate_files",
    "inspect_cmd",
    "inspect_log",
    "register",
    "replay_cmd",
    "replay_files",
    "route_app",
]

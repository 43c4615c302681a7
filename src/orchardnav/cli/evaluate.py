"""``orchardnav evaluate``: the lateral and heading errors of a recorded drive against a
reference route, or per strip against a coverage plan (Table 1; docs/field-tools.md).

    orchardnav evaluate --reference REF --track LOG [--trim M] [--json] [--out DIR]

Heavy imports (numpy, pymap3d, matplotlib, rich) happen inside the command so that
``orchardnav --help`` stays instant.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from orchardnav.cli import _options as opt
from orchardnav.cli.common import print_notes, require_directory, write_json
from orchardnav.errors import UserError

if TYPE_CHECKING:
    from orchardnav.io.log_options import LogOptions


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
    print_notes(res)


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
    (:class:`orchardnav.io.log_options.LogOptions`)."""
    from orchardnav.evaluation.drive import drive_errors, summarize_drive
    from orchardnav.geometry.datum import check_datum
    from orchardnav.io.log_options import LogOptions, read_track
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
        raise UserError(
            f"{track}: no epoch can be evaluated against {reference} ({res['epochs_total']} "
            f"epochs: no fix {ex['no_fix']}, beyond the ends {ex['beyond_ends']}, trimmed "
            f"{ex['trimmed']})"
        )
    return res, path, err


def evaluate_plan_files(
    reference: Path,
    track: Path,
    trim: float,
    datum: Any,
    fmt: str | None,
    lever_forward: float,
    lever_left: float,
    opts: LogOptions,
    strip_width: float | None = None,
    strip_angle: float = 20.0,
) -> tuple[dict[str, Any], Any, Any]:
    """(result dict, StripPlan, DriveErrors) of a track against a coverage plan."""
    from orchardnav.evaluation.strips import strip_errors, summarize_strips
    from orchardnav.io.log_options import read_track
    from orchardnav.io.plan_io import read_plan

    plan = read_plan(reference, datum, opts.crs)
    log = read_track(track, fmt, opts)
    offset = None if strip_width is None else float(strip_width)
    err, match = strip_errors(
        plan, log, trim, lever_forward, lever_left, max_offset=offset, max_angle_deg=strip_angle
    )
    res = summarize_strips(plan, err, match)
    d = plan.datum
    res.update(
        track=str(track),
        reference_source=str(reference),
        reference_kind="coverage plan",
        datum=None if d is None else {"lat": d[0], "lon": d[1], "h": d[2]},
        trim_m=float(trim),
        lever_arm={"forward": float(lever_forward), "left": float(lever_left)},
        notes=[*plan.notes, *log.notes],
    )
    if res["epochs_used"] == 0:
        ex = res["excluded"]
        raise UserError(
            f"{track}: no epoch drives along a strip of {reference} ({res['epochs_total']} "
            f"epochs: no fix {ex['no_fix']}, headland {ex['headland']}, excluded strips "
            f"{ex['excluded_strip']}, trimmed {ex['trimmed']}); wrong plan, datum, "
            "--strip-width or --heading-unit?"
        )
    return res, plan, err


def _ambiguity_lines(res: dict[str, Any]) -> list[str]:
    """One line per ambiguous pass: which strip it lies nearer, for how much of it."""
    return [
        f"?: pass {p['number']} on strip {p['strip']} (offset "
        f"{p['median_offset_m']:.3f} m) is nearer strip {p['closer_to']} for "
        f"{100.0 * p['closer_share']:.0f} % of it"
        for p in res["passes"]
        if p["ambiguous"]
    ]


def print_strip_evaluation(res: dict[str, Any]) -> None:
    """Table 1 per strip: the passes matched, |e_y| [mm] and |e_θ| [mrad], then all
    strips; fits 80 columns. A strip with an ambiguous pass is marked ``?``."""
    from orchardnav.report.console import compact_table as _table
    from orchardnav.report.console import console
    from orchardnav.report.console import mm as _mm

    con = console()
    t = _table(
        f"{Path(res['track']).name} vs {Path(res['reference_source']).name}: "
        "|e_y| [mm], |e_θ| [mrad]"
    )
    t.padding = (0, 0)  # the box's one space between columns: room for metre errors
    cols = ("strip", "pass", "n", "max", "min", "mean", "std", "RMSE", "signed", "θmean")
    for c in (*cols, "θmax"):
        t.add_column(c, justify="left" if c in ("strip", "pass") else "right", overflow="fold")
    t.add_column("fixed", justify="right", overflow="fold")

    def row(label: str, passes: str, st: dict[str, Any], style: str | None = None) -> None:
        la, he = st["lateral"], st["heading"]
        n = st.get("epochs", st.get("epochs_used", 0))
        share = st.get("fix_share_used", st.get("fix_share", {})).get("rtk_fixed", 0.0)
        t.add_row(
            label,
            passes,
            str(n),
            *(_mm(la[k]) for k in ("max", "min", "mean", "std", "rmse", "signed_mean")),
            _mm(he["mean"], 2),
            _mm(he["max"]),
            f"{100.0 * share:.0f}%" if n else "-",
            style=style,
        )

    for st in res["strips"]:
        label = st["id"] + ("?" if st["ambiguous"] else "")
        label = label if st["include"] else f"{label} (off)"
        passes = ",".join(str(n) for n in st["pass_numbers"]) or "-"
        row(label, passes, st, style=None if st["include"] else "dim")
    t.add_section()
    row("all", str(res["plan"]["passes_matched"]), res, style="bold")
    con.print(t)
    for line in _ambiguity_lines(res):
        con.print(line, markup=False, highlight=False)
    ex, pl = res["excluded"], res["plan"]
    spacing = "-" if pl["spacing_m"] is None else f"{pl['spacing_m']:.3f} m"
    con.print(
        f"epochs: {res['epochs_total']} in the log, {res['epochs_used']} used, headland "
        f"{ex['headland']}, no fix {ex['no_fix']}, excluded strips {ex['excluded_strip']}, "
        f"trimmed {ex['trimmed']} (trim {res['trim_m']:g} m). Strips: {pl['strips']}, "
        f"spacing {spacing}. Passes (straight runs of at least {pl['min_pass_m']:g} m within "
        f"{pl['max_angle_deg']:g} deg, direction from the {pl['direction_from']}): "
        f"{pl['passes']}, {pl['passes_matched']} matched one to one to a strip (median "
        f"offset at most {pl['max_offset_m']:.3f} m). 'pass': the passes of a strip in "
        "drive order; 'signed': mean e_y, left of travel +; 'fixed': RTK-fixed share.",
        highlight=False,
    )
    if res.get("datum"):
        d = res["datum"]
        con.print(f"datum: lat {d['lat']:.9f}, lon {d['lon']:.9f}", highlight=False)
    print_notes(res)


@opt.with_log_options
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
    as_json: opt.ResultJson = False,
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
    datum_lon: opt.DatumLon = None,
    fmt: opt.LogFormat = None,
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
    strip_width: opt.StripWidth = None,
    strip_angle: opt.StripAngle = 20.0,
    *,
    opts: Any,
) -> None:
    """Lateral and heading errors of a recorded drive against a reference (Table 1)."""
    lf, ll = lever_forward, lever_left
    if vehicle is not None:
        from orchardnav.vehicle.file import load_vehicle_file

        if lf or ll:
            raise UserError("--vehicle and --lever-forward/--lever-left: give one")
        vf = load_vehicle_file(vehicle)
        lf, ll = vf.lever_forward, vf.lever_left
    res, path, err = evaluate_files(
        reference, track, trim, datum_lat, datum_lon, fmt, lf, ll, opts,
        strip_width, strip_angle,
    )  # fmt: skip
    plan = res["reference_kind"] == "coverage plan"
    if out is not None:
        from orchardnav.report.drive import plot_drive
        from orchardnav.report.strips import plot_strips

        require_directory(out)
        out.mkdir(parents=True, exist_ok=True)
        files = [out / "evaluation.json", err.to_csv(out / "errors.csv")]
        title = f"{track.name} vs {reference.name}"
        files += (plot_strips if plan else plot_drive)(path, err, out, title=title)
        res["files"] = [str(f) for f in files]
        write_json(res, out / "evaluation.json")
    med = res["lateral"]["mean"]
    if med is not None and med > 5.0:
        typer.echo(
            f"warning: mean |e_y| is {med:.1f} m: wrong reference, datum or log?",
            err=True,
        )
    if as_json:
        typer.echo(json.dumps(res, indent=2, allow_nan=False))
    else:
        (print_strip_evaluation if plan else _print_evaluation)(res)
        if out is not None:
            from orchardnav.report.console import wrote

            wrote(res["files"])


__all__ = ["evaluate_cmd", "evaluate_files", "evaluate_plan_files", "print_strip_evaluation"]

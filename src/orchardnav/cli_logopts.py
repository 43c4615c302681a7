"""Command-line options shared by ``inspect``, ``evaluate`` and ``replay``: how to read a
CSV log (column mapping, fix codes, heading unit, time base), a time window, a projected
CRS; and the coverage-plan evaluation (Table 1 per strip).

Kept apart from the commands so that each command only lists the options
(``LogOptions``) and calls :func:`read_track`. See docs/field-logs.md.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any

import typer

COLUMNS_HELP = (
    "CSV column mapping FIELD=COLUMN,... e.g. t=time,fix=fix_quality,heading=heading_deg "
    "(fields: t lat lon height fix h_acc heading heading_acc n_sats hdop x y speed course; "
    "default: the usual spellings are found)."
)
Columns = Annotated[str | None, typer.Option("--columns", help=COLUMNS_HELP, show_default=False)]
FixCodes = Annotated[
    str | None,
    typer.Option(
        "--fix-codes",
        help="CSV fix column: fixtype (0-4 or names), gga (GGA qualities 0-8 or names) or "
        "names only (RTK Fixed, RTK Float, DGPS, GPS, Invalid, ...). Default: fixtype.",
        show_default=False,
    ),
]
HeadingUnit = Annotated[
    str | None,
    typer.Option(
        "--heading-unit",
        help="CSV heading/course column unit: rad or deg (ENU yaw, counter-clockwise from "
        "east) or azimuth_deg (clockwise from north). Without it a heading column is used "
        "only in orchardnav's own CSV layout (rad).",
        show_default=False,
    ),
]
TimeBase = Annotated[
    str | None,
    typer.Option(
        "--time-base",
        help="CSV numeric time column: as_given or unix (UTC seconds). ISO 8601 times are "
        "always read as UTC. Default: as_given.",
        show_default=False,
    ),
]
From = Annotated[
    str | None,
    typer.Option(
        "--from",
        help="Keep epochs from this time on: seconds [s] in the log's time, or an ISO 8601 "
        "time (e.g. 2026-08-03T17:53:00+00:00).",
        show_default=False,
    ),
]
Until = Annotated[
    str | None,
    typer.Option("--until", help="Keep epochs up to this time (as --from).", show_default=False),
]
Crs = Annotated[
    str | None,
    typer.Option(
        "--crs",
        help="Projected CRS of x/y coordinates in the files, e.g. EPSG:25832 (UTM 32N); "
        "needs pyproj: pip install 'orchardnav[crs]'.",
        show_default=False,
    ),
]
StripWidth = Annotated[
    float | None,
    typer.Option(
        "--strip-width",
        help="Coverage plan: the largest median offset [m] of a pass from the strip it "
        "is matched to (default: the strip spacing).",
        show_default=False,
    ),
]
StripAngle = Annotated[
    float,
    typer.Option(
        "--strip-angle",
        help="Coverage plan: largest angle [deg] between the direction of travel and a "
        "pass's (or a strip's) direction, either way.",
    ),
]


@dataclass(frozen=True)
class LogOptions:
    """The log-reading options of one command line (None = not given)."""

    columns: str | None = None
    fix_codes: str | None = None
    heading_unit: str | None = None
    time_base: str | None = None
    start: str | None = None
    until: str | None = None
    crs: str | None = None

    def reader(self, fmt: str | None) -> dict[str, Any]:
        """Keyword options for read_log; CSV-only options refused for other formats."""
        from orchardnav.io.log_options import reader_options

        opts = reader_options(
            self.columns, self.fix_codes, self.heading_unit, self.time_base, self.crs
        )
        if fmt is not None and fmt != "csv" and "crs" in opts:
            opts.pop("crs")  # --crs then applies to the reference only
        return opts


def read_track(path: Path, fmt: str | None, opts: LogOptions) -> Any:
    """Read a log with the command-line options and the time window. The reader's notes
    (which CSV column went where, what was ignored: ``log.notes``) are printed by the
    command with its result (:func:`print_notes`), so that an error stays one line."""
    from orchardnav.io.detect import detect_format, read_log
    from orchardnav.io.log_options import time_window

    found = fmt.lower() if fmt else detect_format(path)
    log = read_log(path, fmt=found, **opts.reader(found))
    log = time_window(log, opts.start, opts.until)
    return log


def print_notes(res: dict[str, Any]) -> None:
    """The reader's notes of a result (``res["notes"]``), one ``note:`` line each."""
    notes = res.get("notes") or []
    if notes:
        from orchardnav.report.console import console

        con = console()
        for note in notes:  # wrapped to the terminal, no markup in file or column names
            con.print(f"note: {note}", markup=False, highlight=False)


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
    from orchardnav.errors import UserError
    from orchardnav.evaluation.strips import strip_errors, summarize_strips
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


__all__ = [
    "LogOptions",
    "evaluate_plan_files",
    "print_notes",
    "print_strip_evaluation",
    "read_track",
]

"""The command-line options more than one command takes, each declared once (typer
``Annotated`` aliases), and :func:`with_log_options`, which gives a command the log
options of ``inspect``, ``evaluate`` and ``replay`` (how to read a CSV log, a time window,
a projected CRS; docs/field-logs.md) as one :class:`~orchardnav.io.log_options.LogOptions`.

An option that only one command has stays in that command's signature.
"""

from __future__ import annotations

import functools
import inspect
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, get_type_hints

import typer

# ------------------------------------------------------------------------------ log options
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

#: the log options in the order ``--help`` lists them: (parameter = LogOptions field, alias)
_LOG_OPTIONS: tuple[tuple[str, Any], ...] = (
    ("columns", Columns),
    ("fix_codes", FixCodes),
    ("heading_unit", HeadingUnit),
    ("time_base", TimeBase),
    ("start", From),
    ("until", Until),
    ("crs", Crs),
)


def with_log_options(command: Callable[..., None]) -> Callable[..., None]:
    """``command`` with the log options (``--columns`` ... ``--crs``) as its last
    parameters; ``command`` itself takes them as one keyword ``opts``
    (:class:`~orchardnav.io.log_options.LogOptions`, None = an option not given)."""
    hints = get_type_hints(command, include_extras=True)
    own = [
        p.replace(annotation=hints[p.name])
        for p in inspect.signature(command).parameters.values()
        if p.name != "opts"
    ]
    added = [
        inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, default=None, annotation=alias)
        for name, alias in _LOG_OPTIONS
    ]

    @functools.wraps(command)
    def wrapper(**kwargs: Any) -> None:
        from orchardnav.io.log_options import LogOptions

        fields = {name: kwargs.pop(name) for name, _ in _LOG_OPTIONS}
        command(**kwargs, opts=LogOptions(**fields))

    params = [*own, *added]
    wrapper.__signature__ = inspect.Signature(params, return_annotation=None)  # type: ignore[attr-defined]
    wrapper.__annotations__ = {p.name: p.annotation for p in params}
    return wrapper


LogFormat = Annotated[str | None, typer.Option("--format", help="Log format (default: detected).")]
DetectedFormat = Annotated[
    str | None,
    typer.Option("--format", help="nmea, ubx, rosbag or csv (default: detected)."),
]
DatumLon = Annotated[float | None, typer.Option("--datum-lon", help="Datum longitude [deg].")]
ResultJson = Annotated[bool, typer.Option("--json", help="Print the result as JSON.")]

# ------------------------------------------------------------------------------ coverage plans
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

# ------------------------------------------------------------------------------ routes
ROUTE_OUT_HELP = "Output prefix: writes PREFIX.csv, PREFIX.geojson (with a datum) and PREFIX.png."
RoutePrefix = Annotated[Path, typer.Option("--out", help=ROUTE_OUT_HELP, show_default=False)]
RMin = Annotated[float, typer.Option("--r-min", help="Minimum turning radius [m].")]
SampleSpacing = Annotated[float, typer.Option("--ds", help="Sample spacing [m].")]
Strict = Annotated[
    bool,
    typer.Option(
        "--strict", help="Make a minimum-radius violation an error (exit 2, no files written)."
    ),
]
LeadOut = Annotated[float, typer.Option("--lead-out", help="Straight after the last row [m].")]

# ------------------------------------------------------------------------------ runs
JOBS_HELP = "local worker processes: N >= 1, or -1 for all cores"


def check_jobs(value: int | None) -> int | None:
    """``--jobs`` callback: -1 (all cores) or at least 1; 0 and below -1 are refused
    (a usage error naming the option: one line, exit 2)."""
    if value is not None and value != -1 and value < 1:
        raise typer.BadParameter(f"{value}: give N >= 1 processes, or -1 for all cores")
    return value


Jobs = Annotated[int, typer.Option("--jobs", "-j", help=JOBS_HELP, callback=check_jobs)]
MethodsFile = Annotated[
    Path | None,
    typer.Option(
        "--methods-file",
        help="[methods.NAME] tables (orchardnav tune's best.toml) over the defaults",
        show_default=False,
    ),
]
TrialsScale = Annotated[
    float,
    typer.Option(
        "--trials-scale",
        min=0.001,
        max=1000.0,
        help="multiply every experiment's number of trials (at least 1 each)",
    ),
]
BenchJson = Annotated[
    bool, typer.Option("--json", help="print the benchmark JSON to stdout instead of tables")
]
BenchSeed = Annotated[
    int, typer.Option("--seed", "-s", min=0, help="first seed of every experiment")
]
BenchReport = Annotated[
    bool, typer.Option("--report/--no-report", help="write benchmark.html and benchmark.md")
]

# ------------------------------------------------------------------------------ one trial
TrialSeed = Annotated[int, typer.Option("--seed", "-s", min=0, help="the trial's seed")]
DomainId = Annotated[int, typer.Option("--domain-id", min=0, max=232)]
SummaryJson = Annotated[bool, typer.Option("--json", help="print the summary JSON")]

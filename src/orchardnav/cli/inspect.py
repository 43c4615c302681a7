"""``orchardnav inspect LOG [--json]``: what is in a GNSS log (docs/field-tools.md).

Heavy imports (numpy, pynmea2, pyubx2, rosbags, rich) happen inside the command so that
``orchardnav --help`` stays instant.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer

from orchardnav.cli import _options as opt
from orchardnav.cli.common import print_notes
from orchardnav.errors import UserError


def inspect_log(path: Path, fmt: str | None = None, opts: Any = None) -> dict[str, Any]:
    """Summary dict of a log (:meth:`GnssLog.summary` plus ``format``; bags add ``encoders``).
    ``opts``: a :class:`orchardnav.io.log_options.LogOptions` (CSV columns, time window)."""
    from orchardnav.io.detect import detect_format
    from orchardnav.io.log_options import LogOptions, read_track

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
    print_notes(s)


@opt.with_log_options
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
    fmt: opt.DetectedFormat = None,
    *,
    opts: Any,
) -> None:
    """Show what is in a log: epochs, time span, rate, fix types, headings, bad lines."""
    summary = inspect_log(log, fmt, opts)
    if as_json:
        typer.echo(json.dumps(summary, indent=2, allow_nan=False))
    else:
        _print_table(summary)


__all__ = ["inspect_cmd", "inspect_log"]

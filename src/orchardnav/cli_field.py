"""Field-tool commands: ``orchardnav inspect LOG [--json]``.

Heavy imports (numpy, pymap3d, pynmea2, pyubx2, rosbags, rich) happen inside the
commands so that ``orchardnav --help`` stays instant. Every error is one line on stderr
(``error: ...``) and exit code 2, never a traceback.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer


def _fail(msg: str) -> None:
    line = " ".join(str(msg).split())
    typer.echo(f"error: {line}", err=True)
    raise typer.Exit(code=2)


def inspect_log(path: Path, fmt: str | None = None) -> dict[str, Any]:
    """Summary dict of a log (:meth:`GnssLog.summary` plus ``format``; bags add ``encoders``)."""
    from orchardnav.errors import UserError
    from orchardnav.io.detect import detect_format, read_log

    found = fmt.lower() if fmt else detect_format(path)
    log = read_log(path, fmt=found)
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


def _print_table(s: dict[str, Any]) -> None:
    from rich.console import Console
    from rich.table import Table

    n = s["epochs"]
    table = Table(title=f"{s['source']}", show_header=True, header_style="bold")
    table.add_column("item")
    table.add_column("value", justify="right")
    table.add_row("format", s["format"])
    table.add_row("time base", s["time_base"])
    if "start_utc" in s:
        table.add_row("start (UTC)", s["start_utc"])
        table.add_row("end (UTC)", s["end_utc"])
    table.add_row("epochs", str(n))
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
        table.add_row("skipped", ", ".join(f"{k} {v}" for k, v in top))
    enc = s.get("encoders")
    if enc:
        table.add_row(
            "wheel speeds",
            f"{enc['samples']} ({enc['left_joint']}, {enc['right_joint']})",
        )
    Console().print(table)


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

    @app.command("inspect")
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
    ) -> None:
        """Show what is in a log: epochs, time span, rate, fix types, headings, bad lines."""
        from orchardnav.errors import UserError

        try:
            summary = inspect_log(log, fmt)
        except UserError as exc:
            _fail(str(exc))
            return
        except Exception as exc:  # the CLI promises one line, never a traceback
            _fail(f"{log}: cannot inspect ({type(exc).__name__}: {exc})")
            return
        if as_json:
            typer.echo(json.dumps(summary, indent=2, allow_nan=False))
        else:
            _print_table(summary)


__all__ = ["inspect_log", "register"]

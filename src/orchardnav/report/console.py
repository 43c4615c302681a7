"""What the commands print, for an 80-column terminal, and the benchmark tables.

* :data:`WIDTH`, :func:`console`, :func:`wrap`, :func:`echo_wrapped`, :func:`wrote` and
  :func:`print_titled`: every command's text fits :data:`WIDTH` columns by design
  (shorter layouts, text wrapped at word boundaries); the width does not depend on the
  terminal when stdout is not one (a pipe, a file, a test), and is the terminal's when
  that is narrower.
* The benchmark tables: errors in mm and mrad as in the paper's Table 1 (unit in each
  title), fewer columns than the Markdown report (benchmark.md keeps every column,
  benchmark.json the SI values). Numbers are never cut: cells fold.
"""

from __future__ import annotations

import os
import shutil
import sys
import textwrap
from collections.abc import Iterable
from typing import Any

from orchardnav.report.intervals import interval
from orchardnav.report.markdown import paper_comparison, success_cell
from orchardnav.toml_text import WIDTH  # columns every command's output fits in


def width(stderr: bool = False) -> int:
    """:data:`WIDTH`, or the terminal's width when stdout (stderr) is a narrower
    terminal [characters]. ``COLUMNS`` is not read when the stream is not a terminal."""
    stream = sys.stderr if stderr else sys.stdout
    try:
        tty = stream.isatty()
    except (AttributeError, ValueError):  # closed or replaced stream
        tty = False
    if not tty:
        return WIDTH
    cols = shutil.get_terminal_size((WIDTH, 24)).columns
    return max(20, min(WIDTH, cols))


def console(stderr: bool = False) -> Any:
    """A rich Console :func:`width` columns wide (no colour when not a terminal)."""
    from rich.console import Console

    return Console(stderr=stderr, width=width(stderr))


def wrap(text: str, indent: str = "  ", stderr: bool = False) -> str:
    """``text`` wrapped at word boundaries to :func:`width` columns, each of its lines
    alone; continuation lines start with ``indent``. A word longer than the width (a
    path) is never broken."""
    cols = width(stderr)
    out: list[str] = []
    for line in text.split("\n"):
        out += textwrap.wrap(
            line,
            cols,
            subsequent_indent=indent,
            break_long_words=False,
            break_on_hyphens=False,
        ) or [""]
    return "\n".join(out)


def echo_wrapped(text: str, indent: str = "  ", err: bool = False) -> None:
    """Print ``text`` wrapped as :func:`wrap` does (stderr with ``err``)."""
    print(wrap(text, indent, stderr=err), file=sys.stderr if err else sys.stdout)


def wrote(files: Iterable[os.PathLike[str] | str]) -> None:
    """``wrote a, b, c`` on stdout, wrapped between the file names."""
    echo_wrapped("wrote " + ", ".join(str(f) for f in files))


def print_titled(con: Any, title: str, table: Any) -> None:
    """``title`` on its own line(s), wrapped at word boundaries to the console's width
    (a table's own title wraps to the table's width, mid-word), then ``table``."""
    con.print(title, markup=False, highlight=False)
    con.print(table)


def mm(v: Any, nd: int = 1) -> str:
    """Metres [m] as millimetres with ``nd`` decimals (radians as mrad); "-" for None/NaN."""
    return "-" if v is None or v != v else f"{1000.0 * float(v):.{nd}f}"


_mm = mm


def compact_table(title: str) -> Any:
    """A rich table that fits 80 columns: no vertical rules, one space between columns;
    cells fold rather than being cut (never an ellipsis in a number)."""
    from rich import box
    from rich.markup import escape
    from rich.table import Table

    return Table(
        title=escape(title),
        title_justify="left",
        box=box.SIMPLE_HEAD,
        pad_edge=False,
        padding=(0, 1),
        collapse_padding=True,
        header_style="bold",
    )


def _pct(v: Any) -> str:
    return "-" if v is None or v != v else f"{float(v):.1f}%"


def _table(title: str, columns: list[str]) -> Any:
    t = compact_table(title)
    for i, c in enumerate(columns):
        t.add_column(c, justify="left" if i < 2 else "right", overflow="fold")
    return t


def _paper(bench: dict[str, Any]) -> list[Any]:
    t = _table(
        "The paper's experiments: |e_y| [mm] against the true pose, |e_θ| [mrad]; GNSS: "
        "RMSE against the GNSS-measured pose; red.: RMSE reduction vs the baseline",
        ["exp.", "method", "ok", "n", "mean", "sd", "RMSE", "max", "θ mean", "GNSS", "red."],
    )
    last = None
    for r in bench["table"]:
        if last is not None and r["experiment"] != last:
            t.add_section()
        last = r["experiment"]
        paper = r["source"] == "paper"
        t.add_row(
            r["experiment"], "PAPER" if paper else r["method"], success_cell(r),
            str(r["trials"]),
            _mm(r["lateral_mean"]), _mm(r["lateral_std"]), _mm(r["rmse_mean"]),
            _mm(r["max_mean"]), _mm(r["heading_mean"]), _mm(r.get("rmse_measured_mean")),
            _pct(r["reduction_pct"]), style="bold" if paper else None,
        )  # fmt: skip
    v = _table(
        "Proposed method against the paper (|e_y| [mm], |e_θ| [mrad])",
        ["exp.", "quantity", "paper", "orchardnav", "verdict"],
    )
    labels = {"max |e_θ|": "max |e_θ| (trial mean)"}
    fmt = {"error": _mm, "bound": lambda b: f"≤ {_mm(b)}", "pct": _pct}
    for name, key, kind, theirs, ours, verdict in paper_comparison(bench):
        ours_s = _pct(ours) if kind == "pct" else _mm(ours)
        v.add_row(name, labels.get(key, key), fmt[kind](theirs), ours_s, verdict)
    return [t, v]


def _stress(bench: dict[str, Any]) -> list[Any]:
    t = _table(
        "Stress scenarios: lateral RMSE and max [mm]; within: max |e_y| ≤ 0.5 m; success: "
        "within and at the route's end; red.: RMSE reduction vs the baseline",
        ["scenario", "method", "success", "RMSE", "moving", "max", "worst", "within", "red."],
    )
    for r in bench["table"]:
        t.add_row(
            r["scenario"], r["method"], success_cell(r), _mm(r["rmse_mean"]),
            _mm(r.get("rmse_moving")), _mm(r["max_mean"]), _mm(r["max_max"]),
            f"{100 * r['clearance_share']:.0f}%", _pct(r["reduction_vs_baseline_pct"]),
        )  # fmt: skip
    return [t]


def _ablation(bench: dict[str, Any]) -> list[Any]:
    t = _table(
        "Ablation (no-X: proposed without X): lateral RMSE, mean max and Δ RMSE = variant − "
        "proposed [mm] (paired, 95 % CI); p: paired t / Wilcoxon; ok: success",
        ["variant", "ok", "RMSE", "max", "Δ RMSE", "95 % CI", "Δ", "p (t/W)", "worse"],
    )
    for r in bench["table"]:
        if r["method"] == "proposed":
            t.add_row(
                r["method"], success_cell(r), _mm(r["rmse_mean"]), _mm(r["max_mean"]),
                *["-"] * 5,
            )  # fmt: skip
            continue
        ci = interval(r.get("delta_rmse_ci95"), r.get("trials"), lambda x: _mm(x, 2), "..")
        p_t, p_w = r.get("p_value"), r.get("wilcoxon_p")
        t.add_row(
            r["method"].removeprefix("proposed-"), success_cell(r), _mm(r["rmse_mean"]),
            _mm(r["max_mean"]), _mm(r["delta_rmse"], 2),
            ci, _pct(r["delta_pct"]),
            f"{'–' if p_t is None else f'{p_t:.3f}'}/{'–' if p_w is None else f'{p_w:.3f}'}",
            f"{r['worse_in']}/{r['trials']}",
        )  # fmt: skip
    return [t]


def print_benchmark(bench: dict[str, Any]) -> None:
    """Print the compact benchmark tables of a paper, stress or ablation benchmark."""
    con = console()
    kind = bench["benchmark"]
    tables = {"paper": _paper, "stress": _stress, "ablation": _ablation}[kind](bench)
    for t in tables:
        con.print(t)


__all__ = [
    "WIDTH",
    "compact_table",
    "console",
    "echo_wrapped",
    "mm",
    "print_benchmark",
    "print_titled",
    "width",
    "wrap",
    "wrote",
]

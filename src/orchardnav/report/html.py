"""Self-contained HTML reports (plots embedded as base64 PNG) of runs and benchmarks.

``write_report(result, summary, out_dir)`` writes, for one closed-loop run,
``report.html``, ``report.md`` and ``scenario.toml`` (every parameter of the scenario, so
``orchardnav run scenario.toml --seed S --trials N --methods ...`` regenerates every
number and figure; the seeds and the exact command are in the report).

Figures: box plots of per-trial RMSE and maximum |e_y|; the path (reference, truth,
estimate, GNSS fixes by fix type); e_y over distance travelled; IMM mode probabilities;
slip estimate against the true slip; control effort and smoothness (yaw-rate command,
RMS of its rate); NEES over time against the chi-square band.
"""

from __future__ import annotations

import base64
import html
import io
from pathlib import Path as FsPath
from typing import Any

import numpy as np

from orchardnav.report import markdown as md
from orchardnav.report.colours import method_colour
from orchardnav.report.layout import LEGEND_PT, plain_log_ticks, set_margins, text_width
from orchardnav.report.md_html import split_title, to_html
from orchardnav.report.plots import path_figure, series_of
from orchardnav.sim.loop import LoopResult

MAX_LINES = 7  # methods drawn in the line plots (all appear in the tables and box plots)

_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Roboto,sans-serif;margin:2em auto;
max-width:1200px;color:#222;line-height:1.4}
table{border-collapse:collapse;margin:0.8em 0;font-size:0.85em}
th,td{border:1px solid #ccc;padding:3px 7px;text-align:right}
th{background:#f2f2f2}td:first-child,th:first-child{text-align:left}
pre{background:#f7f7f7;padding:0.8em;overflow-x:auto;font-size:0.8em}
img{max-width:100%;display:block;margin:0.5em 0}
h2{border-bottom:2px solid #ddd;padding-bottom:0.2em;margin-top:2em}
.note{color:#555;font-size:0.9em}
"""


# --------------------------------------------------------------------------- helpers
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _png(fig: Any) -> str:
    plt = _plt()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode("ascii")


def _img(b64: str | None, alt: str) -> str:
    if b64 is None:
        return ""
    return f'<img alt="{html.escape(alt)}" src="data:image/png;base64,{b64}">'


def _first_trial(res: LoopResult) -> int | None:
    trials = sorted({n for run in res.runs.values() for n in run.series})
    return trials[0] if trials else None


def _line_runs(res: LoopResult, trial: int) -> list[tuple[int, str, Any]]:
    """(method index, name, series) of the methods drawn in the line plots."""
    return series_of(res, trial)[:MAX_LINES]


# --------------------------------------------------------------------------- figures
def fig_boxplots(summary: dict[str, Any]) -> str:
    """Per-trial lateral RMSE and maximum |e_y| of every method (box + trials)."""
    plt = _plt()
    names = list(summary["methods"])
    rm = [[t["lateral"]["rmse"] for t in summary["methods"][n]["trials"]] for n in names]
    mx = [[t["lateral"]["max"] for t in summary["methods"][n]["trials"]] for n in names]
    fig, axes = plt.subplots(1, 2, figsize=(12, 0.9 + 0.45 * max(len(names), 3)))
    for ax, data, lab in ((axes[0], rm, "lateral RMSE [m]"), (axes[1], mx, "max |e_y| [m]")):
        ax.boxplot(data, **_box_kwargs(names))
        for i, d in enumerate(data):
            ax.scatter(d, np.full(len(d), i + 1), s=10, color="k", alpha=0.5, zorder=3)
        ax.set_xscale("log")
        plain_log_ticks(ax.xaxis)
        ax.set_xlabel(lab)
        ax.grid(alpha=0.3, which="both")
        ax.invert_yaxis()
    axes[1].set_yticklabels([])
    fig.suptitle(f"{summary['scenario']}: per-trial statistics ({summary['trials']} trials)")
    set_margins(fig, left=text_width(fig, names) + 0.25, top=0.45, wgap=0.3)
    return _png(fig)


def _box_kwargs(names: list[str]) -> dict[str, Any]:
    """Horizontal box plot keywords across matplotlib versions (3.9 renamed labels,
    3.10 replaced vert)."""
    import matplotlib

    ver = tuple(int(x) for x in matplotlib.__version__.split(".")[:2])
    kw: dict[str, Any] = {"tick_labels" if ver >= (3, 9) else "labels": names}
    if ver >= (3, 10):
        kw["orientation"] = "horizontal"
    else:
        kw["vert"] = False
    return kw


def fig_path(res: LoopResult, trial: int) -> str:
    """Reference, true and estimated paths; GNSS fixes coloured by fix type."""
    return _png(path_figure(res, trial, _line_runs(res, trial), all_estimates=False, width=12))


def fig_error_distance(res: LoopResult, trial: int, clearance: float | None = None) -> str:
    """Lateral and heading error against the distance travelled along the path."""
    plt = _plt()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(12, 6), sharex=True)
    for i, name, ser in _line_runs(res, trial):
        d, colour = ser.data, method_colour(i)
        m = d["active"] > 0
        a1.plot(d["s"][m], d["e_y"][m], lw=0.8, color=colour, label=name)
        a2.plot(d["s"][m], d["e_theta"][m], lw=0.8, color=colour, label=name)
    if clearance is not None:
        for sgn in (-1, 1):
            a1.axhline(sgn * clearance, color="r", ls=":", lw=1)
    a1.set_ylabel("e_y [m]")
    a2.set_ylabel("e_theta [rad]")
    a2.set_xlabel("distance along the path s [m]")
    for a in (a1, a2):
        a.grid(alpha=0.3)
    a1.legend(fontsize=LEGEND_PT, ncol=4)
    a1.set_title(f"{res.scenario.name}: errors against the true pose over distance, trial {trial}")
    set_margins(fig)
    return _png(fig)


def fig_modes(res: LoopResult, trial: int) -> str | None:
    """IMM mode probabilities of the multi-model methods (at most three)."""
    sers = [(n, s) for _, n, s in _line_runs(res, trial) if s.mode_probs.shape[1] > 1][:3]
    if not sers:
        return None
    plt = _plt()
    fig, axes = plt.subplots(len(sers), 1, figsize=(12, 2.4 * len(sers)), squeeze=False)
    for ax, (name, ser) in zip(axes[:, 0], sers, strict=True):
        ax.stackplot(ser.data["t"], ser.mode_probs.T, labels=ser.mode_names, alpha=0.8)
        ax.set_ylim(0, 1)
        ax.set_ylabel("probability")
        ax.set_title(f"{name}: IMM mode probabilities", fontsize=9)
        ax.legend(fontsize=LEGEND_PT, loc="upper right")
    axes[-1, 0].set_xlabel("time [s]")
    set_margins(fig, top=0.3, hgap=0.55)
    return _png(fig)


def fig_slip(res: LoopResult, trial: int) -> str | None:
    """Estimated against true slip (left, right track; slip angle) of up to three methods."""
    sers = _line_runs(res, trial)
    if not sers:
        return None
    plt = _plt()
    fig, axes = plt.subplots(3, 1, figsize=(12, 7), sharex=True)
    d0 = sers[0][2].data
    keys = (("slip_left", "left track slip i_l"), ("slip_right", "right track slip i_r"))
    keys = (*keys, ("slip_angle", "slip angle alpha [rad]"))
    for ax, (k, lab) in zip(axes, keys, strict=True):
        ax.plot(d0["t"], d0[k], color="k", lw=1.2, label="true")
        for i, name, ser in sers[:3]:
            ax.plot(ser.data["t"], ser.data[k + "_est"], lw=0.8, color=method_colour(i),
                    label=f"{name} estimate")  # fmt: skip
        ax.set_ylabel(lab, fontsize=8)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=LEGEND_PT, ncol=4)
    axes[0].set_title(f"{res.scenario.name}: slip, true against estimated, trial {trial}")
    axes[-1].set_xlabel("time [s]")
    set_margins(fig)
    return _png(fig)


def control_figure(res: LoopResult, summary: dict[str, Any], trial: int) -> Any:
    """Yaw-rate command over time (left), RMS command and RMS command rate per method
    (one quantity per axes, the unit in its label). Returns the matplotlib figure."""
    plt = _plt()
    fig, (a1, a2, a3) = plt.subplots(
        1, 3, figsize=(12, 3.8), gridspec_kw={"width_ratios": [2.2, 1, 1]}
    )
    for i, name, ser in _line_runs(res, trial):
        d = ser.data
        m = d["active"] > 0
        a1.plot(d["t"][m], d["omega_cmd"][m], lw=0.7, color=method_colour(i), label=name)
    a1.set_xlabel("time [s]")
    a1.set_ylabel("yaw-rate command ω [rad/s]")
    a1.grid(alpha=0.3)
    a1.legend(fontsize=LEGEND_PT, ncol=2)
    a1.set_title(f"trial {trial}", fontsize=9)
    ctl = summary.get("control", {})
    names = list(ctl)
    order = list(res.runs)
    colours = [method_colour(order.index(n)) if n in order else "0.5" for n in names]
    y = np.arange(len(names))
    for ax, key, lab in (
        (a2, "rms_yaw_rate", "RMS yaw-rate command [rad/s]"),
        (a3, "rms_yaw_accel", "RMS rate of the command [rad/s²]"),
    ):
        ax.barh(y, [ctl[n][key] for n in names], 0.6, color=colours)
        ax.set_yticks(y, names if ax is a2 else [""] * len(names), fontsize=8)
        ax.invert_yaxis()
        ax.set_xlabel(lab)
        ax.grid(alpha=0.3, axis="x")
    fig.suptitle("control effort and smoothness", fontsize=10)
    set_margins(fig, top=0.45, wgap=0.3)
    _names_gap(fig, a1, a2, names)
    return fig


def _names_gap(fig: Any, left_ax: Any, names_ax: Any, names: list[str]) -> None:
    """Narrow ``left_ax`` so that it ends left of ``names_ax``'s tick labels (the widest
    name and 0.35 in); the other gaps of the grid stay as :func:`set_margins` set them."""
    w = fig.get_size_inches()[0]
    gap = (text_width(fig, names, 8) + 0.35) / w
    b1, b2 = left_ax.get_position(), names_ax.get_position()
    left_ax.set_position([b1.x0, b1.y0, b2.x0 - gap - b1.x0, b1.height])


def fig_control(res: LoopResult, summary: dict[str, Any], trial: int) -> str:
    """:func:`control_figure` as a base64 PNG."""
    return _png(control_figure(res, summary, trial))


def fig_nees(res: LoopResult) -> str | None:
    """Ensemble-average position NEES over time of each method, with the 95 % band."""
    from orchardnav.evaluation.consistency import chi2_bounds, series_nees

    plt = _plt()
    fig, ax = plt.subplots(figsize=(12, 3.5))
    drawn = 0
    n_runs = 0
    for i, (name, run) in enumerate(list(res.runs.items())[:MAX_LINES]):
        runs = [series_nees(run.series[k].data)[0] for k in sorted(run.series)]
        runs = [r for r in runs if r.size]
        if not runs:
            continue
        k = min(r.size for r in runs)
        avg = np.mean(np.stack([r[:k] for r in runs]), axis=0)
        t = run.series[sorted(run.series)[0]].data["t"][:k]
        ax.plot(t, avg, lw=0.7, color=method_colour(i), label=name)
        drawn += 1
        n_runs = len(runs)
    if not drawn:
        plt.close(fig)
        return None
    lo, hi = chi2_bounds(2, n_runs)
    ax.axhspan(lo, hi, color="g", alpha=0.15, label=f"95 % band ({n_runs} runs)")
    ax.set_yscale("log")
    plain_log_ticks(ax.yaxis)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("position NEES (2 dof)")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=LEGEND_PT, ncol=4)
    ax.set_title("filter consistency: ensemble-average position NEES against the true pose")
    set_margins(fig)
    return _png(fig)


# --------------------------------------------------------------------------- sections
def _esc(s: Any) -> str:
    return html.escape(str(s))


def run_section(
    res: LoopResult,
    summary: dict[str, Any],
    scenario_text: str | None = None,
    clearance: float | None = None,
    heading: str | None = None,
) -> str:
    """HTML of one run: tables, figures, the scenario TOML and the seeds."""
    parts = [f"<h2>{_esc(heading or summary['scenario'])}</h2>"]
    parts.append(to_html(md.run_markdown(summary, title=False), shift=1))
    parts.append(_img(fig_boxplots(summary), "box plots"))
    trial = _first_trial(res)
    if trial is not None:
        parts.append(_img(fig_path(res, trial), "path"))
        parts.append(_img(fig_error_distance(res, trial, clearance), "error over distance"))
        parts.append(_img(fig_modes(res, trial), "mode probabilities"))
        parts.append(_img(fig_slip(res, trial), "slip"))
        parts.append(_img(fig_control(res, summary, trial), "control effort"))
        parts.append(_img(fig_nees(res), "NEES"))
    text = scenario_text or summary.get("scenario_toml")
    if text is None:
        from orchardnav.evaluation.benchmark import scenario_toml

        text = scenario_toml(res.scenario)
    parts.append("<h3>Reproduce</h3>")
    parts.append(f"<p>Seeds: {_esc(', '.join(str(s) for s in res.seeds))}</p>")
    parts.append(f"<pre>{_esc(md.reproduce_command(summary))}</pre>")
    parts.append("<p class='note'>Scenario TOML (save as scenario.toml):</p>")
    parts.append(f"<pre>{_esc(text)}</pre>")
    return "\n".join(p for p in parts if p)


def page(title: str, body: str) -> str:
    """A complete self-contained HTML document."""
    return (
        "<!DOCTYPE html><html><head><meta charset='utf-8'>"
        f"<title>{_esc(title)}</title><style>{_CSS}</style></head>"
        f"<body><h1>{_esc(title)}</h1>{body}"
        f"<p class='note'>{_esc(md.footer())}</p></body></html>"
    )


def write_report(
    result: LoopResult,
    summary: dict[str, Any],
    out_dir: str | FsPath,
    scenario_text: str | None = None,
) -> list[FsPath]:
    """Write ``report.html`` (self-contained), ``report.md`` and ``scenario.toml``.

    ``scenario_text``: the scenario's TOML as given (a file's text); by default the
    built-in text when the scenario is an unmodified built-in, else every parameter.
    Returns the written paths.
    """
    from orchardnav.evaluation.benchmark import add_extras, scenario_source, scenario_toml

    out = FsPath(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = dict(summary)  # the caller's summary (e.g. summary.json) stays as it is
    if "paired" not in summary:
        add_extras(result, summary)
    effective = scenario_toml(result.scenario)
    text = scenario_text or scenario_source(result.scenario) or effective
    summary.setdefault("scenario_toml", text)
    body = run_section(result, summary, text)
    p_html = out / "report.html"
    p_html.write_text(page(f"orchardnav run: {summary['scenario']}", body), encoding="utf-8")
    p_md = out / "report.md"
    p_md.write_text(md.run_markdown(summary), encoding="utf-8")
    p_toml = out / "scenario.toml"
    p_toml.write_text(effective, encoding="utf-8")
    return [p_html, p_md, p_toml]


def write_benchmark_report(
    bench: dict[str, Any], experiments: list[Any], out_dir: str | FsPath
) -> list[FsPath]:
    """``benchmark.html`` (every experiment's section), ``benchmark.md`` and, per
    experiment, ``<name>/scenario.toml`` and ``<name>/summary.json``."""
    from orchardnav.evaluation.benchmark import CLEARANCE_M, to_json

    out = FsPath(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    title, rest = split_title(md.benchmark_markdown(bench, document=False))
    title = title or f"orchardnav benchmark {bench['benchmark']}"
    body = [to_html(rest)]
    written = []
    for e in experiments:
        clr = CLEARANCE_M if bench["benchmark"] == "stress" else None
        body.append(run_section(e.result, e.summary, e.scenario_text, clearance=clr))
        d = out / e.folder
        d.mkdir(exist_ok=True)
        (d / "scenario.toml").write_text(e.summary["scenario_toml_effective"], encoding="utf-8")
        (d / "summary.json").write_text(to_json(e.summary), encoding="utf-8")
        written += [d / "scenario.toml", d / "summary.json"]
    p_html = out / "benchmark.html"
    p_html.write_text(page(title, "\n".join(body)), "utf-8")
    p_md = out / "benchmark.md"
    p_md.write_text(md.benchmark_markdown(bench), encoding="utf-8")
    p_json = out / "benchmark.json"
    p_json.write_text(to_json(bench), encoding="utf-8")
    return [p_html, p_md, p_json, *written]

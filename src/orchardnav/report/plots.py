"""PNG plots of a closed-loop run. matplotlib is imported lazily, with the Agg backend."""

from __future__ import annotations

from pathlib import Path as FsPath
from typing import Any

import numpy as np

from orchardnav.report.colours import SIM_FIX_COLOURS, method_colour
from orchardnav.report.layout import LEGEND_PT, set_margins
from orchardnav.sim.loop import LoopResult, TrialSeries


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


#: what the plots and the HTML report import (matplotlib with Agg, about 0.5 s):
#: ``orchardnav run`` takes these steps while it waits for its workers instead of after
#: them (``run_trials(idle=...)``). The report's paired tests need no ``scipy.stats``
#: (``evaluation.paired_tests``).
PREPARE = (_plt,)


#: drawing order of the path figure: the reference at the bottom, the GNSS fixes, the
#: estimates, the true tracks on top (a track is never hidden under the fixes)
Z_REFERENCE, Z_FIXES, Z_ESTIMATE, Z_TRUE = 1, 2, 3, 4


def series_of(res: LoopResult, trial: int) -> list[tuple[int, str, TrialSeries]]:
    """(method index, name, series) of every method that recorded ``trial``; the index
    picks the method's colour (:func:`orchardnav.report.colours.method_colour`)."""
    out = []
    for i, (name, run) in enumerate(res.runs.items()):
        if trial in run.series:
            out.append((i, name, run.series[trial]))
    return out


def path_figure(
    res: LoopResult,
    trial: int,
    runs: list[tuple[int, str, TrialSeries]],
    all_estimates: bool = True,
    width: float = 11.0,
) -> Any:
    """Reference, true and estimated paths of ``runs`` (:func:`series_of`) and the first
    run's GNSS fixes coloured by fix type; the estimates of every run, or of the first
    only (``all_estimates`` False). ``width`` [in]. Returns the matplotlib figure."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(width, 5))
    ax.plot(res.path.x, res.path.y, color="0.65", lw=3, label="reference", zorder=Z_REFERENCE)
    for k, (i, name, ser) in enumerate(runs):
        d, colour = ser.data, method_colour(i)
        if k == 0:
            _draw_fixes(ax, d)
        if k == 0 or all_estimates:
            ax.plot(d["x_est"], d["y_est"], lw=0.7, ls="--", color=colour,
                    label=f"{name}: estimate", zorder=Z_ESTIMATE)  # fmt: skip
        ax.plot(d["x"], d["y"], lw=1.0, color=colour, label=f"{name}: true", zorder=Z_TRUE)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east x [m]")
    ax.set_ylabel("north y [m]")
    ax.set_title(f"{res.scenario.name}: trial {trial} (seed {res.seeds[trial]})")
    ax.legend(fontsize=LEGEND_PT, loc="best", markerscale=4, ncol=2)
    set_margins(fig, right=0.15, top=0.35)
    return fig


def _draw_fixes(ax: Any, d: Any) -> None:
    """The GNSS fixes of one trial's series ``d``, one colour per fix type."""
    for f, c in SIM_FIX_COLOURS.items():
        m = d["fix"] == f
        if np.any(m):
            ax.scatter(d["z_x"][m], d["z_y"][m], s=2, color=c, label=f"GNSS {f.key}",
                       zorder=Z_FIXES)  # fmt: skip


def plot_path(res: LoopResult, trial: int, out: FsPath) -> FsPath:
    """``path_trial<i>.png``: :func:`path_figure` of every method."""
    plt = _plt()
    fig = path_figure(res, trial, series_of(res, trial))
    p = out / f"path_trial{trial}.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    return p


def plot_errors(res: LoopResult, trial: int, out: FsPath) -> FsPath:
    """e_y(t) and e_theta(t) of every method for one trial."""
    plt = _plt()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(11, 6), sharex=True)
    for i, name, ser in series_of(res, trial):
        d, colour = ser.data, method_colour(i)
        m = d["active"] > 0
        a1.plot(d["t"][m], d["e_y"][m], lw=0.8, color=colour, label=name)
        a2.plot(d["t"][m], d["e_theta"][m], lw=0.8, color=colour, label=name)
    a1.set_ylabel("lateral error e_y [m]")
    a2.set_ylabel("heading error e_theta [rad]")
    a2.set_xlabel("time [s]")
    for a in (a1, a2):
        a.grid(alpha=0.3)
        a.legend(fontsize=LEGEND_PT)
    a1.set_title(f"{res.scenario.name}: errors against the true pose, trial {trial}")
    set_margins(fig)
    p = out / f"errors_trial{trial}.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    return p


def plot_modes(series: TrialSeries, out: FsPath) -> FsPath | None:
    """IMM mode probabilities over time (None for a single-model filter)."""
    if series.mode_probs.shape[1] < 2:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(11, 3.5))
    t = series.data["t"]
    ax.stackplot(t, series.mode_probs.T, labels=series.mode_names, alpha=0.8)
    ax.set_ylim(0, 1)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("mode probability")
    ax.set_title(f"{series.method}: IMM mode probabilities, trial {series.trial}")
    ax.legend(fontsize=LEGEND_PT, loc="upper right")
    set_margins(fig)
    p = out / f"modes_{series.method.replace('+', '_')}_trial{series.trial}.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    return p

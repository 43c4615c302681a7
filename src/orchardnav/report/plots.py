"""PNG plots of a closed-loop run. matplotlib is imported lazily, with the Agg backend."""

from __future__ import annotations

from pathlib import Path as FsPath

import numpy as np

from orchardnav.report.colours import SIM_FIX_COLOURS
from orchardnav.report.layout import set_margins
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


def plot_path(res: LoopResult, trial: int, out: FsPath) -> FsPath:
    """Reference, true and estimated paths and GNSS fixes coloured by fix type."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(11, 5))
    ax.plot(res.path.x, res.path.y, color="0.6", lw=3, label="reference", zorder=1)
    first = True
    for name, run in res.runs.items():
        ser = run.series.get(trial)
        if ser is None:
            continue
        d = ser.data
        ax.plot(d["x"], d["y"], lw=1.0, label=f"{name}: true", zorder=3)
        ax.plot(d["x_est"], d["y_est"], lw=0.7, ls="--", label=f"{name}: estimate", zorder=3)
        if first:
            fx = d["fix"]
            for f, c in SIM_FIX_COLOURS.items():
                m = fx == f
                if np.any(m):
                    ax.scatter(
                        d["z_x"][m], d["z_y"][m], s=2, color=c, label=f"GNSS {f.key}", zorder=2
                    )
            first = False
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east x [m]")
    ax.set_ylabel("north y [m]")
    ax.set_title(f"{res.scenario.name}: trial {trial} (seed {res.seeds[trial]})")
    ax.legend(fontsize=7, loc="best", markerscale=4)
    set_margins(fig, right=0.15, top=0.35)
    p = out / f"path_trial{trial}.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    return p


def plot_errors(res: LoopResult, trial: int, out: FsPath) -> FsPath:
    """e_y(t) and e_theta(t) of every method for one trial."""
    plt = _plt()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(11, 6), sharex=True)
    for name, run in res.runs.items():
        ser = run.series.get(trial)
        if ser is None:
            continue
        d = ser.data
        m = d["active"] > 0
        a1.plot(d["t"][m], d["e_y"][m], lw=0.8, label=name)
        a2.plot(d["t"][m], d["e_theta"][m], lw=0.8, label=name)
    a1.set_ylabel("lateral error e_y [m]")
    a2.set_ylabel("heading error e_theta [rad]")
    a2.set_xlabel("time [s]")
    for a in (a1, a2):
        a.grid(alpha=0.3)
        a.legend(fontsize=8)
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
    ax.legend(fontsize=8, loc="upper right")
    set_margins(fig)
    p = out / f"modes_{series.method.replace('+', '_')}_trial{series.trial}.png"
    fig.savefig(p, dpi=120)
    plt.close(fig)
    return p

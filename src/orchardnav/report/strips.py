"""Plots of a drive over a coverage plan (:mod:`orchardnav.evaluation.strips`): epochs
coloured by the strip they were assigned to, the headland grey."""

from __future__ import annotations

from typing import Any

import numpy as np

from orchardnav.evaluation.drive import DriveErrors
from orchardnav.io.plan_io import StripPlan
from orchardnav.report.colours import STRIP_COLOURS
from orchardnav.report.layout import LEGEND_PT


def plot_strips(plan: StripPlan, err: DriveErrors, out_dir: Any, title: str = "") -> list[Any]:
    """``path.png`` (plan strips, epochs coloured by strip, headland grey) and
    ``lateral_error.png`` (e_y over time coloured by strip) in ``out_dir``."""
    from pathlib import Path as FsPath

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = FsPath(out_dir)
    fig, ax = plt.subplots(figsize=(10, 7), layout="constrained")
    for k, sid in enumerate(plan.ids):
        ax.plot(
            *np.c_[plan.a[k], plan.b[k]], color="0.2", lw=0.8, ls="-" if plan.include[k] else ":"
        )
        ax.annotate(sid, plan.a[k], fontsize=7, color="0.2", ha="right", va="center")
    head = err.reason == "headland"
    if head.any():
        ax.scatter(
            err.x[head], err.y[head], s=2, color="0.7", label=f"headland ({int(head.sum())})"
        )
    fig2, ax2 = plt.subplots(figsize=(11, 4.5), layout="constrained")
    for k, sid in enumerate(plan.ids):
        m = err.used & (err.segment == k)
        if m.any():
            c = STRIP_COLOURS[k % len(STRIP_COLOURS)]
            ax.scatter(err.x[m], err.y[m], s=3, color=c, label=f"strip {sid} ({int(m.sum())})")
            ax2.scatter(err.t[m] - err.t[0], 1000.0 * err.e_y[m], s=3, color=c, label=sid)
    other = ~err.used & ~head & np.isfinite(err.x)
    if other.any():
        ax.scatter(err.x[other], err.y[other], s=6, marker="x", lw=0.5, color="0.4",
                   label=f"trimmed / excluded ({int(other.sum())})")  # fmt: skip
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east x [m]")
    ax.set_ylabel("north y [m]")
    ax.grid(True, lw=0.3)
    ax.legend(loc="best", fontsize=LEGEND_PT, markerscale=3, ncol=2 if len(plan) > 8 else 1)
    ax.set_title(title or "drive against the coverage plan")
    ax2.axhline(0.0, color="k", lw=0.6)
    ax2.set_xlabel("time from the first epoch [s]")
    ax2.set_ylabel("lateral error e_y [mm] (left of travel +)")
    ax2.grid(True, lw=0.3)
    if err.used.any():
        ax2.legend(
            loc="best",
            fontsize=LEGEND_PT,
            markerscale=3,
            title="strip",
            ncol=max(1, len(plan) // 8),
        )
    files = [out_dir / "path.png", out_dir / "lateral_error.png"]
    fig.savefig(files[0], dpi=110)
    fig2.savefig(files[1], dpi=110)
    plt.close(fig)
    plt.close(fig2)
    return files


__all__ = ["plot_strips"]

"""PNG plots of a recorded drive evaluated against its reference (``orchardnav evaluate``).

matplotlib is imported inside the function, with the Agg backend.
"""

from __future__ import annotations

import math
import os
from pathlib import Path as FsPath

import numpy as np

from orchardnav.evaluation.drive import DriveErrors, segment_bounds
from orchardnav.paths.path import Path
from orchardnav.report.colours import FIX_COLOURS
from orchardnav.sensors.fix import FixType


def plot_drive(
    path: Path, err: DriveErrors, out_dir: str | os.PathLike[str], title: str = ""
) -> list[FsPath]:
    """``path.png`` (reference and fixes coloured by fix type, excluded epochs as crosses)
    and ``lateral_error.png`` (e_y over arc length coloured by fix type, segment limits)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir = FsPath(out_dir)
    used = err.used
    files = []

    fig, ax = plt.subplots(figsize=(10, 7), layout="constrained")
    ax.plot(path.x, path.y, color="0.55", lw=2.5, label="reference", zorder=1)
    for ft in sorted(FixType, reverse=True):
        m = used & (err.fix == ft)
        if m.any():
            ax.scatter(
                err.x[m], err.y[m], s=4, color=FIX_COLOURS[ft], zorder=3,
                label=f"{ft.key} ({int(m.sum())})",
            )  # fmt: skip
    ex = ~used & np.isfinite(err.x)
    if ex.any():
        ax.scatter(
            err.x[ex], err.y[ex], s=8, marker="x", color="0.3", lw=0.6, zorder=2,
            label=f"excluded ({int(ex.sum())})",
        )  # fmt: skip
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east x [m]")
    ax.set_ylabel("north y [m]")
    ax.grid(True, lw=0.3)
    ax.legend(loc="best", fontsize=8, markerscale=3)
    ax.set_title(title or "drive against the reference")
    f = out_dir / "path.png"
    fig.savefig(f, dpi=110)
    plt.close(fig)
    files.append(f)

    fig, ax = plt.subplots(figsize=(11, 4.5), layout="constrained")
    for ft in sorted(FixType, reverse=True):
        m = used & (err.fix == ft)
        if m.any():
            ax.scatter(err.s[m], err.e_y[m], s=4, color=FIX_COLOURS[ft], label=ft.key)
    ax.axhline(0.0, color="k", lw=0.6)
    for s0, _ in segment_bounds(path)[1:]:
        if math.isfinite(s0):
            ax.axvline(s0, color="0.6", ls=":", lw=0.8)
    if len(path.segment_kinds) > 1:
        for (s0, s1), kind in zip(segment_bounds(path), path.segment_kinds, strict=True):
            if math.isfinite(s0):
                ax.text(
                    0.5 * (s0 + s1), 1.0, kind, transform=ax.get_xaxis_transform(),
                    ha="center", va="bottom", fontsize=7, color="0.4",
                )  # fmt: skip
    ax.set_xlabel("arc length s [m]")
    ax.set_ylabel("lateral error e_y [m] (left +)")
    ax.grid(True, lw=0.3)
    if used.any():
        ax.legend(loc="best", fontsize=8, markerscale=3)
    f = out_dir / "lateral_error.png"
    fig.savefig(f, dpi=110)
    plt.close(fig)
    files.append(f)
    return files


__all__ = ["plot_drive"]

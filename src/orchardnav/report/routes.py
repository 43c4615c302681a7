"""PNG previews of routes: a reference route with its curvature, a block route with its rows.

matplotlib is imported inside the functions, with the Agg backend.
"""

from __future__ import annotations

import os
from pathlib import Path as FsPath

import numpy as np
from numpy.typing import NDArray

from orchardnav.paths.block import BlockRoute
from orchardnav.paths.path import Path
from orchardnav.report.colours import SEGMENT_COLOURS


def plot_route(
    path: Path,
    out: str | os.PathLike[str],
    r_min: float | None = None,
    title: str | None = None,
    waypoints: NDArray[np.float64] | None = None,
) -> FsPath:
    """PNG preview: the route coloured by segment kind (violations of ``r_min`` in red,
    waypoints as dots) above its curvature over arc length with the +/- 1/r_min bounds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = FsPath(out)
    fig, (ax, axk) = plt.subplots(
        2, 1, figsize=(10, 8), gridspec_kw={"height_ratios": [3, 1]}, layout="constrained"
    )
    seen: set[str] = set()
    # one run of samples per segment id (ids are contiguous along a route): linear in the
    # samples, not segments x samples
    seg = np.asarray(path.segment)
    cut = np.flatnonzero(np.diff(seg)) + 1
    run_lo = np.r_[0, cut]
    run_hi = np.r_[cut, seg.size]  # exclusive
    first: dict[int, int] = {}
    last: dict[int, int] = {}
    for a, b in zip(run_lo.tolist(), run_hi.tolist(), strict=True):
        sid = int(seg[a])
        first.setdefault(sid, a)
        last[sid] = b - 1
    for sid, kind in enumerate(path.segment_kinds):
        if sid not in first:
            continue
        lo, hi = first[sid], min(last[sid] + 2, len(path))  # close the gap to the next segment
        ax.plot(
            path.x[lo:hi],
            path.y[lo:hi],
            color=SEGMENT_COLOURS.get(kind, "tab:green"),
            lw=1.6,
            label=kind if kind not in seen else None,
        )
        seen.add(kind)
    ax.plot(path.x[0], path.y[0], "k^", ms=8, label="start")
    ax.plot(path.x[-1], path.y[-1], "ks", ms=7, label="end")
    if waypoints is not None:
        ax.plot(waypoints[:, 0], waypoints[:, 1], "k.", ms=5, label="waypoints")
    axk.plot(path.s, path.curvature, color="tab:blue", lw=1.0)
    if r_min is not None:
        bad = np.abs(path.curvature) > 1.0 / r_min + 1e-6
        if bad.any():
            xb = np.where(bad, path.x, np.nan)
            yb = np.where(bad, path.y, np.nan)
            ax.plot(xb, yb, color="tab:red", lw=3.0, label=f"radius < {r_min:g} m")
            axk.plot(path.s, np.where(bad, path.curvature, np.nan), color="tab:red", lw=2.0)
        for k in (1.0 / r_min, -1.0 / r_min):
            axk.axhline(k, color="tab:red", ls="--", lw=0.8)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east x [m]")
    ax.set_ylabel("north y [m]")
    ax.grid(True, lw=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title or f"route: {path.length:.1f} m")
    axk.set_xlabel("arc length s [m]")
    axk.set_ylabel("curvature [1/m]")
    axk.grid(True, lw=0.3)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


def plot_block_route(br: BlockRoute, out: str | os.PathLike[str], title: str) -> FsPath:
    """PNG: the route by segment kind, the boundary, the row ids, pivots and cusps, the
    turns that do not fit in red."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = FsPath(out)
    p = br.path
    fig, ax = plt.subplots(figsize=(10, 9), layout="constrained")
    if br.boundary is not None:
        ring = np.vstack([br.boundary, br.boundary[:1]])
        ax.plot(ring[:, 0], ring[:, 1], color="k", lw=1.2, label="boundary")
    seg = np.asarray(p.segment)
    cut = np.flatnonzero(np.diff(seg)) + 1
    seen: set[str] = set()
    bad = {t.index for t in br.misfits}
    for a, b in zip(np.r_[0, cut].tolist(), np.r_[cut, seg.size].tolist(), strict=True):
        sid = int(seg[a])
        kind = p.segment_kinds[sid]
        colour = SEGMENT_COLOURS.get(kind, "tab:green")
        label = kind
        if br.segment_turns.get(sid) in bad:
            colour, label = "tab:red", "turn that does not fit"
        hi = min(b + 1, len(p))
        ax.plot(p.x[a:hi], p.y[a:hi], color=colour, lw=1.3, label=None if label in seen else label)
        seen.add(label)
    st = p.stops
    if st.s.size:
        piv, cusp = st.index[st.pivot], st.index[~st.pivot]
        if piv.size:
            ax.plot(p.x[piv], p.y[piv], "o", ms=3, color="tab:orange", label="pivot")
        if cusp.size:
            ax.plot(p.x[cusp], p.y[cusp], "x", ms=5, color="tab:purple", label="cusp")
    for r in br.rows:
        mid = r.xy[r.xy.shape[0] // 2] if r.xy.shape[0] > 2 else r.xy.mean(axis=0)
        ax.annotate(r.id, mid, fontsize=6, ha="center", va="center", color="0.3")
    ax.plot(p.x[0], p.y[0], "k^", ms=8, label="start")
    ax.plot(p.x[-1], p.y[-1], "ks", ms=7, label="end")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("east x [m]")
    ax.set_ylabel("north y [m]")
    ax.grid(True, lw=0.3)
    ax.legend(loc="best", fontsize=8)
    ax.set_title(title)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out


__all__ = ["plot_block_route", "plot_route"]

"""Issue 20 acceptance: a 30-row block through `route rows` and `orchardnav run`.

The block (``orchardnav.paths.block.synthetic_block``): 30 rows 3.5 m apart, 80-120 m long
across the block, directions fanning out over 2 degrees, a
boundary 6 m (then 2 m) beyond the row ends. For each boundary: `route rows --order skip-1
--turn auto --r-min 2.5` (turn types, clearance), then the closed loop of the proposed
method (and the baseline) on the scenario built from the rows file, 5 trials, with the
true lateral error measured leg-aware (see docs/routes.md). Also `--turn omega --strict`
on the 2 m boundary (must exit 2 naming the first turn).

    python benchmarks/block_routes.py [--trials 5] [--methods proposed,baseline] [--json]

Wall time on 2 shared cores: about 4-6 minutes per boundary and method (3.3 km of route,
20 Hz control, 100 Hz world).
"""

from __future__ import annotations

import argparse
import itertools
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from orchardnav.io.rows_io import write_boundary_geojson, write_rows_csv
from orchardnav.navigation.methods import METHODS
from orchardnav.paths.block import synthetic_block
from orchardnav.paths.path import Path as Path_
from orchardnav.sim.loop import run_closed_loop
from orchardnav.sim.scenario import load_scenario


def _scenario(d: Path, boundary: str) -> Path:
    f = d / f"block_{boundary}.toml"
    f.write_text(
        f"""name = "block-{boundary}"
description = "30-row block, skip-1, auto turns, boundary {boundary}"
[route]
kind = "rows_file"
file = "rows.csv"
boundary = "{boundary}.geojson"
order = "skip-1"
turn = "auto"
r_min = 2.5
[sim]
max_time = 6000.0
""",
        encoding="utf-8",
    )
    return f


def leg_aware_errors(path: Path_, data: dict) -> np.ndarray:
    """True lateral error [m] of a recorded trial, projected on the leg the navigator was on
    (the loop's own truth projection is not leg-aware; it matters only at cusps)."""
    lo, hi = path.leg_bounds()
    s_est = np.nan_to_num(data["s_est"])
    leg = np.minimum(path.leg_of(s_est), lo.size - 1)
    th = data["theta"]
    pr = path.project(
        data["x"], data["y"], th, s_guess=s_est, window_back=1.0, window_ahead=2.0,
        s_lo=lo[leg], s_hi=hi[leg],
    )  # fmt: skip
    return pr.e_y[data["active"] > 0]


def pictures(out: Path) -> list[Path]:
    """The pictures of docs/routes.md: the 30-row block with both boundaries (route rows
    PNGs) and a close-up of each turn type at one headland."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from orchardnav.paths.block import block_route
    from orchardnav.report.colours import SEGMENT_COLOURS
    from orchardnav.report.routes import plot_block_route

    out.mkdir(parents=True, exist_ok=True)
    files = []
    rows, _ = synthetic_block(margin=6.0)
    for m in (6.0, 2.0):
        _, poly = synthetic_block(margin=m)
        br = block_route(rows, order="skip-1", turn="auto", r_min=2.5, boundary=poly)
        title = f"30 rows, skip-1, --turn auto, boundary {m:g} m beyond the row ends"
        files.append(plot_block_route(br, out / f"routes_block_{m:g}m.png", title))
    fig, axes = plt.subplots(1, 4, figsize=(14, 4.2), layout="constrained")
    small, poly = synthetic_block(n_rows=4, length=(30.0, 31.0), margin=6.0)
    for ax, turn in zip(axes, ("omega", "bulb", "three-point", "pivot"), strict=True):
        margin = 10.0 if turn == "bulb" else 6.0
        _, poly = synthetic_block(n_rows=4, length=(30.0, 31.0), margin=margin)
        br = block_route(small, turn=turn, r_min=2.5, boundary=poly)
        p = br.path
        ring = np.vstack([poly, poly[:1]])
        ax.plot(ring[:, 0], ring[:, 1], "k", lw=1)
        seg = np.asarray(p.segment)
        cut = np.r_[0, np.flatnonzero(np.diff(seg)) + 1, seg.size]
        for a, b in itertools.pairwise(cut):
            kind = p.segment_kinds[int(seg[a])]
            hi = min(int(b) + 1, len(p))
            ax.plot(p.x[a:hi], p.y[a:hi], color=SEGMENT_COLOURS.get(kind, "g"), lw=1.5)
        st = p.stops
        ax.plot(p.x[st.index[st.pivot]], p.y[st.index[st.pivot]], "o", color="tab:orange")
        ax.plot(p.x[st.index[~st.pivot]], p.y[st.index[~st.pivot]], "x", color="tab:purple")
        t1 = br.turns[0].chosen
        ax.set_title(f"{turn}: {t1.length:.1f} m, {t1.stops} stop(s)", fontsize=10)
        ax.set_xlim(24, 46)
        ax.set_ylim(-4, 8)
        ax.set_aspect("equal")
        ax.grid(True, lw=0.3)
    fig.suptitle(
        "turn 1 of a 4-row block, rows 3.5 m apart, R_min 2.5 m (row: green, turn: "
        "blue, reverse: purple; o pivot, x cusp; black: boundary)",
        fontsize=10,
    )
    files.append(out / "routes_turn_types.png")
    fig.savefig(files[-1], dpi=80)
    plt.close(fig)
    return files


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=5)
    ap.add_argument("--methods", default="proposed,baseline")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--pictures", type=Path, default=None, help="write the docs' PNGs here")
    args = ap.parse_args()
    if args.pictures is not None:
        for f in pictures(args.pictures):
            print("wrote", f)
        return
    out: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        rows, _ = synthetic_block(margin=6.0)
        write_rows_csv(rows, d / "rows.csv")
        for m in (6.0, 2.0):
            _, poly = synthetic_block(margin=m)
            write_boundary_geojson(poly, d / f"b{m:g}m.geojson")
        exe = [sys.executable, "-m", "orchardnav", "route", "rows", str(d / "rows.csv")]
        for m in (6.0, 2.0):
            name = f"b{m:g}m"
            res: dict = {}
            cmd = [*exe, "--order", "skip-1", "--turn", "auto", "--r-min", "2.5"]
            cmd += ["--headland-boundary", str(d / f"{name}.geojson"), "--out", str(d / name)]
            cmd += ["--strict"]
            p = subprocess.run(cmd, capture_output=True, text=True)
            res["route_rows_exit"] = p.returncode
            res["report"] = p.stdout.splitlines()[:4]
            strict = subprocess.run(
                [*exe, "--order", "skip-1", "--turn", "omega", "--r-min", "2.5",
                 "--headland-boundary", str(d / f"{name}.geojson"),
                 "--out", str(d / f"{name}_omega"), "--strict"],
                capture_output=True, text=True,
            )  # fmt: skip
            res["omega_strict_exit"] = strict.returncode
            res["omega_strict_stderr"] = strict.stderr.strip()
            sc = load_scenario(str(_scenario(d, name)))
            seeds = list(range(args.trials))
            for meth in args.methods.split(","):
                t0 = time.perf_counter()
                lr = run_closed_loop(sc, [METHODS[meth]], seeds, record=set(range(len(seeds))))
                wall = time.perf_counter() - t0
                run = lr.runs[meth]
                fin = [tr.finished for tr in run.trials]
                ey = [leg_aware_errors(lr.path, run.series[i].data) for i in range(len(seeds))]
                res[meth] = dict(
                    finished=f"{sum(fin)}/{len(fin)}",
                    time_s=[round(tr.time_s, 1) for tr in run.trials],
                    rmse_m=round(float(np.mean([np.sqrt(np.mean(e**2)) for e in ey])), 4),
                    max_m=round(float(np.mean([np.max(np.abs(e)) for e in ey])), 3),
                    stops=[tr.safety.stops for tr in run.trials],
                    wall_s=round(wall, 1),
                    length_m=round(lr.path.length, 2),
                )
                if not args.json:
                    print(name, meth, res[meth], flush=True)
            out[name] = res
            if not args.json:
                print(name, "route rows:", *res["report"], sep="\n  ")
                print(f"  --turn omega --strict: exit {strict.returncode}: {strict.stderr.strip()}")
    if args.json:
        print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()

"""Gain tuning of the peer methods with the same effort as benchmarks/tune_gains.py.

Procedure (docs/peers.md), identical in size to the proposed/baseline tuning: on TUNING
seeds (default 100000..100003, disjoint from the evaluation seeds), a two-stage coordinate
search per peer, 27 configurations each:
  stage 1 (15): the controller's two main gains on a 5 x 3 grid (estimator fixed),
  stage 2 (12): the estimator's noise settings on a 4 x 3 grid (controller at the stage-1
                best): GNSS accuracy inflation for float/DGPS/single x process-noise scale;
                for the IMM peers the same grid as the proposed estimator's stage 2.
Where a winner sat on a grid edge the grid was shifted and the search rerun (RUNS).
Objective: mean per-trial lateral RMSE against the true pose on the vineyard scenario.
The world is never changed. Prints every configuration's score and the winners as JSON.

    python benchmarks/tune_peers.py [--trials 4] [--seed 100000] [--only mpc] [--run N] [--jobs 2]
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from dataclasses import replace

import numpy as np

from orchardnav.sim.methods import METHODS, Method
from orchardnav.sim.parallel import run_trials
from orchardnav.sim.scenario import load_scenario
from orchardnav.sim.seeds import require_tuning_seeds

#: Per peer, the tuning runs: the stage-1 controller grid (two gain names, 5 x 3 values),
#: the stage-2 estimator grid (4 inflations x 3 process-noise scales) and the estimator
#: (inflation, scale) used in stage 1. Scales are relative to the untuned initial guesses
#: (tune_gains.py's convention; the proposed estimator's defaults are 0.3 x).
RUNS: dict[str, list[dict]] = {
    "pure-pursuit": [
        # look-ahead time k_la [s] x curvature-regulation radius r_reg [m] (0: off), l_min 0.5
        dict(
            controller=(("k_la", "r_reg"), [0.6, 0.7, 0.85, 1.0, 1.3], [0.0, 3.0, 6.0]),
            inflation=[1.5, 3.0, 5.0, 8.0],
            noise=[0.1, 0.3, 1.0],
            stage1=(3.0, 0.3),
        )
    ],
    "mpc": [
        # lateral x heading weight (r = 1 fixed: only the ratios matter)
        dict(
            controller=(("q_y", "q_theta"), [10.0, 30.0, 100.0, 300.0, 1000.0], [0.3, 1.0, 3.0]),
            inflation=[1.5, 3.0, 5.0, 8.0],
            noise=[0.1, 0.3, 1.0],
            stage1=(3.0, 0.3),
        )
    ],
    # The single EKF must absorb every unmodelled slip with one model: its grids were
    # shifted up until the winners were inside (run 1, not listed, started from the firm
    # model's noise and every configuration locked out: RMSE 0.35-1.1 m). The method uses
    # the best configuration of all runs (docs/peers.md).
    "ekf-robust": [
        dict(  # run 2: the proposed method's stage-1 grid -> corner k_e 8, k_theta 2.5
            controller=(("k_e", "k_theta"), [1.0, 2.0, 3.0, 5.0, 8.0], [1.0, 1.5, 2.5]),
            inflation=[1.5, 3.0, 5.0, 8.0],
            noise=[1.0, 3.0, 10.0],
            stage1=(3.0, 10.0),
        ),
        dict(  # run 3 -> k_e 12, k_theta 4 (corner); inflation 8, noise 30 (edge): 0.0132
            controller=(("k_e", "k_theta"), [2.0, 3.0, 5.0, 8.0, 12.0], [1.5, 2.5, 4.0]),
            inflation=[3.0, 5.0, 8.0, 12.0],
            noise=[3.0, 10.0, 30.0],
            stage1=(3.0, 10.0),
        ),
        dict(  # run 4 -> k_e 12, k_theta 6 (flat in k_theta); inflation 8, noise 30: 0.0146
            controller=(("k_e", "k_theta"), [5.0, 8.0, 12.0, 18.0, 27.0], [2.5, 4.0, 6.0]),
            inflation=[5.0, 8.0, 12.0, 18.0],
            noise=[10.0, 30.0, 100.0],
            stage1=(3.0, 10.0),
        ),
    ],
}
#: the scale that each method's current estimator defaults correspond to
DEFAULT_SCALE = {"pure-pursuit": 0.3, "mpc": 0.3, "ekf-robust": 30.0}


def score(scenario, variants: list[Method], seeds: list[int], jobs: int) -> list[float]:
    res = run_trials(scenario, variants, seeds, n_jobs=jobs)
    return [float(np.mean([t.lateral.rmse for t in res.runs[v.name].trials])) for v in variants]


def estimator_variant(m: Method, infl: float, qs: float, ref: Method, ref_scale: float) -> Method:
    """``m`` with the estimator of ``ref`` scaled: inflation and process-noise scale.

    The scale applies to the *untuned* starting noise, as in tune_gains.py: the defaults
    of ``ref`` are ``ref_scale`` x the initial guesses, so ``qs == ref_scale`` reproduces them.
    """
    e = ref.estimator
    f = qs / ref_scale
    hyp = tuple(
        replace(h, sigma_u=h.sigma_u * f, q_add=tuple(q * f for q in h.q_add)) for h in e.hypotheses
    )
    inflation = (1.0, infl, infl, infl, 1.0)
    est = replace(e, hypotheses=hyp, noise=replace(e.noise, inflation=inflation))
    return replace(m, name=f"{m.name}~{infl}_{qs}", estimator=est)


def tune(name: str, run: dict, sc, seeds: list[int], jobs: int):
    base = METHODS[name]
    (g1, g2), v1s, v2s = run["controller"]
    grid1 = list(itertools.product(v1s, v2s))
    est1 = estimator_variant(base, *run["stage1"], base, DEFAULT_SCALE[name]).estimator
    v1 = [
        replace(
            base,
            name=f"{name}:{a}_{b}",
            gains=replace(base.gains, **{g1: a, g2: b}),
            estimator=est1,
        )
        for a, b in grid1
    ]
    s1 = score(sc, v1, seeds, jobs)
    best1 = v1[int(np.argmin(s1))]
    grid2 = list(itertools.product(run["inflation"], run["noise"]))
    v2 = [estimator_variant(best1, infl, qs, base, DEFAULT_SCALE[name]) for infl, qs in grid2]
    s2 = score(sc, v2, seeds, jobs)
    return (g1, g2), grid1, s1, grid2, s2


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=4)
    ap.add_argument("--seed", type=int, default=100000)
    ap.add_argument("--scenario", default="vineyard")
    ap.add_argument("--only", choices=sorted(RUNS), default=None)
    ap.add_argument("--run", type=int, default=None, help="only this run (1-based) per peer")
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args()
    sc = load_scenario(a.scenario)
    seeds = require_tuning_seeds(range(a.seed, a.seed + a.trials), "tune_peers")
    out: dict = {"scenario": a.scenario, "tuning_seeds": seeds}
    for name, runs in RUNS.items():
        if a.only and a.only != name:
            continue
        out[name] = []
        for i, run in enumerate(runs, start=1):
            if a.run is not None and a.run != i:
                continue
            t0 = time.perf_counter()
            gains, g1, s1, g2, s2 = tune(name, run, sc, seeds, a.jobs)
            res = {
                "run": i,
                "stage1_params": list(gains),
                "stage1_estimator": list(run["stage1"]),
                "stage1": [{"params": p, "rmse": r} for p, r in zip(g1, s1, strict=True)],
                "stage1_best": g1[int(np.argmin(s1))],
                "stage2_params": ["inflation", "noise_scale"],
                "stage2": [{"params": p, "rmse": r} for p, r in zip(g2, s2, strict=True)],
                "stage2_best": g2[int(np.argmin(s2))],
                "best_rmse": float(min(s2)),
                "configs_evaluated": len(g1) + len(g2),
                "wall_s": time.perf_counter() - t0,
            }
            out[name].append(res)
            print(json.dumps({name: res}, indent=1), flush=True)
    print(json.dumps({k: v for k, v in out.items() if k in ("scenario", "tuning_seeds")}))


if __name__ == "__main__":
    from orchardnav.errors import UserError

    try:
        main()
    except UserError as exc:  # e.g. evaluation seeds: one line, exit code 2
        import sys

        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None

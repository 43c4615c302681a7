"""Gain tuning with equal effort for the baseline and the proposed method.

Procedure (docs/tuning.md): on TUNING seeds (default 100000..100003, disjoint from the
evaluation seeds 0..N-1 and 1000..1000+N-1), a two-stage coordinate search per method
family, the same number of configurations for each:
  stage 1: controller gains on a grid (estimator at its default),
  stage 2: estimator noise settings on a grid (controller at the stage-1 best).
Objective: mean per-trial lateral RMSE against the true pose on the vineyard scenario.
The world is never changed. Prints every configuration's score and the winners as JSON.

    python benchmarks/tune_gains.py [--trials 4] [--seed 100000] [--scenario vineyard]
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from dataclasses import replace

import numpy as np

from orchardnav.sim.loop import run_closed_loop
from orchardnav.sim.methods import METHODS, Method
from orchardnav.sim.scenario import load_scenario
from orchardnav.sim.seeds import require_tuning_seeds


def score(scenario, variants: list[Method], seeds: list[int]) -> list[float]:
    res = run_closed_loop(scenario, variants, seeds)
    return [float(np.mean([t.lateral.rmse for t in res.runs[v.name].trials])) for v in variants]


def tune_baseline(sc, seeds):
    base = METHODS["baseline"]
    grid1 = list(itertools.product([1.0, 2.0, 3.0, 5.0, 8.0], [0.1, 0.3, 1.0]))
    v1 = [
        replace(base, name=f"b1_{k}_{ks}", gains=replace(base.gains, k=k, k_soft=ks))
        for k, ks in grid1
    ]
    s1 = score(sc, v1, seeds)
    best1 = v1[int(np.argmin(s1))]
    grid2 = list(itertools.product([0.03, 0.1, 0.2, 0.4], [0.1, 0.3, 1.0]))
    v2 = []
    for sp, qs in grid2:
        e = base.estimator
        hyp = tuple(
            replace(h, sigma_u=h.sigma_u * qs, q_add=tuple(q * qs for q in h.q_add))
            for h in e.hypotheses
        )
        est = replace(e, hypotheses=hyp, noise=replace(e.noise, sigma_pos=sp))
        v2.append(replace(best1, name=f"b2_{sp}_{qs}", estimator=est))
    s2 = score(sc, v2, seeds)
    return grid1, s1, grid2, s2


def tune_proposed(sc, seeds):
    base = METHODS["proposed"]
    grid1 = list(itertools.product([1.0, 2.0, 3.0, 5.0, 8.0], [1.0, 1.5, 2.5]))
    v1 = [
        replace(base, name=f"p1_{ke}_{kt}", gains=replace(base.gains, k_e=ke, k_theta=kt))
        for ke, kt in grid1
    ]
    s1 = score(sc, v1, seeds)
    best1 = v1[int(np.argmin(s1))]
    grid2 = list(itertools.product([1.5, 3.0, 5.0, 8.0], [0.1, 0.3, 1.0]))
    v2 = []
    for infl, qs in grid2:
        e = base.estimator
        hyp = tuple(
            replace(h, sigma_u=h.sigma_u * qs, q_add=tuple(q * qs for q in h.q_add))
            for h in e.hypotheses
        )
        inflation = (1.0, infl, infl, infl, 1.0)
        est = replace(e, hypotheses=hyp, noise=replace(e.noise, inflation=inflation))
        v2.append(replace(best1, name=f"p2_{infl}_{qs}", estimator=est))
    s2 = score(sc, v2, seeds)
    return grid1, s1, grid2, s2


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=4)
    ap.add_argument("--seed", type=int, default=100000)
    ap.add_argument("--scenario", default="vineyard")
    ap.add_argument("--only", choices=["baseline", "proposed"], default=None)
    a = ap.parse_args()
    sc = load_scenario(a.scenario)
    seeds = require_tuning_seeds(range(a.seed, a.seed + a.trials), "tune_gains")
    out = {"scenario": a.scenario, "tuning_seeds": seeds}
    for fam, fn in (("baseline", tune_baseline), ("proposed", tune_proposed)):
        if a.only and a.only != fam:
            continue
        t0 = time.perf_counter()
        g1, s1, g2, s2 = fn(sc, seeds)
        out[fam] = {
            "stage1": [{"params": p, "rmse": r} for p, r in zip(g1, s1, strict=True)],
            "stage1_best": g1[int(np.argmin(s1))],
            "stage2": [{"params": p, "rmse": r} for p, r in zip(g2, s2, strict=True)],
            "stage2_best": g2[int(np.argmin(s2))],
            "best_rmse": float(min(s2)),
            "configs_evaluated": len(g1) + len(g2),
            "wall_s": time.perf_counter() - t0,
        }
        print(json.dumps({fam: out[fam]}, indent=1), flush=True)
    print(json.dumps({k: v for k, v in out.items() if k in ("scenario", "tuning_seeds")}))


if __name__ == "__main__":
    from orchardnav.errors import UserError

    try:
        main()
    except UserError as exc:  # e.g. evaluation seeds: one line, exit code 2
        import sys

        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(2) from None

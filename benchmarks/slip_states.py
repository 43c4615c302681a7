"""Issue 13 measurement: lateral RMSE, success and position NEES/dof per method and scenario.

    PYTHONPATH=src python benchmarks/slip_states.py --scenarios side-slope,vineyard \
        --methods proposed,proposed+slip,ekf-robust --trials 6 --seed 100000

Tuning seeds (>= 100000) only while developing (docs/tuning.md). Prints one line per
scenario and method: success (finished, |e_y| <= 0.5 m), mean RMSE [m], mean max [m],
position NEES/dof (time-averaged per trial, then averaged over trials).
"""

from __future__ import annotations

import argparse

import numpy as np


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenarios", default="side-slope")
    ap.add_argument("--methods", default="proposed,proposed+slip,ekf-robust")
    ap.add_argument("--trials", type=int, default=2)
    ap.add_argument("--seed", type=int, default=100000)
    a = ap.parse_args()
    if a.seed < 100000:
        raise SystemExit("development measurements use tuning seeds >= 100000")
    from orchardnav.evaluation.consistency import consistency
    from orchardnav.navigation.methods import get_methods
    from orchardnav.sim.loop import run_closed_loop
    from orchardnav.sim.scenario import load_scenario
    from orchardnav.tuning.objective import trial_failed

    seeds = list(range(a.seed, a.seed + a.trials))
    methods = get_methods(a.methods.split(","))
    print("scenario method success rmse_m mean_max_m nees_pos_per_dof")
    for name in a.scenarios.split(","):
        sc = load_scenario(name)
        res = run_closed_loop(sc, methods, seeds, record=set(range(len(seeds))))
        for m in methods:
            run = res.runs[m.name]
            ok = sum(not trial_failed(t) for t in run.trials)
            rmse = np.mean([t.lateral.rmse for t in run.trials])
            mx = np.mean([t.lateral.max for t in run.trials])
            sers = [run.series[k] for k in sorted(run.series)]
            per = consistency(sers)["per_trial"]
            nees = np.mean([float(t["position_nees"]) for t in per])  # ratio = NEES/dof
            print(f"{name} {m.name} {ok}/{len(run.trials)} {rmse:.4f} {mx:.4f} {nees:.2f}")


if __name__ == "__main__":
    main()

"""Issue 13 round 2: `proposed+slip` with and without traction control (control/traction.py).

    PYTHONPATH=src python benchmarks/traction.py --trials 6 --seed 100000 \
        --scenarios benchmarks/scenarios/wet-grade.toml,severe-slip

Tuning seeds (>= 100000) only. Each variant is `proposed+slip` with a gains override
(``--variants``: name=key:value;key:value, default: traction on / off). One line per
scenario and variant: success (finished, |e_y| <= 0.5 m), mean RMSE [m], mean max [m],
mean peak true track slip [-], time with a true track slip >= 0.5 [%], time stopped and
slowed [%], position NEES/dof.
"""

from __future__ import annotations

import argparse
from dataclasses import replace

import numpy as np

DEFAULT_VARIANTS = "tc-on=traction:1,tc-off=traction:0"


def _variants(spec: str):
    from orchardnav.navigation.config import apply_config
    from orchardnav.navigation.methods import get_methods

    base = get_methods(["proposed+slip"])[0]
    out = []
    for item in spec.split(","):
        name, _, kv = item.partition("=")
        gains: dict[str, float | bool] = {}
        for pair in filter(None, kv.split(";")):
            k, _, v = pair.partition(":")
            gains[k] = bool(int(v)) if k in ("traction", "sigma_speed") else float(v)
        m = apply_config(base, {"gains": gains}) if gains else base
        out.append(replace(m, name=f"proposed+slip[{name}]"))
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenarios", default="benchmarks/scenarios/wet-grade.toml")
    ap.add_argument("--variants", default=DEFAULT_VARIANTS)
    ap.add_argument("--trials", type=int, default=2)
    ap.add_argument("--seed", type=int, default=100000)
    a = ap.parse_args()
    if a.seed < 100000:
        raise SystemExit("development measurements use tuning seeds >= 100000")
    from orchardnav.evaluation.consistency import consistency
    from orchardnav.sim.loop import run_closed_loop
    from orchardnav.sim.scenario import load_scenario
    from orchardnav.tuning.objective import trial_failed

    seeds = list(range(a.seed, a.seed + a.trials))
    methods = _variants(a.variants)
    print("scenario variant success rmse_m mean_max_m peak_slip spin_pct stop_pct slow_pct nees")
    for name in a.scenarios.split(","):
        sc = load_scenario(name)
        res = run_closed_loop(sc, methods, seeds, record=set(range(len(seeds))))
        for m in methods:
            run = res.runs[m.name]
            ok = sum(not trial_failed(t) for t in run.trials)
            rmse = np.mean([t.lateral.rmse for t in run.trials])
            mx = np.mean([t.lateral.max for t in run.trials])
            sers = [run.series[k] for k in sorted(run.series)]
            peak, spin, stop, slow = [], [], [], []
            for s in sers:
                d = s.data
                on = d["active"] > 0
                i = np.maximum(np.abs(d["slip_left"]), np.abs(d["slip_right"]))[on]
                peak.append(float(np.nanmax(i)) if i.size else np.nan)
                spin.append(100.0 * float(np.mean(i >= 0.5)) if i.size else np.nan)
                stop.append(100.0 * float(np.mean(d["status"][on] == 2)))
                slow.append(100.0 * float(np.mean(d["status"][on] == 1)))
            per = consistency(sers)["per_trial"]
            nees = np.mean([float(t["position_nees"]) for t in per])
            print(
                f"{sc.name} {m.name} {ok}/{len(run.trials)} {rmse:.4f} {mx:.4f} "
                f"{np.mean(peak):.3f} {np.mean(spin):.1f} {np.mean(stop):.1f} "
                f"{np.mean(slow):.1f} {nees:.2f}"
            )


if __name__ == "__main__":
    main()

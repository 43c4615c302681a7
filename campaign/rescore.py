"""Score every campaign-2 method on the tuning family, tuned and at its reference values.

python campaign/rescore.py [METHOD ...]      (from the repository root; tuning seeds only)

Per method: the objective, trials that succeeded (of 12), the mean lateral RMSE of the
trials that succeeded and their mean SLOW/STOP share; first with the reference definition
(navigation/methods.py, no tuned values), then with campaign/tuned-2.toml.
"""

from __future__ import annotations

import sys
import tomllib
from pathlib import Path

import numpy as np

from orchardnav.navigation.config import apply_config
from orchardnav.navigation.methods import REFERENCE
from orchardnav.sim.loop import run_closed_loop
from orchardnav.tuning.family import family
from orchardnav.tuning.objective import degraded_share, score_trials, trial_failed

SEEDS = [100000, 100001, 100002, 100003]
TUNED = tomllib.loads((Path(__file__).parent / "tuned-2.toml").read_text())["methods"]


def score(method) -> str:
    trials = []
    for sc in family(SEEDS[0], 3):
        trials += run_closed_loop(sc, [method], SEEDS).runs[method.name].trials
    value = score_trials(trials)[0]
    ok = [t for t in trials if not trial_failed(t)]
    rmse = np.mean([float(t.lateral.rmse) for t in ok]) if ok else float("nan")
    slow = np.mean([degraded_share(t) for t in ok]) if ok else float("nan")
    return f"{value:.4f} | {len(ok)}/{len(trials)} | {rmse:.4f} | {100 * slow:.1f} %"


HEAD = "| method | values | objective [m] | success | RMSE of the successes [m] | SLOW/STOP |"


def main(names: list[str]) -> None:
    print(HEAD)
    print("|---|---|---|---|---|---|")
    for name in names or list(TUNED):
        ref = REFERENCE[name]
        print(f"| {name} | reference | {score(ref)} |", flush=True)
        print(f"| | campaign 2 | {score(apply_config(ref, TUNED[name]))} |", flush=True)


if __name__ == "__main__":
    main(sys.argv[1:])

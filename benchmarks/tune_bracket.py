"""Bracketing run for the proposed controller gains (the treatment the peers got).

python benchmarks/tune_bracket.py   # vineyard, tuning seeds 100000-100003; prints JSON
"""

import itertools
import json
import time
from dataclasses import replace

import numpy as np

from orchardnav.sim.loop import run_closed_loop
from orchardnav.sim.methods import METHODS
from orchardnav.sim.scenario import load_scenario
from orchardnav.sim.seeds import require_tuning_seeds

sc = load_scenario("vineyard")
seeds = require_tuning_seeds(range(100000, 100004), "tune_bracket")
base = METHODS["proposed"]
grid = list(itertools.product([5.0, 8.0, 12.0, 16.0, 20.0], [2.5, 4.0, 6.0]))
v = [replace(base, name=f"p_{a}_{b}", gains=replace(base.gains, k_e=a, k_theta=b)) for a, b in grid]
t0 = time.perf_counter()
res = run_closed_loop(sc, v, seeds)
out = [
    {"params": p, "rmse": float(np.mean([t.lateral.rmse for t in res.runs[m.name].trials]))}
    for p, m in zip(grid, v, strict=True)
]
print(json.dumps({"proposed_stage1_bracket": out, "wall_s": time.perf_counter() - t0}, indent=1))

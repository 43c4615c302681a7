"""The run summary (``summary.json``): per-trial statistics, aggregates, the comparison."""

from __future__ import annotations

from typing import Any

import numpy as np

from orchardnav.evaluation.stats import paired_reduction
from orchardnav.results import MethodSummary
from orchardnav.sim.loop import LoopResult


def build_summary(res: LoopResult, seed: int, reference: str = "baseline") -> dict[str, Any]:
    """Summary dict of a closed-loop run (JSON-ready)."""
    sc = res.scenario
    out: dict[str, Any] = {
        "scenario": sc.name,
        "description": sc.description,
        "trials": len(res.seeds),
        "seed": int(seed),
        "seeds": [int(s) for s in res.seeds],
        "speed_mps": sc.speed,
        "path": {
            "length_m": float(res.path.length),
            "min_radius_m": float(1.0 / max(np.max(np.abs(res.path.curvature)), 1e-12)),
            "radius_violations": [
                {"s_start": a, "s_end": b, "min_radius": c} for a, b, c in res.radius_violations
            ],
        },
        "methods": {},
    }
    for name, run in res.runs.items():
        out["methods"][name] = MethodSummary.of(run.method.description, run.trials).to_dict()
    comp: dict[str, Any] = {}
    names = list(res.runs)
    if reference in res.runs:
        base = np.array([t.lateral.rmse for t in res.runs[reference].trials])
        for name in names:
            if name == reference:
                continue
            new = np.array([t.lateral.rmse for t in res.runs[name].trials])
            comp[name] = paired_reduction(base, new).to_dict()
        if "proposed" in comp:
            comp["lateral_rmse_reduction_pct"] = comp["proposed"]["pct"]
        comp["reference"] = reference
    out["comparison"] = comp
    return out

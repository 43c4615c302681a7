"""The tuning objective: mean lateral RMSE plus a penalty for every failed trial.

For every scenario and tuning seed one closed-loop trial; a trial *fails* when it does not
reach the end of the route or its largest |e_y| exceeds ``CLEARANCE_M`` (0.5 m, a row's
clearance). objective = mean over trials of (lateral RMSE [m] + ``PENALTY_M`` if failed).
The RMSE is the trial's own, over the route it drove; the penalty (larger than any RMSE
inside the clearance) makes sure that a method which stops early or leaves the row never
wins by the accuracy of the part it did drive.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from orchardnav.results import TrialResult

CLEARANCE_M = 0.5
PENALTY_M = 0.5


@dataclass(frozen=True)
class Score:
    """One evaluation: the objective [m], its parts and what it cost."""

    value: float
    rmse_mean: float
    failed: int
    trials: int
    cpu_s: float


def trial_failed(t: TrialResult, clearance: float = CLEARANCE_M) -> bool:
    """A trial that did not finish or left +-clearance [m]."""
    return (not t.finished) or not (float(t.lateral.max) <= clearance)


def score_trials(
    trials: list[TrialResult], penalty: float = PENALTY_M
) -> tuple[float, float, int]:
    """(objective, mean RMSE, failed count) of the loop's per-trial results."""
    rmse = np.array([float(t.lateral.rmse) for t in trials])
    rmse = np.where(np.isfinite(rmse), rmse, CLEARANCE_M)
    fail = np.array([trial_failed(t) for t in trials])
    return float(np.mean(rmse + penalty * fail)), float(np.mean(rmse)), int(fail.sum())


def evaluate(method: Any, scenarios: list[Any], seeds: list[int]) -> Score:
    """Run ``method`` on every scenario x seed (seeds batched per scenario) and score it."""
    from orchardnav.sim.loop import run_closed_loop

    c0 = time.process_time()
    trials: list[TrialResult] = []
    for sc in scenarios:
        res = run_closed_loop(sc, [method], list(seeds))
        trials.extend(res.runs[method.name].trials)
    value, rmse, failed = score_trials(trials)
    return Score(value, rmse, failed, len(trials), time.process_time() - c0)


__all__ = ["CLEARANCE_M", "PENALTY_M", "Score", "evaluate", "score_trials", "trial_failed"]

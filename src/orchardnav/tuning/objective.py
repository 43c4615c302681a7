"""The tuning objective: lateral RMSE of the trials that succeed, a fixed cost for a failure.

For every scenario and tuning seed one closed-loop trial; a trial *fails* when it does not
reach the end of the route or its largest |e_y| exceeds ``CLEARANCE_M`` (0.5 m, a row's
clearance). Per trial

    cost = FAILED_COST                                      if it failed,
    cost = RMSE + PENALTY_M * clip((d - DEGRADED_FREE) / DEGRADED_FREE, 0, 1)   otherwise,

with d the share of the trial's time the integrity monitor held it in SLOW or STOP; the
objective is the mean cost over the trials.

- A failure costs the same however it failed (``FAILED_COST`` = 1.5 m, more than any
  trial that succeeds can cost). Campaign 2 found tuning worlds that no method gets
  through (the vehicle cannot climb a wet 8 deg grade); when a failed trial still
  counted its RMSE, the search tuned the gains to the standing error of those hopeless
  trials (docs/tuning.md). Now they are a constant that every configuration pays.
- The degraded-time penalty does for a method that finishes but crawls what the failure
  cost does for one that stops: campaign 1's baseline chose a GNSS sigma so large that
  its monitor held it in SLOW for the whole of every tuning route (slower is more
  accurate), and the same values stopped it on the 480 m vineyard. Up to
  ``DEGRADED_FREE`` (10 %, the allowance of issue 13's long-run goal) SLOW/STOP costs
  nothing; the penalty then ramps linearly to ``PENALTY_M`` at twice that share, so the
  search sees a slope, not a cliff.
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
DEGRADED_FREE = 0.10  # share of a trial's time in SLOW/STOP that costs nothing
FAILED_COST = CLEARANCE_M + 2.0 * PENALTY_M  # [m], any failed trial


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


def degraded_share(t: TrialResult) -> float:
    """Share of the trial's time [0, 1] the integrity monitor held it in SLOW or STOP."""
    duration = float(t.time_s)
    if not duration > 0.0:
        return 0.0
    return min(1.0, (float(t.safety.slow_s) + float(t.safety.stop_s)) / duration)


def degraded_penalty(share: float, penalty: float = PENALTY_M) -> float:
    """0 up to ``DEGRADED_FREE``, then linear to ``penalty`` [m] at twice that share."""
    return penalty * min(1.0, max(0.0, (share - DEGRADED_FREE) / DEGRADED_FREE))


def score_trials(trials: list[TrialResult], penalty: float = PENALTY_M) -> tuple[float, float, int]:
    """(objective, mean RMSE, failed count) of the loop's per-trial results."""
    rmse = np.array([float(t.lateral.rmse) for t in trials])
    rmse = np.where(np.isfinite(rmse), rmse, CLEARANCE_M)
    fail = np.array([trial_failed(t) for t in trials])
    slow = np.array([degraded_penalty(degraded_share(t), penalty) for t in trials])
    cost = np.where(fail, CLEARANCE_M + 2.0 * penalty, rmse + slow)
    return float(np.mean(cost)), float(np.mean(rmse)), int(fail.sum())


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


__all__ = [
    "CLEARANCE_M",
    "DEGRADED_FREE",
    "FAILED_COST",
    "PENALTY_M",
    "Score",
    "degraded_penalty",
    "degraded_share",
    "evaluate",
    "score_trials",
    "trial_failed",
]

"""Per-trial error statistics (streaming), aggregates across trials, paired comparisons.

specification §7. For |e_y|: max, min, mean, std (population, ddof = 0), RMSE; for
|e_theta|: mean, std, max. min <= mean <= RMSE <= max always holds for absolute errors
(mean <= RMSE by Cauchy-Schwarz); the accumulator returns exactly these quantities.
Across trials: mean, sample sd (ddof = 1) and the 95 % Student-t confidence interval of
the per-trial means.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

# The per-trial statistics live in orchardnav.metrics (a leaf the simulator can import
# without importing evaluation); re-exported here.
from orchardnav._types import Array
from orchardnav.metrics import AbsErrorAccumulator, abs_error_stats, mean_ci
from orchardnav.results import MethodAggregate, PairedReduction, TrialResult

__all__ = ["AbsErrorAccumulator", "abs_error_stats", "aggregate", "mean_ci", "paired_reduction"]


def aggregate(trials: Sequence[TrialResult]) -> MethodAggregate:
    """Across-trial aggregate of per-trial ``lateral`` and ``heading`` statistics.

    ``lateral.mean`` is the mean of the per-trial mean |e_y| (sd and 95 % CI of those
    means), ``lateral.rmse`` the mean per-trial RMSE, ``lateral.max_mean`` the mean of
    the per-trial maxima; ``lateral.rmse_range`` the smallest and largest trial RMSE
    (:class:`orchardnav.results.MethodAggregate`).
    """
    return MethodAggregate.of(trials)


def paired_reduction(base: Array, new: Array, level: float = 0.95) -> PairedReduction:
    """Paired RMSE reduction (base - new) / base, per trial and aggregated.

    ``pct`` is the reduction of the mean RMSE, 100 (mean(base) - mean(new)) / mean(base);
    ``per_trial_pct`` and its mean with a Student-t CI; ``wins`` how many trials improved.
    """
    b = np.asarray(base, dtype=float)
    n = np.asarray(new, dtype=float)
    per = 100.0 * (b - n) / b
    mc = mean_ci(per, level)
    return PairedReduction(
        pct=float(100.0 * (b.mean() - n.mean()) / b.mean()),
        per_trial_pct=tuple(float(x) for x in per),
        per_trial_mean_pct=mc["mean"],
        per_trial_ci95_pct=mc["ci"],
        wins=int(np.sum(n < b)),
        trials=int(b.size),
    )

"""Per-trial error statistics (streaming), aggregates across trials, paired comparisons.

SPEC section 7. For |e_y|: max, min, mean, std (population, ddof = 0), RMSE; for
|e_theta|: mean, std, max. min <= mean <= RMSE <= max always holds for absolute errors
(mean <= RMSE by Cauchy-Schwarz); the accumulator returns exactly these quantities.
Across trials: mean, sample sd (ddof = 1) and the 95 % Student-t confidence interval of
the per-trial means.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

# The per-trial statistics live in orchardnav.metrics (a leaf the simulator can import
# without importing evaluation); re-exported here.
from orchardnav.metrics import AbsErrorAccumulator, abs_error_stats

Array = NDArray[np.float64]

__all__ = ["AbsErrorAccumulator", "abs_error_stats", "aggregate", "mean_ci", "paired_reduction"]


def mean_ci(values: Array, level: float = 0.95) -> dict[str, Any]:
    """Mean, sample sd and the Student-t confidence interval of the mean of ``values``."""
    from scipy import stats

    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    n = v.size
    if n == 0:
        nan = float("nan")
        return dict(mean=nan, std=nan, ci=[nan, nan], n=0)
    m = float(v.mean())
    if n == 1:
        return dict(mean=m, std=0.0, ci=[m, m], n=1)
    sd = float(v.std(ddof=1))
    half = float(stats.t.ppf(0.5 + level / 2, n - 1) * sd / np.sqrt(n))
    return dict(mean=m, std=sd, ci=[m - half, m + half], n=n)


def aggregate(trials: list[dict[str, Any]]) -> dict[str, Any]:
    """Across-trial aggregate of per-trial ``lateral`` and ``heading`` statistics.

    ``lateral.mean`` is the mean of the per-trial mean |e_y| (sd and 95 % CI of those
    means), ``lateral.rmse`` the mean per-trial RMSE, ``lateral.max_mean`` the mean of
    the per-trial maxima; ``lateral.rmse_range`` the smallest and largest trial RMSE.
    """
    out: dict[str, Any] = {}
    for key in ("lateral", "heading", "lateral_measured", "heading_measured"):
        if key not in trials[0]:
            continue
        means = np.array([t[key]["mean"] for t in trials])
        mc = mean_ci(means)
        agg: dict[str, Any] = dict(mean=mc["mean"], std=mc["std"], mean_ci95=mc["ci"])
        stds = np.array([t[key]["std"] for t in trials])
        agg["std_within_mean"] = float(np.nanmean(stds))
        maxs = np.array([t[key]["max"] for t in trials])
        agg["max_mean"] = float(np.nanmean(maxs))
        agg["max_max"] = float(np.nanmax(maxs))
        if "rmse" in trials[0][key]:
            rmses = np.array([t[key]["rmse"] for t in trials])
            rc = mean_ci(rmses)
            agg["rmse"] = rc["mean"]
            agg["rmse_std"] = rc["std"]
            agg["rmse_ci95"] = rc["ci"]
            agg["rmse_range"] = [float(np.nanmin(rmses)), float(np.nanmax(rmses))]
        if "min" in trials[0][key]:
            agg["min_mean"] = float(np.nanmean([t[key]["min"] for t in trials]))
        out[key] = agg
    return out


def paired_reduction(base: Array, new: Array, level: float = 0.95) -> dict[str, Any]:
    """Paired RMSE reduction (base - new) / base, per trial and aggregated.

    ``pct`` is the reduction of the mean RMSE, 100 (mean(base) - mean(new)) / mean(base);
    ``per_trial_pct`` and its mean with a Student-t CI; ``wins`` how many trials improved.
    """
    b = np.asarray(base, dtype=float)
    n = np.asarray(new, dtype=float)
    per = 100.0 * (b - n) / b
    mc = mean_ci(per, level)
    return dict(
        pct=float(100.0 * (b.mean() - n.mean()) / b.mean()),
        per_trial_pct=[float(x) for x in per],
        per_trial_mean_pct=mc["mean"],
        per_trial_ci95_pct=mc["ci"],
        wins=int(np.sum(n < b)),
        trials=int(b.size),
    )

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

Array = NDArray[np.float64]


class AbsErrorAccumulator:
    """Streaming statistics of |e| (and the signed mean of e) for B trials at once."""

    def __init__(self, batch: int):
        self.n = np.zeros(batch)
        self.s1 = np.zeros(batch)  # sum |e|
        self.s2 = np.zeros(batch)  # sum e^2
        self.ss = np.zeros(batch)  # sum e (signed)
        self.mx = np.full(batch, -np.inf)
        self.mn = np.full(batch, np.inf)

    def add(self, e: Array, mask: Array) -> None:
        """Add samples e (B,) where mask (B,) is True and e is finite."""
        m = mask & np.isfinite(e)
        a = np.where(m, np.abs(e), 0.0)
        self.n += m
        self.s1 += a
        self.s2 += a * a
        self.ss += np.where(m, e, 0.0)
        self.mx = np.where(m, np.maximum(self.mx, a), self.mx)
        self.mn = np.where(m, np.minimum(self.mn, a), self.mn)

    def result(self, b: int) -> dict[str, float]:
        """Statistics of trial b: max, min, mean, std, rmse, signed_mean, n."""
        return _finalize(self.n[b], self.s1[b], self.s2[b], self.ss[b], self.mx[b], self.mn[b])


def _finalize(n: float, s1: float, s2: float, ss: float, mx: float, mn: float) -> dict[str, float]:
    if n == 0:
        nan = float("nan")
        return dict(max=nan, min=nan, mean=nan, std=nan, rmse=nan, signed_mean=nan, n=0)
    # clamps only absorb floating-point rounding: min <= mean <= rmse <= max holds exactly
    mean = float(np.clip(s1 / n, mn, mx))
    rmse = float(np.clip(np.sqrt(s2 / n), mean, mx))
    std = float(np.sqrt(max(s2 / n - mean * mean, 0.0)))
    return dict(
        max=float(mx),
        min=float(mn),
        mean=mean,
        std=std,
        rmse=rmse,
        signed_mean=float(ss / n),
        n=int(n),
    )


def abs_error_stats(e: Array) -> dict[str, float]:
    """Statistics of |e| for one array of samples (non-finite samples ignored)."""
    e = np.asarray(e, dtype=float).ravel()
    e = e[np.isfinite(e)]
    a = np.abs(e)
    if a.size == 0:
        return _finalize(0, 0, 0, 0, 0, 0)
    return _finalize(a.size, a.sum(), np.sum(a * a), e.sum(), a.max(), a.min())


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

"""Error statistics of one trial (streaming over B trials at once, or over one array) and
the mean with its confidence interval across trials.

specification §7. For |e|: max, min, mean, std (population, ddof = 0), RMSE and the signed
mean of e; min <= mean <= RMSE <= max always holds (mean <= RMSE by Cauchy-Schwarz). A
leaf module (numpy only): the simulator records with it (:mod:`orchardnav.sim.loop`) and
the evaluation of logs and trials reads the same numbers (:mod:`orchardnav.evaluation`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from orchardnav._types import Array


class AbsErrorAccumulator:
    """Streaming statistics of |e| (and the signed mean of e) for a batch of trials at
    once: ``shape`` B, or (K, B) for K error channels of B trials updated together."""

    def __init__(self, shape: int | tuple[int, ...]):
        #: the sums as rows of one array (6, *shape), updated in place (the simulator's
        #: compiled scoring, ``kernels.score_nb``, adds to it): n, sum |e|, sum e^2,
        #: sum e (signed), max |e|, min |e|
        self.data = np.zeros((6, *((shape,) if isinstance(shape, int) else shape)))
        self.n, self.s1, self.s2, self.ss, self.mx, self.mn = self.data
        self.mx[...] = -np.inf
        self.mn[...] = np.inf

    def add(self, e: Array, mask: Array) -> None:
        """Add samples e (of the accumulator's shape) where ``mask`` (broadcast to it) is
        True and e is finite."""
        m = mask & np.isfinite(e)
        a = np.where(m, np.abs(e), 0.0)
        self.n += m
        self.s1 += a
        self.s2 += a * a
        self.ss += np.where(m, e, 0.0)
        self.mx[...] = np.where(m, np.maximum(self.mx, a), self.mx)
        self.mn[...] = np.where(m, np.minimum(self.mn, a), self.mn)

    def result(self, b: int | tuple[int, ...]) -> dict[str, float]:
        """Statistics of trial b (of channel k: ``(k, b)``): max, min, mean, std, rmse,
        signed_mean, n."""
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
    from orchardnav.quantiles import t_ppf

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
    half = float(t_ppf(0.5 + level / 2, n - 1) * sd / np.sqrt(n))
    return dict(mean=m, std=sd, ci=[m - half, m + half], n=n)


__all__ = ["AbsErrorAccumulator", "abs_error_stats", "mean_ci"]

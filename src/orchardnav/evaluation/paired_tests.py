"""The two-sided paired t-test and Wilcoxon signed-rank test p-values of
``scipy.stats.ttest_rel(b, n).pvalue`` and ``scipy.stats.wilcoxon(b, n).pvalue``
(defaults: ``zero_method="wilcox"``, ``method="auto"``), bit for bit, without importing
``scipy.stats`` (0.7-0.9 s in every run that writes its report; docs/speed.md) where the
arithmetic is short:

- the t-test: scipy's operations in its order (mean of the differences, their second
  central moment times k / (k - 1), ``stdtr`` from ``scipy.special``);
- the signed-rank test without zeros and ties among the differences and at most 50 of
  them (scipy's exact branch): the null distribution of the positive rank sum built as
  scipy builds it, summed over the same slices.

Other inputs (a zero or tied difference, more than 50 trials, a non-finite value) are
handed to ``scipy.stats`` itself. tests/test_paired_tests.py compares both with ``==``.
"""

from __future__ import annotations

import functools

import numpy as np
from numpy.typing import ArrayLike

#: above this many differences scipy's ``method="auto"`` is the normal approximation
EXACT_MAX = 50


def ttest_rel_p(base: ArrayLike, new: ArrayLike) -> float:
    """Two-sided p-value of the paired t-test of ``base`` against ``new`` (equal sizes, at
    least two; NaN where the differences have no spread, as scipy gives)."""
    from scipy.special import stdtr

    d = np.asarray(base, dtype=float) - np.asarray(new, dtype=float)
    k = d.shape[0]
    mean = np.mean(d)
    var = np.mean((d - mean) ** 2) * (float(k) / (float(k) - 1.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.divide(mean, np.sqrt(var / k))
    return float(2 * stdtr(np.float64(k - 1), -np.abs(t)))


@functools.cache
def _signed_rank_pmf(n: int) -> np.ndarray:
    """P(positive rank sum = r), r = 0 .. n (n + 1) / 2, under the null (scipy's
    ``_get_wilcoxon_distr``: the same halving and shifting)."""
    c = np.ones(1, dtype=np.float64)
    for k in range(1, n + 1):
        prev = c
        c = np.zeros(k * (k + 1) // 2 + 1, dtype=np.float64)
        m = len(prev)
        c[:m] = prev * 0.5
        c[-m:] += prev * 0.5
    c.setflags(write=False)
    return c


def wilcoxon_p(base: ArrayLike, new: ArrayLike) -> float:
    """Two-sided p-value of the Wilcoxon signed-rank test of the differences base - new."""
    b = np.asarray(base, dtype=float)
    nw = np.asarray(new, dtype=float)
    d = b - nw
    a = np.abs(d)
    n = d.shape[0]
    if n > EXACT_MAX or not np.all(np.isfinite(d)) or np.any(d == 0) or np.unique(a).size < n:
        from scipy import stats

        return float(stats.wilcoxon(b, nw).pvalue)
    ranks = np.empty(n, dtype=np.float64)
    ranks[np.argsort(a, kind="stable")] = np.arange(1, n + 1, dtype=np.float64)
    r_plus = float(np.sum((d > 0).astype(np.float64) * ranks))
    pmf = _signed_rank_pmf(n)
    mean = n * (n + 1) / 4
    k_sf, k_cdf = int(np.floor(r_plus)), int(np.ceil(r_plus))
    sf = pmf[k_sf:].sum() if k_sf <= mean else 1 - pmf[:k_sf].sum()
    cdf = pmf[: k_cdf + 1].sum() if k_cdf <= mean else 1 - pmf[k_cdf + 1 :].sum()
    return float(np.clip(2 * np.minimum(sf, cdf), 0, 1))


__all__ = ["EXACT_MAX", "ttest_rel_p", "wilcoxon_p"]

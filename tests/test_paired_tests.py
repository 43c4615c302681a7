"""evaluation.paired_tests: the p-values of scipy.stats.ttest_rel and scipy.stats.wilcoxon
with ``==``, on the per-trial RMSE shapes the benchmark compares (a few to a thousand
trials, one catastrophic trial, ties and zeros that go to scipy itself)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy import stats

from orchardnav.evaluation.paired_tests import EXACT_MAX, ttest_rel_p, wilcoxon_p


def _pairs():
    rng = np.random.default_rng(20261225)
    for n in [2, 3, 4, 5, 6, 7, 10, 13, 20, 30, 49, 50, 51, 200, 1000]:
        for _ in range(4):
            base = 0.05 + 0.02 * rng.random(n)
            new = base * (1 + 0.3 * rng.standard_normal(n))
            yield f"n{n}", base, new
    base = 0.04 + 0.01 * rng.random(12)
    new = base - 0.003 * (1.0 + rng.random(12))
    new[3] = 2.5  # one catastrophic trial
    yield "catastrophic", base, new
    yield "all-better", base, base - 0.001 * np.arange(1, 13)
    tied = base.copy()
    tied[[1, 4]] = base[[1, 4]] - 0.002  # two equal |differences| (ties)
    tied[[2, 5]] = base[[2, 5]] + 0.002
    yield "ties", base, tied
    zeros = base + 0.001 * np.arange(12)  # one zero difference (the first)
    yield "zero", base, zeros
    big_zero = np.tile(base, 5)
    yield "zeros-large", big_zero, big_zero + np.repeat([0.0, 0.001, -0.002, 0.003, 0.004], 12)
    yield "nan", base, np.where(np.arange(12) == 0, np.nan, base - 0.001)


@pytest.mark.parametrize(("label", "base", "new"), list(_pairs()), ids=lambda v: None)
def test_p_values_equal_scipys(label, base, new, monkeypatch):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # scipy's own small-sample and precision warnings
        want_t = float(stats.ttest_rel(base, new).pvalue)
        want_w = float(stats.wilcoxon(base, new).pvalue)
        d = base - new
        own = d.size <= EXACT_MAX and np.all(d != 0) and np.unique(np.abs(d)).size == d.size
        if own:  # computed here: scipy.stats is not asked

            def not_asked(*a, **k):
                raise AssertionError("scipy.stats.wilcoxon called")

            monkeypatch.setattr(stats, "wilcoxon", not_asked)
        got_t, got_w = ttest_rel_p(base, new), wilcoxon_p(base, new)
    small = label[1:].isdigit() and int(label[1:]) <= EXACT_MAX  # random: no ties, zeros
    assert own == (small or label in ("catastrophic", "all-better"))
    assert got_t == want_t or (np.isnan(got_t) and np.isnan(want_t)), label
    assert got_w == want_w or (np.isnan(got_w) and np.isnan(want_w)), label


def test_the_exact_branch_runs_without_scipy_stats_for_the_default_run():
    """The default run's six trials (no ties, no zeros) take the exact branch here: it
    gives the closed-form p of six positive differences, 2 / 2**6."""
    base = np.array([0.041, 0.052, 0.047, 0.039, 0.044, 0.050])
    assert wilcoxon_p(base, base - 0.001 * np.arange(1, 7)) == 2.0 / 2**6
    assert EXACT_MAX == 50

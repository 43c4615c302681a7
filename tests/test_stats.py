"""Trial statistics: closed forms and invariants."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import stats as sps

from orchardnav.evaluation.stats import (
    AbsErrorAccumulator,
    abs_error_stats,
    aggregate,
    mean_ci,
    paired_reduction,
)


def test_closed_form_values():
    r = abs_error_stats(np.array([3.0, -4.0]))
    assert r["max"] == 4 and r["min"] == 3 and r["mean"] == 3.5
    assert r["rmse"] == pytest.approx(np.sqrt(12.5))
    assert r["std"] == pytest.approx(0.5)
    assert r["signed_mean"] == pytest.approx(-0.5)


def test_streaming_equals_batch():
    rng = np.random.default_rng(0)
    e = rng.normal(0, 0.05, (500, 3))
    acc = AbsErrorAccumulator(3)
    for row in e:
        acc.add(row, np.ones(3, bool))
    for b in range(3):
        ref = abs_error_stats(e[:, b])
        got = acc.result(b)
        for k in ("max", "min", "mean", "std", "rmse"):
            assert got[k] == pytest.approx(ref[k], rel=1e-12)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(-1e3, 1e3, allow_nan=False), min_size=1, max_size=50))
def test_min_mean_rmse_max_ordering_always_holds(vals):
    r = abs_error_stats(np.array(vals))
    assert r["min"] <= r["mean"] <= r["rmse"] <= r["max"]


def test_ci_matches_student_t():
    v = np.array([0.012, 0.016, 0.011, 0.019, 0.014, 0.015])
    r = mean_ci(v)
    lo, hi = sps.t.interval(0.95, len(v) - 1, loc=v.mean(), scale=sps.sem(v))
    assert r["ci"][0] == pytest.approx(lo) and r["ci"][1] == pytest.approx(hi)
    assert r["std"] == pytest.approx(v.std(ddof=1))


def test_paired_reduction():
    r = paired_reduction(np.array([0.04, 0.02]), np.array([0.02, 0.015]))
    assert r["pct"] == pytest.approx(100 * (0.03 - 0.0175) / 0.03)
    assert r["per_trial_pct"] == pytest.approx([50.0, 25.0])
    assert r["wins"] == 2


def test_aggregate_keys_and_values():
    trials = [
        {
            "lateral": abs_error_stats(np.array([0.01, 0.03])),
            "heading": abs_error_stats(np.array([0.001])),
        },
        {
            "lateral": abs_error_stats(np.array([0.02, 0.02])),
            "heading": abs_error_stats(np.array([0.003])),
        },
    ]
    a = aggregate(trials)
    assert a["lateral"]["mean"] == pytest.approx(0.02)
    assert a["lateral"]["max_mean"] == pytest.approx(0.025)
    assert a["lateral"]["rmse"] == pytest.approx((np.sqrt(0.0005) + 0.02) / 2)
    assert a["heading"]["mean"] == pytest.approx(0.002)
    assert len(a["lateral"]["mean_ci95"]) == 2

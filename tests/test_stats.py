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
from orchardnav.results import (
    ErrorStats,
    GnssCounts,
    HeadingStats,
    RejectedCounts,
    SafetyCounts,
    TrialResult,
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


def test_channels_accumulate_like_separate_accumulators():
    """A (K, B) accumulator (the simulator's four error channels in one update) gives each
    channel's statistics exactly as its own (B,) accumulator, masks and NaN included."""
    rng = np.random.default_rng(1)
    k, b = 4, 5
    both = AbsErrorAccumulator((k, b))
    alone = [AbsErrorAccumulator(b) for _ in range(k)]
    for _ in range(300):
        e = rng.normal(0, 0.1, (k, b))
        e[rng.random((k, b)) < 0.1] = np.nan
        mask = rng.random((k, b)) < 0.8
        both.add(e, mask)
        for j in range(k):
            alone[j].add(e[j], mask[j])
    for j in range(k):
        for i in range(b):
            assert both.result((j, i)) == alone[j].result(i)
    assert both.result((0, 0))["n"] < 300  # masked and NaN samples were left out


@settings(max_examples=300, deadline=None, derandomize=True, database=None)  # reproducible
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
    assert r.pct == pytest.approx(100 * (0.03 - 0.0175) / 0.03)
    assert r.per_trial_pct == pytest.approx([50.0, 25.0])
    assert r.wins == 2 and r.trials == 2


def _trial(seed, e_lat, e_head):
    lat = ErrorStats.from_dict(abs_error_stats(np.array(e_lat)))
    head = HeadingStats.of(abs_error_stats(np.array(e_head)))
    return TrialResult(
        seed=seed, lateral=lat, heading=head, lateral_measured=lat, heading_measured=head,
        finished=True, time_s=1.0, gnss=GnssCounts(1, {"rtk_fixed": 1}),
        safety=SafetyCounts(0, 0, 0.0, 0.0), rejected=RejectedCounts(1, 2, 3, 4),
    )  # fmt: skip


def test_aggregate_keys_and_values():
    trials = [_trial(0, [0.01, 0.03], [0.001]), _trial(1, [0.02, 0.02], [0.003])]
    a = aggregate(trials)
    assert a.lateral.mean == pytest.approx(0.02)
    assert a.lateral.max_mean == pytest.approx(0.025)
    assert a.lateral.rmse == pytest.approx((np.sqrt(0.0005) + 0.02) / 2)
    assert a.heading.mean == pytest.approx(0.002)
    assert len(a.lateral.mean_ci95) == 2
    # headings carry no RMSE or minimum; the dict form leaves them out
    assert a.heading.rmse is None and "rmse" not in a.to_dict()["heading"]
    assert list(a.to_dict()["lateral"])[:3] == ["mean", "std", "mean_ci95"]
    assert trials[0].rejected.total == 6

"""Filter consistency (NEES/NIS against chi-square bounds) on synthetic and simulated data."""

import dataclasses

import numpy as np
import pytest
from scipy.stats import chi2

from orchardnav.evaluation import consistency as cs


def _spd(rng, k):
    """k random 2x2 SPD covariances as (cxx, cxy, cyy)."""
    a = rng.uniform(0.01, 0.3, size=(k, 2))
    rho = rng.uniform(-0.8, 0.8, size=k)
    return a[:, 0] ** 2, rho * a[:, 0] * a[:, 1], a[:, 1] ** 2


def _draw(rng, cxx, cxy, cyy, scale=1.0):
    k = cxx.size
    P = np.stack([np.stack([cxx, cxy], -1), np.stack([cxy, cyy], -1)], -2)
    L = np.linalg.cholesky(P)
    return scale * np.einsum("kij,kj->ki", L, rng.standard_normal((k, 2)))


def test_chi2_bounds_match_scipy():
    lo, hi = cs.chi2_bounds(2, 1)
    assert lo == pytest.approx(chi2.ppf(0.025, 2)) and hi == pytest.approx(chi2.ppf(0.975, 2))
    lo, hi = cs.chi2_bounds(3, 50)
    assert lo == pytest.approx(chi2.ppf(0.025, 150) / 50)
    assert lo < 3 < hi and hi - lo < 1.5


def test_consistent_synthetic_position_nees_is_inside_the_bounds():
    rng = np.random.default_rng(1)
    cxx, cxy, cyy = _spd(rng, 4000)
    e = _draw(rng, cxx, cxy, cyy)
    nees = cs.position_nees(e, cxx, cxy, cyy)
    t = cs.average_test(nees, 2)
    assert t["inside"] and t["verdict"] == "consistent"
    assert t["ratio"] == pytest.approx(1.0, abs=0.06)


@pytest.mark.parametrize(("scale", "verdict"), [(2.0, "optimistic"), (0.5, "pessimistic")])
def test_inconsistent_synthetic_nees_is_flagged(scale, verdict):
    rng = np.random.default_rng(2)
    cxx, cxy, cyy = _spd(rng, 2000)
    e = _draw(rng, cxx, cxy, cyy, scale=scale)
    t = cs.average_test(cs.position_nees(e, cxx, cxy, cyy), 2)
    assert not t["inside"] and t["verdict"] == verdict
    assert t["ratio"] == pytest.approx(scale**2, rel=0.1)


def test_heading_nees_wraps_the_error():
    err = np.array([np.pi - 0.01 - (-np.pi + 0.01)])  # true difference is -0.02 rad
    v = cs.heading_nees(err, np.array([0.02**2]))
    assert v[0] == pytest.approx(1.0, rel=1e-6)


def test_non_positive_covariance_gives_nan_not_a_number():
    v = cs.position_nees(np.array([[0.1, 0.1]]), np.array([1.0]), np.array([1.0]), np.array([1.0]))
    assert np.isnan(v[0])


def test_nis_with_mixed_dof_uses_the_summed_degrees_of_freedom():
    rng = np.random.default_rng(3)
    dof = rng.choice([1, 2, 3], size=3000)
    nis = rng.chisquare(dof)
    t = cs.average_test(nis, dof)
    assert t["inside"] and t["expected"] == pytest.approx(dof.mean())
    t_bad = cs.average_test(4.0 * nis, dof)
    assert not t_bad["inside"] and t_bad["verdict"] == "optimistic"


def test_ensemble_test_fraction_near_95_percent_for_consistent_runs():
    rng = np.random.default_rng(4)
    runs = [rng.chisquare(2, size=600) for _ in range(25)]
    e = cs.ensemble_test(runs, 2)
    assert e["n_runs"] == 25 and e["steps"] == 600
    assert 0.9 <= e["fraction_inside"] <= 0.99
    bad = cs.ensemble_test([3.0 * r for r in runs], 2)
    assert bad["fraction_inside"] < 0.2 and bad["fraction_above"] > 0.8


def _fake_series(rng, k, scale):
    cxx, cxy, cyy = _spd(rng, k)
    e = _draw(rng, cxx, cxy, cyy, scale)
    var_th = np.full(k, 0.01**2)
    th = rng.uniform(-np.pi, np.pi, k)
    data = dict(
        active=np.ones(k),
        x=np.zeros(k),
        y=np.zeros(k),
        x_est=e[:, 0],
        y_est=e[:, 1],
        theta=th,
        theta_est=th + scale * 0.01 * rng.standard_normal(k),
        cov_xx=cxx,
        cov_xy=cxy,
        cov_yy=cyy,
        cov_thth=var_th,
        nis=rng.chisquare(3, k) * scale**2,
        nis_dof=np.full(k, 3.0),
    )

    @dataclasses.dataclass
    class S:
        trial: int
        data: dict

    return S(0, data)


def test_consistency_of_series_reports_both_blocks_and_nis():
    rng = np.random.default_rng(5)
    good = cs.consistency([_fake_series(rng, 1500, 1.0) for _ in range(3)])
    assert good["position_nees"]["inside"] and good["heading_nees"]["inside"]
    assert good["nis"]["inside"] and len(good["per_trial"]) == 3
    bad = cs.consistency([_fake_series(rng, 1500, 3.0) for _ in range(3)])
    for k in ("position_nees", "heading_nees", "nis"):
        assert bad[k]["verdict"] == "optimistic"


def test_consistency_of_a_closed_loop_run_is_finite():
    from orchardnav.sim.loop import run_closed_loop
    from orchardnav.sim.methods import get_methods
    from orchardnav.sim.scenario import load_scenario

    sc = load_scenario("straight")
    sc = dataclasses.replace(sc, sim=dataclasses.replace(sc.sim, duration=12.0))
    res = run_closed_loop(sc, get_methods(["proposed"]), [0, 1], record={0, 1})
    c = cs.consistency([res.runs["proposed"].series[i] for i in (0, 1)])
    for k in ("position_nees", "heading_nees", "nis"):
        assert np.isfinite(c[k]["ratio"]) and c[k]["ratio"] > 0 and c[k]["k"] > 50
    assert c["position_nees"]["ensemble"]["n_runs"] == 2

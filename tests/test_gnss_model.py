"""Statistics of the simulated GNSS-RTK receiver."""

import numpy as np
import pytest

from orchardnav.sensors import gnss as gn
from orchardnav.sensors.fix import FixType


def _run(params, density, n_epochs, n=2000, seed=0):
    rng = np.random.default_rng(seed)
    st = gn.init_state(params, rng.standard_normal((n, gn.N_INITIAL)))
    pose = np.zeros((n, 3))
    out = []
    for k in range(n_epochs):
        st, b = gn.gnss_epoch(
            st,
            pose,
            np.full(n, density),
            k * 0.1,
            rng.standard_normal((n, gn.N_NORMAL)),
            rng.random((n, gn.N_UNIFORM)),
            params,
        )
        out.append(b)
    return out


def test_fixed_sigma_within_ten_percent_of_setting():
    p = gn.GnssParams(
        multipath_prob=(0.0, 0.0), fixed_to_float=(0.0, 0.0), fixed_to_none=(0.0, 0.0), min_rate=0.0
    )
    out = _run(p, 0.0, 20)
    z = np.concatenate([b.z for b in out])
    fix = np.concatenate([b.fix for b in out])
    assert np.all(fix == FixType.RTK_FIXED)
    assert np.std(z[:, 0]) == pytest.approx(p.sigma_fixed, rel=0.1)
    assert np.std(z[:, 1]) == pytest.approx(p.sigma_fixed, rel=0.1)
    assert np.nanstd(z[:, 2]) == pytest.approx(p.sigma_heading_fixed, rel=0.1)
    h = np.concatenate([b.h_acc for b in out])
    assert np.median(h) == pytest.approx(p.sigma_fixed, rel=0.05)


def test_canopy_degrades_the_fix():
    p = gn.GnssParams()
    open_sky = _run(p, 0.0, 300, n=300, seed=1)
    canopy = _run(p, 0.7, 300, n=300, seed=1)
    frac_fixed = lambda out: np.mean([np.mean(b.fix == FixType.RTK_FIXED) for b in out])  # noqa: E731
    assert frac_fixed(open_sky) > 0.95
    assert frac_fixed(canopy) < frac_fixed(open_sky) - 0.2


def test_float_carries_a_slowly_varying_bias():
    p = gn.GnssParams(
        start_fix="rtk_float",
        float_to_fixed=(0.0, 0.0),
        float_to_dgps=(0.0, 0.0),
        float_to_none=(0.0, 0.0),
        min_rate=0.0,
        multipath_prob=(0.0, 0.0),
    )
    out = _run(p, 0.0, 50, n=3000, seed=2)
    z = np.stack([b.z[:, 0] for b in out])  # (epochs, n)
    assert np.std(z) == pytest.approx(np.hypot(p.sigma_float, p.float_bias_sigma), rel=0.1)
    # neighbouring epochs are strongly correlated through the bias
    r = np.corrcoef(z[10], z[11])[0, 1]
    assert r > 0.8


def test_forced_outage_window_gives_no_fix_and_no_heading():
    p = gn.GnssParams(outages=(gn.Outage(start=1.0, end=2.0),))
    out = _run(p, 0.0, 40, n=10)
    for k, b in enumerate(out):
        t = k * 0.1
        if 1.0 <= t <= 2.0:
            assert np.all(b.fix == FixType.NONE) and np.all(np.isnan(b.z))
    assert np.all(out[0].fix == FixType.RTK_FIXED)


def test_fix_chain_stationary_fraction_matches_the_rates():
    p = gn.GnssParams(
        fixed_to_none=(0.0, 0.0), float_to_dgps=(0.0, 0.0), float_to_none=(0.0, 0.0), min_rate=0.0
    )
    c = 0.3
    lam = p.fixed_to_float[0] + p.fixed_to_float[1] * c
    mu = p.float_to_fixed[0] + p.float_to_fixed[1] * c
    rng = np.random.default_rng(4)
    fix = np.full(20000, FixType.RTK_FIXED.value)
    for _ in range(600):
        fix = gn.step_fix_chain(fix, rng.random(fix.size), np.full(fix.size, c), 0.1, p)
    assert np.mean(fix == FixType.RTK_FLOAT) == pytest.approx(lam / (lam + mu), abs=0.02)

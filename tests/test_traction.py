"""Traction control (control/traction.py): the limiter's closed forms, the method option
(on for ``proposed+slip`` only) and a closed loop where a track spins without it."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from orchardnav.control import traction as tc
from orchardnav.control.offset_free import OffsetFreeStanleyGains
from orchardnav.navigation.config import apply_config
from orchardnav.navigation.methods import METHODS, REFERENCE

G = OffsetFreeStanleyGains(
    k_e=5.0, k_theta=2.5, traction=True, slip_on=0.2, slip_full=0.5, traction_min_factor=0.3
)


def test_slip_factor_is_the_piecewise_linear_closed_form() -> None:
    i = np.array([0.0, 0.2, 0.35, 0.5, 0.9, -0.35])
    slip = np.column_stack([i, np.zeros_like(i), np.zeros_like(i)])
    want = 1.0 - 0.7 * np.clip((np.abs(i) - 0.2) / 0.3, 0.0, 1.0)
    np.testing.assert_allclose(tc.slip_factor(slip, G), want, rtol=0, atol=1e-15)
    np.testing.assert_allclose(tc.slip_factor(slip, G)[2], 0.65, atol=1e-15)
    # the larger track counts; the apparent slip counts when it is larger
    both = np.array([[0.1, 0.35, 0.0]])
    assert tc.slip_factor(both, G)[0] == pytest.approx(0.65)
    assert tc.slip_factor(np.array([[0.0, 0.0, 0.0]]), G, np.array([0.5]))[0] == pytest.approx(0.3)
    assert tc.slip_factor(None, G, np.array([0.0]))[0] == 1.0


def test_ramp_limits_increases_only() -> None:
    v = np.array([1.0, 1.0, 0.2, 0.0])
    prev = np.array([0.0, 0.5, 0.8, 0.8])
    out = tc.ramp_speed(v, prev, 0.1, 0.3)
    np.testing.assert_allclose(out, [0.03, 0.53, 0.2, 0.0], atol=1e-15)
    # from standstill to v takes v / a_max: 1 m/s at 0.3 m/s^2 in ceil(1 / 0.03) steps
    x, k = 0.0, 0
    while x < 1.0:
        x, k = float(tc.ramp_speed(np.array([1.0]), np.array([x]), 0.1, 0.3)[0]), k + 1
    assert k == int(np.ceil(1.0 / 0.03 - 1e-9))


def test_yaw_limit_cap_and_apparent_slip() -> None:
    w = np.array([0.8, -0.8, 0.1])
    np.testing.assert_allclose(tc.limit_yaw(w, np.array([0.5, 0.5, 0.5]), 0.8), [0.4, -0.4, 0.1])
    slip = np.array([[0.9, -0.6, 0.1]])
    np.testing.assert_allclose(tc.cap_compensation(slip, G), [[0.25, -0.25, 0.1]])
    assert slip[0, 0] == 0.9  # not modified in place
    # B |w_cmd - w_hat| / max(v, V_MIN): 0.9 * 0.3 / 0.6, and the floor at low speed
    np.testing.assert_allclose(
        tc.apparent_slip(np.array([0.2, 0.2]), np.array([-0.1, -0.1]), np.array([0.6, 0.05]), 0.9),
        [0.45, 0.9 * 0.3 / tc.V_MIN],
    )
    # the low pass: one step of exp(-dt / tau)
    out = tc.yaw_rate_lowpass(np.array([0.0]), np.array([1.0]), 0.1, 0.5)
    assert out[0] == pytest.approx(1.0 - np.exp(-0.2))


def test_traction_is_on_for_proposed_slip_only_and_its_tunables_apply() -> None:
    assert METHODS["proposed+slip"].gains.traction
    assert not any(
        getattr(m.gains, "traction", False)
        for n, m in METHODS.items()
        if n not in ("proposed+slip", "proposed+imu")  # proposed+imu: proposed+slip + a gyro
    )
    ref = REFERENCE["proposed+slip"]
    tun = {t.path: t for t in ref.tunable}
    for key in ("slip_on", "traction_min_factor", "max_accel", "stop_sigma3", "slow_sigma3"):
        t = tun[f"gains.{key}"]
        m = apply_config(ref, {"gains": {key: t.high}})
        assert getattr(m.gains, key) == t.high


def test_traction_control_lowers_the_peak_slip_in_the_closed_loop() -> None:
    """vineyard, tuning seed 100000, the first 60 s: without traction control a track
    spins at 36.7 s (true slip 0.95, max |e_y| 0.24 m at 39.7 s); with it the peak true
    slip stays below 0.1 and the maximum error is lower (over the whole route: 0.085 and
    0.043 m, measured)."""
    from orchardnav.sim.loop import run_closed_loop
    from orchardnav.sim.scenario import load_scenario

    base = REFERENCE["proposed+slip"]  # the measured values are for its reference gains
    on = replace(base, name="on")
    off = replace(apply_config(base, {"gains": {"traction": False}}), name="off")
    sc = load_scenario("vineyard")
    sc = replace(sc, sim=replace(sc.sim, duration=60.0))
    res = run_closed_loop(sc, [on, off], [100000], record={0})
    peak, worst = {}, {}
    for name in ("on", "off"):
        d = res.runs[name].series[0].data
        act = d["active"] > 0
        peak[name] = float(np.max(np.maximum(np.abs(d["slip_left"]), np.abs(d["slip_right"]))[act]))
        worst[name] = res.runs[name].trials[0].lateral.max
    assert peak["off"] > 0.5 and peak["on"] < 0.2
    assert worst["on"] < worst["off"]


def test_method_level_integrity_thresholds_override_the_scenario_and_are_capped() -> None:
    from orchardnav.errors import UserError
    from orchardnav.navigation.config import parse_methods_table
    from orchardnav.navigation.pipeline import NavigationPipeline
    from orchardnav.safety.integrity import IntegrityParams

    ref = REFERENCE["proposed+slip"]  # no method-level thresholds: the scenario's
    scen = IntegrityParams(slow_sigma3=0.15, stop_sigma3=0.25)
    assert NavigationPipeline(ref, None, integrity=scen).integrity == scen  # None: the scenario's
    m = apply_config(ref, {"gains": {"stop_sigma3": 0.4, "slow_sigma3": 0.3}})
    p = NavigationPipeline(m, None, integrity=scen).integrity
    assert (p.stop_sigma3, p.slow_sigma3, p.stop_lateral) == (0.4, 0.3, scen.stop_lateral)
    other = NavigationPipeline(METHODS["proposed"], None, integrity=scen).integrity
    assert other == scen
    with pytest.raises(UserError, match=r"methods\.proposed\+slip\.gains\.stop_sigma3"):
        parse_methods_table(
            {"proposed+slip": {"gains": {"stop_sigma3": 0.6}}}, "x.toml", dict(METHODS)
        )
    with pytest.raises(UserError, match="slip_full must be > slip_on"):
        parse_methods_table(
            {"proposed+slip": {"gains": {"slip_on": 0.35}}}, "x.toml", dict(METHODS)
        )


def test_sigma_speed_factor_is_continuous_between_the_thresholds() -> None:
    from orchardnav.safety import integrity as ig

    p = ig.IntegrityParams(slow_sigma3=0.15, stop_sigma3=0.25, slow_speed_factor=0.5)
    sig = np.array([0.04, 0.06, 0.07, 0.08, 0.06, 0.06])
    status = np.array([ig.GO, ig.SLOW, ig.SLOW, ig.STOP, ig.SLOW, ig.GO])
    reason = np.array([0, ig.REASON_SIGMA, ig.REASON_SIGMA, ig.REASON_SIGMA, ig.REASON_FIX_AGE, 0])
    f = ig.sigma_speed_factor(status, reason, sig, p)
    # 3 sigma 0.18 -> 1 - 0.5 * 0.3 = 0.85; 0.21 -> 0.7; STOP 0; a fix-age SLOW keeps 0.5
    np.testing.assert_allclose(f, [1.0, 0.85, 0.7, 0.0, 0.5, 1.0], atol=1e-12)

"""GNSS bias as a Gauss-Markov state (estimation/gnss_bias.py) inside the slip/bias EKF:
its discretisation, the restart at a new float/DGPS solution, the white part of the noise,
and the pull-back at the first RTK-fixed epoch after float."""

from __future__ import annotations

import numpy as np

from orchardnav.estimation import gnss_bias as gb
from orchardnav.estimation import slip_state as ss
from orchardnav.estimation.augmented import I_BIAS, SlipBiasConfig, SlipBiasEstimator
from orchardnav.estimation.gating import chi2_threshold
from orchardnav.sensors.fix import FixType
from orchardnav.sensors.measurements import GnssBatch
from orchardnav.vehicle.params import TrackedVehicleParams

FIXED, FLOAT, DGPS = int(FixType.RTK_FIXED), int(FixType.RTK_FLOAT), int(FixType.DGPS)


def test_bias_time_constants_and_stationary_variance() -> None:
    m = gb.BiasModel()
    phi, q = gb.propagate(m, np.array([FLOAT, DGPS, FIXED]), 0.1)
    np.testing.assert_allclose(phi, np.exp(-0.1 / np.array([30.0, 60.0, 30.0])))
    s = m.sigma_of(np.array([FLOAT, DGPS, FIXED]))
    np.testing.assert_allclose(phi**2 * s**2 + q, s**2)  # stationary
    assert q[2] == 0.0  # RTK fixed: no bias process
    assert list(gb.biased(np.arange(5))) == [False, True, True, True, False]


def test_white_sigma_takes_the_modelled_bias_out_of_the_reported_accuracy() -> None:
    m = gb.BiasModel()
    rep = np.array([0.5, 0.16, 0.02, np.nan])
    fix = np.array([DGPS, FLOAT, FIXED, FLOAT])
    w = gb.white_sigma(m, fix, rep)
    np.testing.assert_allclose(w[0], np.sqrt(0.5**2 - 0.4**2))
    np.testing.assert_allclose(w[1], np.sqrt(0.16**2 - 0.15**2))
    assert w[2] == 0.02 and w[3] == m.white_floor[FLOAT]


def _batch(z: np.ndarray, fix: int, acc: float) -> GnssBatch:
    return GnssBatch(
        z[None].copy(), np.array([fix]), np.array([acc]), np.array([0.0035]), np.array([True])
    )


def test_a_new_float_or_dgps_solution_restarts_the_bias() -> None:
    est = SlipBiasEstimator(SlipBiasConfig(), TrackedVehicleParams())
    st = est.init(np.zeros((1, 3)))
    st = st._replace(x=st.x.copy(), P=st.P.copy())
    st.x[0, I_BIAS:] = [0.5, -0.5]
    st.P[0, 0, I_BIAS] = st.P[0, I_BIAS, 0] = 1e-4
    st2, _ = est.update(st, _batch(np.array([0.0, 0.0, 0.0]), FLOAT, 0.16))
    assert st2.regime[0] == FLOAT
    # before the update the bias was reset: prior mean 0, sigma 0.15, no correlation;
    # the update then moves it by at most the innovation (0 here)
    assert np.allclose(st2.x[0, I_BIAS:], 0.0, atol=1e-12)
    st3, _ = est.update(st2, _batch(np.array([0.0, 0.0, 0.0]), FLOAT, 0.16))
    assert np.all(st3.P[0, I_BIAS:, I_BIAS:].diagonal() < st2.P[0, I_BIAS:, I_BIAS:].diagonal())
    st4, _ = est.update(st3, _batch(np.array([0.0, 0.0, 0.0]), DGPS, 0.5))
    assert st4.regime[0] == DGPS  # float -> DGPS: a new solution, variance of DGPS
    assert st4.P[0, I_BIAS, I_BIAS] > st3.P[0, I_BIAS, I_BIAS] * 2


def _drive(est: SlipBiasEstimator, fixes: list[tuple[int, float, np.ndarray]], seed: int = 0):
    """Drive straight at 1 m/s; GNSS at 10 Hz with the given (fix, reported acc, bias)
    epochs; returns the truth and the state after each epoch."""
    veh = est.vehicle
    rng = np.random.default_rng(seed)
    proc = ss.SlipProcess(tau=1e12)
    s = np.array([[0.0, 0.0, 0.0, 0.03, 0.03, 0.0]])
    u = np.array([[6.87, 6.87]])
    st = est.init(s[:, :3])
    out = []
    for fix, acc, bias in fixes:
        for _ in range(2):  # 20 Hz prediction
            s = ss.step(s, u, 0.05, veh.sprocket_radius, veh.track_gauge, proc)
            st = est.predict(st, u, 0.05)
        white = 0.01 if fix == FIXED else 0.05
        z = s[0, :3] + np.r_[bias + rng.normal(0, white, 2), rng.normal(0, 0.0035)]
        st, cnt = est.update(st, _batch(z, fix, acc))
        out.append((s[0].copy(), st, cnt))
    return out


def test_first_fixed_epoch_after_float_pulls_the_estimate_back() -> None:
    """20 s of RTK float with a constant 0.3 m bias (east and north), then RTK fixed.
    During float a constant bias and a position offset cannot be told apart (the filter
    splits the offset by their priors: the bias takes part of it, the position follows
    the rest and its covariance grows to cover it); the first fixed epoch is accepted
    (not gated) and brings the position back to within 3 cm."""
    est = SlipBiasEstimator(SlipBiasConfig(), TrackedVehicleParams())
    b = np.array([0.3, 0.3])
    seq = [(FIXED, 0.01, np.zeros(2))] * 50 + [(FLOAT, 0.16, b)] * 200
    seq += [(FIXED, 0.01, np.zeros(2))] * 3
    out = _drive(est, seq)
    truth, st_float, _ = out[249]
    err_float = np.hypot(*(st_float.x[0, :2] - truth[:2]))
    assert err_float < 0.75 * np.hypot(*b)  # a white-noise filter follows the whole offset
    assert np.all(st_float.x[0, I_BIAS:] > 0.05)  # the bias state took its part
    truth, st_fix, cnt = out[250]
    assert not cnt.rejected_position[0]
    assert cnt.nis[0] < chi2_threshold(0.9995, 3)
    assert np.hypot(*(st_fix.x[0, :2] - truth[:2])) < 0.03
    # the covariance said how far off the float estimate could be (consistent, 3 sigma)
    var = np.trace(st_float.P[0, :2, :2])
    assert err_float**2 < 9 * var


def test_consider_update_leaves_the_slip_to_the_heading_under_float() -> None:
    """A float position (no heading) does not move the slip states by default (the
    consider update); the posterior covariance is the Joseph form of that gain (SPD,
    and the slip variance does not shrink); with ``slip_from_biased_position`` it does."""
    from dataclasses import replace

    veh = TrackedVehicleParams()
    outs = {}
    for flag in (False, True):
        est = SlipBiasEstimator(replace(SlipBiasConfig(), slip_from_biased_position=flag), veh)
        st = est.init(np.zeros((1, 3)), np.array([FLOAT]), np.array([0.16]))
        u = np.array([[6.67, 6.67]])
        for _ in range(40):  # correlate pose and slip
            st = est.predict(st, u, 0.05)
        b = GnssBatch(
            np.array([[st.x[0, 0] + 0.2, st.x[0, 1] - 0.2, np.nan]]),
            np.array([FLOAT]), np.array([0.16]), np.array([np.nan]), np.array([True]),
        )  # fmt: skip
        new, cnt = est.update(st, b)
        assert not cnt.rejected_position[0]
        assert np.all(np.linalg.eigvalsh(new.P[0]) > 0)
        outs[flag] = (st, new)
    st, new = outs[False]
    np.testing.assert_allclose(new.x[0, 3:6], st.x[0, 3:6], atol=1e-15)
    assert np.all(np.diag(new.P[0])[3:6] <= np.diag(st.P[0])[3:6] + 1e-15)
    assert np.any(np.abs(new.x[0, :2] - st.x[0, :2]) > 1e-3)  # the pose still moves
    st, new = outs[True]
    assert np.max(np.abs(new.x[0, 3:6] - st.x[0, 3:6])) > 1e-6


def test_a_standing_vehicle_under_float_keeps_its_position_covariance() -> None:
    """120 s standing still under RTK float (the bias absorbs the float offset): the pose
    noise acts on a moving vehicle only, so the lateral 3-sigma stays below the
    integrity monitor's resume threshold (0.7 x 0.25 m); without the speed scaling it
    grows to the bias's size (3-sigma 0.22 m) and a stopped vehicle never resumes."""
    from dataclasses import replace

    from orchardnav.safety.integrity import IntegrityParams

    stop = IntegrityParams().stop_sigma3
    veh = TrackedVehicleParams()
    sig = {}
    for floor in (0.02, 1.0):
        est = SlipBiasEstimator(replace(SlipBiasConfig(), q_add_floor=floor), veh)
        st = est.init(np.zeros((1, 3)))
        u = np.zeros((1, 2))
        for k in range(2400):
            st = est.predict(st, u, 0.05)
            if k % 2:
                z = np.array([0.2, 0.1, 0.0])
                st, _ = est.update(st, _batch(z, FLOAT, 0.16))
        sig[floor] = float(np.sqrt(st.P[0, 1, 1]))
    # the monitor resumes below resume_factor x stop: a standing vehicle can start again
    assert 3 * sig[0.02] < IntegrityParams().resume_factor * stop < 3 * sig[1.0]

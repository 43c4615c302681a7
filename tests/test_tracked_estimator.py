"""The tracked-vehicle estimators on synthetic data: covariance health, gating, re-acquisition."""

import numpy as np
import pytest

from orchardnav.estimation.tracked import (
    EstimatorConfig,
    PoseEstimator,
    transition_from_sojourn,
)
from orchardnav.sensors.fix import FixType
from orchardnav.sensors.measurements import GnssBatch
from orchardnav.sim.methods import BASELINE_EKF, PROPOSED_IMM
from orchardnav.vehicle import kinematics
from orchardnav.vehicle.params import TrackedVehicleParams

VEH = TrackedVehicleParams()
DT = 0.05


def _batch(z, fix, h_acc=0.01, head_acc=0.0035):
    n = z.shape[0]
    return GnssBatch(
        z, np.full(n, fix), np.full(n, h_acc), np.full(n, head_acc), np.ones(n, dtype=bool)
    )


def _drive(est, n_steps, rng, corrupt=None):
    """Straight drive at 1 m/s with fixes every other step; yields (state, truth)."""
    truth = np.zeros((1, 3))
    u = np.array([[6.7, 6.7]])
    st = est.init(truth.copy())
    for k in range(n_steps):
        truth = kinematics.step(truth, u, np.array([[0.03, 0.03, 0.0]]), DT, 0.15, 0.9)
        st = est.predict(st, u + rng.normal(0, 0.05, (1, 2)), DT)
        if k % 2 == 0:
            z = truth + rng.normal(0, [0.01, 0.01, 0.0035], (1, 3))
            fix = FixType.RTK_FIXED
            if corrupt is not None:
                z, fix = corrupt(k, z, fix)
            st, _cnt = est.update(st, _batch(z, fix))
        yield st, truth


def test_transition_from_sojourn_is_the_exact_markov_chain_over_the_interval():
    from scipy.linalg import expm

    tau = (20.0, 10.0, 5.0)
    G = np.array([[-1 / 20, 1 / 40, 1 / 40], [1 / 20, -1 / 10, 1 / 20], [0.1, 0.1, -0.2]])
    for dt in (0.02, 0.05, 1.0):
        Pi = transition_from_sojourn(tau, dt)
        np.testing.assert_allclose(Pi.sum(axis=1), 1.0, atol=1e-15)
        np.testing.assert_allclose(Pi, expm(G * dt), atol=1e-14)  # closed form
    # the chain composes: 2.5 steps of 0.02 s are one of 0.05 s, 50 of 0.02 s one of 1 s
    p2 = transition_from_sojourn(tau, 0.02)
    np.testing.assert_allclose(np.linalg.matrix_power(p2, 50), transition_from_sojourn(tau, 1.0))
    # short intervals: stay probability exp(-dt / tau) to first order
    assert transition_from_sojourn(tau, 1e-4)[0, 0] == pytest.approx(np.exp(-1e-4 / 20), abs=1e-9)


def test_mode_dynamics_do_not_depend_on_the_input_rate():
    """Predicting 1 s as 20 steps of 50 ms or 50 steps of 20 ms (encoders at 20 or 50 Hz)
    gives the same prior mode probabilities (the transition matrix follows dt)."""
    est = PoseEstimator(PROPOSED_IMM, VEH)
    x0 = np.array([[0.0, 0.0, 0.3]])
    mu0 = np.array([[0.7, 0.2, 0.1]])
    u = np.array([[6.0, 7.0]])
    out = []
    for n in (20, 50):
        st = est.init(x0)
        st = st._replace(imm=st.imm._replace(mu=mu0.copy()))
        for _ in range(n):
            st = est.predict(st, u, 1.0 / n)
        out.append(st.mu[0])
    np.testing.assert_allclose(out[0], out[1], atol=1e-12)
    expected = mu0[0] @ transition_from_sojourn(PROPOSED_IMM.sojourn_s, 1.0)
    np.testing.assert_allclose(out[0], expected, atol=1e-12)


@pytest.mark.parametrize("config", [PROPOSED_IMM, BASELINE_EKF], ids=["imm", "ekf"])
def test_long_run_keeps_covariance_spd_and_probabilities_normalised(config):
    rng = np.random.default_rng(11)
    est = PoseEstimator(config, VEH)

    def corrupt(k, z, fix):
        if k % 97 == 0:
            z = z + 3.0  # multipath jump
        if 300 <= k < 500:
            return z + 0.2, FixType.RTK_FLOAT
        if 700 <= k < 800:
            return np.full_like(z, np.nan), FixType.NONE
        if k % 53 == 0:
            z = z.copy()
            z[0, 2] = np.nan  # heading dropout
        return z, fix

    for st, _ in _drive(est, 2000, rng, corrupt):
        P = st.imm.P[0]
        np.testing.assert_allclose(P, np.swapaxes(P, -1, -2), atol=1e-15)
        assert np.all(np.linalg.eigvalsh(P) > 0)
        assert st.mu.sum() == pytest.approx(1.0, abs=1e-12)
        assert np.all(st.mu > 0)
        x, Pf = est.fused(st)
        assert np.all(np.isfinite(x)) and np.all(np.linalg.eigvalsh(Pf[0]) > 0)


def test_gate_rejects_a_multipath_jump_and_counts_it():
    est = PoseEstimator(PROPOSED_IMM, VEH)
    rng = np.random.default_rng(5)
    st = est.init(np.zeros((1, 3)))
    for _ in range(20):
        st = est.predict(st, np.zeros((1, 2)), DT)
        st, _ = est.update(st, _batch(rng.normal(0, 0.01, (1, 3)), FixType.RTK_FIXED))
    x_before = est.fused(st)[0].copy()
    st, cnt = est.update(st, _batch(np.array([[2.0, -1.5, 0.0]]), FixType.RTK_FIXED))
    assert cnt.rejected_position[0] and not cnt.rejected_heading[0]
    assert np.hypot(*(est.fused(st)[0][0, :2] - x_before[0, :2])) < 0.01


def test_persistent_offset_is_reacquired_not_rejected_forever():
    cfg = PROPOSED_IMM
    est = PoseEstimator(cfg, VEH)
    rng = np.random.default_rng(6)
    st = est.init(np.zeros((1, 3)))
    for _ in range(20):
        st = est.predict(st, np.zeros((1, 2)), DT)
        st, _ = est.update(st, _batch(rng.normal(0, 0.01, (1, 3)), FixType.RTK_FIXED))
    rejected = 0
    for _ in range(40):  # the antenna now reports a consistent 1 m offset
        st = est.predict(st, np.zeros((1, 2)), DT)
        z = np.array([[1.0, 0.0, 0.0]]) + rng.normal(0, 0.01, (1, 3))
        st, cnt = est.update(st, _batch(z, FixType.RTK_FIXED))
        rejected += int(cnt.rejected_position[0])
    assert rejected == cfg.reacquire_after
    assert est.fused(st)[0][0, 0] == pytest.approx(1.0, abs=0.03)


def test_baseline_has_no_gate_and_fixed_noise():
    est = PoseEstimator(BASELINE_EKF, VEH)
    st = est.init(np.zeros((1, 3)))
    st, cnt = est.update(st, _batch(np.array([[2.0, 0.0, 0.0]]), FixType.RTK_FLOAT, h_acc=1.0))
    assert not cnt.rejected_position[0]
    sp, _ = BASELINE_EKF.noise.sigmas(_batch(np.zeros((1, 3)), FixType.RTK_FLOAT, h_acc=1.0))
    assert sp[0] == BASELINE_EKF.noise.sigma_pos


def test_fix_aware_noise_follows_fix_type_and_reported_accuracy():
    noise = EstimatorConfig().noise
    z = np.zeros((3, 3))
    b = GnssBatch(
        z, np.array([4, 3, 2]), np.array([0.012, 0.02, 0.6]), np.full(3, 0.004), np.ones(3, bool)
    )
    sp, sh = noise.sigmas(b)
    assert sp[0] == pytest.approx(0.012)  # fixed: reported accuracy
    assert sp[1] == pytest.approx(noise.floor_pos[3])  # float: floor dominates
    assert sp[2] == pytest.approx(0.6 * noise.inflation[2])  # dgps: inflated report
    assert sh[0] == pytest.approx(0.004)


def test_outage_means_predict_only_and_covariance_grows():
    est = PoseEstimator(PROPOSED_IMM, VEH)
    st = est.init(np.zeros((1, 3)))
    u = np.array([[6.7, 6.7]])
    var = []
    for _ in range(40):
        st = est.predict(st, u, DT)
        z = np.full((1, 3), np.nan)
        st, cnt = est.update(st, _batch(z, FixType.NONE, h_acc=np.nan, head_acc=np.nan))
        var.append(est.fused(st)[1][0, 1, 1])
    assert np.all(np.diff(var) > 0)
    assert not cnt.invalid[0]  # no fix is an outage, not an invalid value


def test_nan_position_with_a_fix_is_counted_invalid():
    est = PoseEstimator(PROPOSED_IMM, VEH)
    st = est.init(np.zeros((1, 3)))
    z = np.array([[np.nan, 0.0, 0.0]])
    st, cnt = est.update(st, _batch(z, FixType.RTK_FIXED))
    assert cnt.invalid[0]
    assert np.all(np.isfinite(est.fused(st)[0]))

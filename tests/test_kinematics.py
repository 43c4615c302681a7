import numpy as np
import pytest

from orchardnav.geometry.angles import wrap_angle
from orchardnav.vehicle import kinematics as K

R, B, T = 0.15, 0.9, 0.05


def _num_jac(f, x, eps=1e-6):
    """Central differences; the heading component's difference is wrapped."""
    fx = f(x)
    J = np.zeros((fx.size, x.size))
    for i in range(x.size):
        d = np.zeros_like(x)
        d[i] = eps
        diff = f(x + d) - f(x - d)
        diff[2] = wrap_angle(diff[2])
        J[:, i] = diff / (2 * eps)
    return J


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_state_and_input_jacobians_match_numerical(seed):
    rng = np.random.default_rng(seed)
    x = np.array([rng.normal(), rng.normal(), rng.uniform(-3, 3)])
    u = rng.uniform(2, 8, 2)
    eta = np.array([rng.uniform(0, 0.2), rng.uniform(0, 0.2), rng.uniform(-0.1, 0.1)])
    A = K.jac_state(x, u, eta, T, R, B)
    G = K.jac_input(x, u, eta, T, R, B)
    An = _num_jac(lambda xx: K.step(xx, u, eta, T, R, B), x)
    np.testing.assert_allclose(A, An, atol=1e-7)
    Gn = _num_jac(lambda uu: K.step(x, uu, eta, T, R, B), u)
    np.testing.assert_allclose(G, Gn, atol=1e-7)
    # the factor T the paper's (7)-(8) omit
    v, _ = K.body_velocity(u, eta, R, B)
    assert A[0, 2] == pytest.approx(-T * v * (np.sin(x[2]) + np.cos(x[2]) * np.tan(eta[2])))


def test_straight_motion_closed_form():
    x = np.array([1.0, 2.0, 0.3])
    u = np.array([5.0, 5.0])
    eta = np.array([0.1, 0.1, 0.0])
    x1 = K.step(x, u, eta, T, R, B)
    v = R * 5.0 * 0.9
    np.testing.assert_allclose(x1, [1 + T * v * np.cos(0.3), 2 + T * v * np.sin(0.3), 0.3])


def test_turning_and_slip_angle_signs():
    x = np.zeros(3)
    x1 = K.step(x, np.array([4.0, 6.0]), np.zeros(3), T, R, B)
    assert x1[2] > 0  # right track faster: turns left (CCW)
    x2 = K.step(x, np.array([5.0, 5.0]), np.array([0, 0, 0.1]), T, R, B)
    assert x2[1] > 0  # positive slip angle drifts left


def test_integrate_equals_repeated_steps():
    rng = np.random.default_rng(7)
    n, k = 5, 6
    x = rng.normal(size=(n, 3))
    u = rng.uniform(3, 7, (n, k, 2))
    eta = rng.uniform(-0.05, 0.2, (n, k, 3))
    yaw = rng.normal(0, 0.01, n)
    out = K.integrate(x, u, eta, 0.01, R, B, yaw)
    ref = x.copy()
    for j in range(k):
        ref = K.step(ref, u[:, j], eta[:, j], 0.01, R, B)
        ref[:, 2] += 0.01 * yaw
    np.testing.assert_allclose(out[:, :2], ref[:, :2], atol=1e-12)
    np.testing.assert_allclose(np.cos(out[:, 2] - ref[:, 2]), 1.0, atol=1e-12)


def test_model_bank_process_noise_is_spd_and_matches_definition():
    # Q = G diag(sigma_u^2) G^T + diag(q_add) T for every model (the estimator's only Q)
    from orchardnav.estimation.tracked import DEFAULT_HYPOTHESES, TrackedModelBank
    from orchardnav.vehicle.params import TrackedVehicleParams

    veh = TrackedVehicleParams()
    bank = TrackedModelBank(DEFAULT_HYPOTHESES, veh)
    x = np.tile(np.array([0.0, 0.0, 0.7]), (1, bank.n_models, 1))
    u = np.array([[6.0, 6.5]])
    _, _, Q = bank.predict_all(x, u, T)
    eta = bank.eta(u)
    r, b = veh.sprocket_radius, veh.track_gauge
    for j, h in enumerate(DEFAULT_HYPOTHESES):
        G = K.jac_input(x[0, j], u[0], eta[0, j], T, r, b)
        want = G @ np.diag([h.sigma_u**2] * 2) @ G.T + np.diag(h.q_add) * T
        np.testing.assert_allclose(Q[0, j], want, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(Q[0, j], Q[0, j].T, atol=1e-15)
        assert np.all(np.linalg.eigvalsh(Q[0, j]) > 0)


def test_fused_step_and_jacobians_equal_the_separate_functions():
    rng = np.random.default_rng(9)
    x = rng.normal(size=(4, 2, 3))
    u = rng.uniform(2, 8, (4, 1, 2))
    eta = rng.uniform(-0.05, 0.2, (4, 2, 3))
    xp, A, G = K.step_with_jacobians(x, u, eta, T, R, B)
    np.testing.assert_allclose(xp, K.step(x, u, eta, T, R, B))
    np.testing.assert_allclose(A, K.jac_state(x, u, eta, T, R, B))
    np.testing.assert_allclose(G, K.jac_input(x, u, eta, T, R, B))

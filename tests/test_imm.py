"""The generic IMM core against textbook and hand computations."""

import math

import numpy as np
import pytest

from orchardnav.estimation import kalman
from orchardnav.estimation.imm import (
    IMM,
    IMMState,
    LinearMeasurement,
    MarkovRates,
    ModelList,
    combine,
    mix,
    mode_posterior,
)


class LinearModel:
    def __init__(self, F, Q, b=None):
        self.F_, self.Q_ = np.asarray(F, float), np.asarray(Q, float)
        self.b = np.zeros(self.F_.shape[0]) if b is None else np.asarray(b, float)

    def f(self, x, u, dt):
        return x @ self.F_.T + self.b

    def F(self, x, u, dt):
        return np.broadcast_to(self.F_, x.shape[:-1] + self.F_.shape)

    def Q(self, x, u, dt):
        return np.broadcast_to(self.Q_, x.shape[:-1] + self.Q_.shape)


def test_transition_matrix_orientation_is_row_i_to_column_j():
    """Pi[i, j] = P(i -> j): from certainly-model-0, the predicted mode probabilities are row 0."""
    Pi = np.array([[0.9, 0.1], [0.2, 0.8]])
    x = np.zeros((1, 2, 1))
    P = np.ones((1, 2, 1, 1))
    _, _, c = mix(IMMState(x, P, np.array([[1.0, 0.0]])), Pi)
    np.testing.assert_allclose(c, [[0.9, 0.1]])
    _, _, c = mix(IMMState(x, P, np.array([[0.0, 1.0]])), Pi)
    np.testing.assert_allclose(c, [[0.2, 0.8]])
    m = LinearModel([[1.0]], [[0.1]])
    with pytest.raises(ValueError, match="rows"):
        IMM(ModelList([m, m]), np.array([[0.9, 0.2], [0.1, 0.8]]))  # column-stochastic


def test_imm_with_identical_models_equals_a_kalman_filter():
    dt = 0.1
    F = np.array([[1, dt], [0, 1]])
    Q = np.diag([1e-3, 1e-2])
    H = np.array([[1.0, 0.0]])
    R = np.array([[0.04]])
    m = LinearModel(F, Q)
    imm = IMM(ModelList([m, m, m]), np.array([[0.8, 0.1, 0.1], [0.2, 0.7, 0.1], [0.3, 0.3, 0.4]]))
    meas = LinearMeasurement(H)
    rng = np.random.default_rng(3)
    x_kf = np.array([0.0, 1.0])
    P_kf = np.diag([1.0, 1.0])
    st = imm.init(x_kf[None], P_kf[None])
    truth = np.array([0.0, 1.0])
    for _ in range(50):
        truth = F @ truth
        z = H @ truth + rng.normal(0, 0.2, 1)
        # textbook KF
        x_kf = F @ x_kf
        P_kf = F @ P_kf @ F.T + Q
        S = H @ P_kf @ H.T + R
        Kg = P_kf @ H.T @ np.linalg.inv(S)
        x_kf = x_kf + Kg @ (z - H @ x_kf)
        P_kf = (np.eye(2) - Kg @ H) @ P_kf
        st = imm.predict(st, np.zeros((1, 1)), dt)
        st, _ = imm.update(st, z[None], R[None], meas)
        xc, Pc = combine(st)
        np.testing.assert_allclose(xc[0], x_kf, atol=1e-10)
        np.testing.assert_allclose(Pc[0], P_kf, atol=1e-10)
        np.testing.assert_allclose(st.mu.sum(), 1.0)


def test_two_model_scalar_case_matches_hand_computation():
    a = [0.0, 1.0]
    q = [0.1, 0.5]
    r = 0.2
    Pi = [[0.9, 0.1], [0.3, 0.7]]
    x = [0.0, 0.5]
    P = [1.0, 2.0]
    mu = [0.6, 0.4]
    z = 0.8
    # --- by hand
    c = [sum(Pi[i][j] * mu[i] for i in range(2)) for j in range(2)]
    w = [[Pi[i][j] * mu[i] / c[j] for j in range(2)] for i in range(2)]
    x0 = [sum(w[i][j] * x[i] for i in range(2)) for j in range(2)]
    P0 = [sum(w[i][j] * (P[i] + (x[i] - x0[j]) ** 2) for i in range(2)) for j in range(2)]
    xp = [x0[j] + a[j] for j in range(2)]
    Pp = [P0[j] + q[j] for j in range(2)]
    S = [Pp[j] + r for j in range(2)]
    L = [math.exp(-0.5 * (z - xp[j]) ** 2 / S[j]) / math.sqrt(2 * math.pi * S[j]) for j in range(2)]
    xu = [xp[j] + Pp[j] / S[j] * (z - xp[j]) for j in range(2)]
    Pu = [(1 - Pp[j] / S[j]) * Pp[j] for j in range(2)]
    mu_new = [c[j] * L[j] for j in range(2)]
    tot = sum(mu_new)
    mu_new = [m / tot for m in mu_new]
    xc = sum(mu_new[j] * xu[j] for j in range(2))
    Pc = sum(mu_new[j] * (Pu[j] + (xu[j] - xc) ** 2) for j in range(2))
    # --- the library
    models = [LinearModel([[1.0]], [[q[j]]], [a[j]]) for j in range(2)]
    imm = IMM(ModelList(models), np.array(Pi), mu_floor=0.0)
    st = IMMState(np.array(x).reshape(1, 2, 1), np.array(P).reshape(1, 2, 1, 1), np.array([mu]))
    st = imm.predict(st, np.zeros((1, 1)), 1.0)
    np.testing.assert_allclose(st.mu[0], c)
    np.testing.assert_allclose(st.x[0, :, 0], xp)
    st, _ = imm.update(st, np.array([[z]]), np.array([[[r]]]), LinearMeasurement(np.eye(1)))
    np.testing.assert_allclose(st.mu[0], mu_new, rtol=1e-12)
    np.testing.assert_allclose(st.x[0, :, 0], xu, rtol=1e-12)
    np.testing.assert_allclose(st.P[0, :, 0, 0], Pu, rtol=1e-12)
    xcl, Pcl = combine(st)
    assert xcl[0, 0] == pytest.approx(xc, rel=1e-12)
    assert Pcl[0, 0, 0] == pytest.approx(Pc, rel=1e-12)


def test_mixing_and_combination_of_angles_across_pi():
    mask = np.array([True])
    x = np.array([[[np.pi - 0.05], [-np.pi + 0.05]]])
    P = np.full((1, 2, 1, 1), 1e-4)
    st = IMMState(x, P, np.array([[0.5, 0.5]]))
    xc, Pc = combine(st, mask)
    assert abs(abs(xc[0, 0]) - np.pi) < 1e-12
    assert Pc[0, 0, 0] == pytest.approx(1e-4 + 0.05**2)
    x0, P0, _ = mix(st, np.array([[0.5, 0.5], [0.5, 0.5]]), mask)
    assert np.all(np.abs(np.abs(x0) - np.pi) < 1e-12)
    assert np.all(P0 < 0.01)


def test_mode_probabilities_never_collapse_and_sum_to_one():
    mu = mode_posterior(np.array([[0.5, 0.5, 1e-300]]), np.array([[0.0, -1e4, -1e5]]), 1e-6)
    assert np.all(mu >= 1e-6 * 0.99)
    assert mu.sum() == pytest.approx(1.0)


def test_masked_update_equals_reduced_update():
    rng = np.random.default_rng(1)
    A = rng.normal(size=(3, 3))
    P = A @ A.T + np.eye(3)
    x = rng.normal(size=3)
    z = rng.normal(size=3)
    R = np.diag([0.1, 0.2, 0.3])
    H = np.eye(3)
    mask = np.array([True, False, True])
    res = kalman.update(x, P, z - x, H, R, mask)
    Hr = H[mask]
    Rr = R[np.ix_(mask, mask)]
    S = Hr @ P @ Hr.T + Rr
    K = P @ Hr.T @ np.linalg.inv(S)
    xr = x + K @ (z[mask] - x[mask])
    Pr = (np.eye(3) - K @ Hr) @ P
    np.testing.assert_allclose(res.x, xr, atol=1e-12)
    np.testing.assert_allclose(res.P, Pr, atol=1e-12)
    assert res.dof == 2


def test_markov_rates_cache_returns_each_intervals_own_matrix():
    """The per-interval cache gives, for alternating and many distinct intervals, the same
    matrix as a fresh MarkovRates (bit for bit), and Pi(a) Pi(b) = Pi(a + b) still holds."""
    dts = [0.05, 0.05000000000000071, 0.1, 0.05, 0.0123] + [0.01 * k for k in range(1, 90)]
    cached = MarkovRates((20.0, 5.0, 8.0))
    for dt in dts + dts[::-1]:
        fresh = MarkovRates((20.0, 5.0, 8.0)).matrix(dt)
        assert np.array_equal(cached.matrix(dt), fresh)
    a, b = cached.matrix(0.05), cached.matrix(0.1)
    assert np.allclose(a @ b, MarkovRates((20.0, 5.0, 8.0)).matrix(0.15), atol=1e-14)

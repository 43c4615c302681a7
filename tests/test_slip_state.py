"""Slip as a state (estimation/slip_state.py, estimation/augmented.py): Jacobians against
central differences, the Gauss-Markov prior, and which slip components GNSS position +
heading + encoders observe (straight, turning, standing, without heading, under float)."""

from __future__ import annotations

import numpy as np
import pytest

from orchardnav.estimation import slip_state as ss
from orchardnav.estimation.augmented import N_STATE, SlipBiasConfig, SlipBiasEstimator
from orchardnav.geometry.angles import wrap_angle
from orchardnav.sensors.fix import FixType
from orchardnav.vehicle.params import TrackedVehicleParams

R_SPROCKET, GAUGE = 0.15, 0.9


def _numeric_jacobian(fun, x0: np.ndarray, eps: float = 1e-6) -> np.ndarray:
    cols = []
    for j in range(x0.size):
        d = np.zeros_like(x0)
        d[j] = eps
        hi, lo = fun(x0 + d), fun(x0 - d)
        diff = hi - lo
        diff[2] = wrap_angle(diff[2])
        cols.append(diff / (2 * eps))
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("seed", range(5))
def test_analytic_jacobians_match_central_differences(seed: int) -> None:
    rng = np.random.default_rng(seed)
    proc = ss.SlipProcess(tau=7.0)
    s0 = np.array(
        [
            rng.normal(),
            rng.normal(),
            rng.uniform(-3, 3),
            rng.uniform(-0.2, 0.4),
            rng.uniform(-0.2, 0.4),
            rng.uniform(-0.2, 0.2),
        ]
    )
    u0 = rng.uniform(-10, 10, 2)
    T = 0.05
    _, F, G = ss.step_with_jacobians(s0[None], u0[None], T, R_SPROCKET, GAUGE, proc)
    F_num = _numeric_jacobian(
        lambda s: ss.step(s[None], u0[None], T, R_SPROCKET, GAUGE, proc)[0], s0
    )
    G_num = _numeric_jacobian(
        lambda u: ss.step(s0[None], u[None], T, R_SPROCKET, GAUGE, proc)[0], u0
    )
    np.testing.assert_allclose(F[0], F_num, atol=1e-7)
    np.testing.assert_allclose(G[0], G_num, atol=1e-7)


def test_augmented_transition_jacobian_matches_central_differences() -> None:
    """The 8-state transition (pose, slip, bias) of the estimator, in a float regime."""
    est = SlipBiasEstimator(SlipBiasConfig(), TrackedVehicleParams())
    st = est.init(np.array([[1.0, 2.0, 0.7]]), np.array([FixType.RTK_FLOAT]), np.array([0.2]))
    x0 = np.array([1.0, 2.0, 0.7, 0.1, -0.05, 0.08, 0.2, -0.1])
    u = np.array([[5.0, 7.5]])

    def f(x: np.ndarray) -> np.ndarray:
        return est.transition(st._replace(x=x[None]), u, 0.05)[0][0]

    _, F, Q = est.transition(st._replace(x=x0[None]), u, 0.05)
    np.testing.assert_allclose(F[0], _numeric_jacobian(f, x0), atol=1e-7)
    assert np.all(np.linalg.eigvalsh(Q[0]) > 0)  # every state is driven (SPD Q)


def test_slip_prior_keeps_its_stationary_variance_for_any_step() -> None:
    """The Gauss-Markov discretisation: P_eta stays sigma^2 at the stationary point, and
    one step of 0.1 s equals two of 0.05 s."""
    proc = ss.SlipProcess(sigma_slip=0.1, sigma_alpha=0.05, tau=5.0)
    P = np.diag(proc.sigma**2)
    for T in (0.01, 0.05, 1.0):
        phi = np.exp(-T / proc.tau)
        np.testing.assert_allclose(phi * P * phi + ss.slip_process_noise(T, proc), P, atol=1e-15)
    phi = np.exp(-0.05 / proc.tau)
    P0 = np.diag([0.0, 0.01, 0.0])
    two = phi * (phi * P0 * phi + ss.slip_process_noise(0.05, proc)) * phi
    two = two + ss.slip_process_noise(0.05, proc)
    one = np.exp(-0.1 / proc.tau) ** 2 * P0 + ss.slip_process_noise(0.1, proc)
    np.testing.assert_allclose(two, one, atol=1e-15)


# ---------------------------------------------------------------- observability
def _observability(
    u: list[float], rows: list[int], n_steps: int = 100, T: float = 0.1, bias_rows: bool = False
) -> np.ndarray:
    """Observability matrix [H; H F_1; H F_2 F_1; ...] of the pose + slip state along the
    nominal motion with input u, measuring the state components ``rows``; with
    ``bias_rows`` the position measurement carries a constant bias (RTK float, 8 states).
    The slip prior's mean reversion is switched off (tau -> inf): what the data tell."""
    proc = ss.SlipProcess(tau=1e12)
    n = ss.N_STATE + (2 if bias_rows else 0)
    s = np.array([[0.0, 0.0, 0.3, 0.03, 0.03, 0.0]])
    uu = np.asarray([u], float)
    H = np.zeros((len(rows), n))
    H[range(len(rows)), rows] = 1.0
    if bias_rows:
        for k, c in enumerate(rows):
            if c < 2:
                H[k, ss.N_STATE + c] = 1.0
    Phi = np.eye(n)
    out = []
    for _ in range(n_steps):
        out.append(H @ Phi)
        s, F6, _ = ss.step_with_jacobians(s, uu, T, R_SPROCKET, GAUGE, proc)
        F = np.eye(n)
        F[:6, :6] = F6[0]
        Phi = F @ Phi
    return np.vstack(out)


def _rank(O: np.ndarray) -> int:
    sv = np.linalg.svd(O, compute_uv=False)
    return int(np.sum(sv > 1e-8 * sv[0]))


STILL, STRAIGHT, TURN = [0.0, 0.0], [6.67, 6.67], [5.0, 8.3]  # turn: R ~ 1.4 m at 1 m/s


@pytest.mark.parametrize("u", [STRAIGHT, TURN], ids=["straight", "turn"])
def test_all_three_slip_components_are_observable_from_position_and_heading_when_moving(
    u: list[float],
) -> None:
    assert _rank(_observability(u, [0, 1, 2])) == 6


def test_no_slip_component_is_observable_at_standstill() -> None:
    O = _observability(STILL, [0, 1, 2])
    assert _rank(O) == 3
    assert np.allclose(O[:, 3:], 0.0)  # slip columns carry no information


@pytest.mark.parametrize("u", [STRAIGHT, TURN], ids=["straight", "turn"])
def test_without_heading_only_heading_plus_slip_angle_is_observable(u: list[float]) -> None:
    """Position alone sees the course theta + alpha, not theta and alpha apart: one
    unobservable direction, (theta, alpha) = (1, -1), on a straight and in a turn alike."""
    O = _observability(u, [0, 1])
    assert _rank(O) == 5
    null = np.linalg.svd(O)[2][-1]
    expect = np.zeros(6)
    expect[2], expect[5] = 1.0, -1.0
    assert abs(abs(null @ expect) / np.linalg.norm(expect) - 1.0) < 1e-6


@pytest.mark.parametrize("u", [STRAIGHT, TURN], ids=["straight", "turn"])
def test_under_float_a_constant_bias_cannot_be_told_from_the_position(u: list[float]) -> None:
    """With the bias in the position measurement (float): 2 unobservable directions, the
    position and the bias moving together; the slip stays observable (heading + motion)."""
    O = _observability(u, [0, 1, 2], bias_rows=True)
    assert _rank(O) == 6
    _, _, Vt = np.linalg.svd(O)
    null = Vt[-2:]  # rows spanning the null space
    assert np.allclose(null[:, 2:6], 0.0, atol=1e-8)  # heading and slip: not involved
    np.testing.assert_allclose(null[:, 0:2], -null[:, 6:8], atol=1e-8)  # p + b only


def test_slip_information_grows_with_speed() -> None:
    """Slip enters as i r w: the posterior std after 10 s of RTK-fixed data falls like 1/v."""
    R = np.diag([0.01**2, 0.01**2, 0.0035**2])

    def slip_std(u: list[float]) -> np.ndarray:
        O = _observability(u, [0, 1, 2])
        W = O.T @ np.kron(np.eye(100), np.linalg.inv(R)) @ O
        W += np.diag(1.0 / np.array([1, 1, 1, 0.1, 0.1, 0.05]) ** 2)
        return np.sqrt(np.diag(np.linalg.inv(W))[3:])

    fast, slow = slip_std([6.67, 6.67]), slip_std([1.0, 1.0])
    ratio = slow / fast
    assert np.all(ratio > 4.0) and np.all(ratio < 8.0)  # speeds 1.0 and 0.15 m/s: 6.7


def test_filter_learns_a_constant_side_slip_and_track_slip() -> None:
    """The estimator, fed exact RTK-fixed poses of a vehicle with eta = (0.2, 0.1, 0.05),
    converges to that slip (the IMM's hypotheses contain none of these values)."""
    veh = TrackedVehicleParams()
    est = SlipBiasEstimator(SlipBiasConfig(), veh)
    truth_eta = np.array([0.2, 0.1, 0.05])
    proc0 = ss.SlipProcess(tau=1e12)
    rng = np.random.default_rng(3)
    s = np.array([[0.0, 0.0, 0.0, *truth_eta]])
    st = est.init(s[:, :3])
    u = np.array([[6.67, 6.9]])
    from orchardnav.sensors.measurements import GnssBatch

    for k in range(600):  # 30 s at 20 Hz, GNSS at 10 Hz
        s = ss.step(s, u, 0.05, veh.sprocket_radius, veh.track_gauge, proc0)
        st = est.predict(st, u, 0.05)
        if k % 2:
            z = s[:, :3] + rng.normal(0, [0.01, 0.01, 0.0035], (1, 3))
            b = GnssBatch(z, np.array([4]), np.array([0.01]), np.array([0.0035]), np.array([True]))
            st, _ = est.update(st, b)
    eta = est.slip(st, u)[0]
    np.testing.assert_allclose(eta, truth_eta, atol=0.01)
    assert st.x.shape == (1, N_STATE)

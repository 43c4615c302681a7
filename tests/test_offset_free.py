"""Offset-free control (control/offset_free.py): under a constant side slip the improved
Stanley holds e_y = tan(k_theta alpha) (k_s + v) / k_e; the slip-angle feed-forward and
the integral action remove it; the anti-windup keeps the integral bounded."""

from __future__ import annotations

import numpy as np
import pytest

from orchardnav.control.offset_free import OffsetFreeStanleyGains, steady_offset
from orchardnav.control.registry import ControlInput, make_memory, yaw_rate_command
from orchardnav.control.stanley import ImprovedStanleyGains
from orchardnav.control.tracks import CommandLimits, limit_yaw_rate, sprocket_speeds
from orchardnav.estimation import slip_state as ss
from orchardnav.estimation.augmented import SlipBiasConfig, SlipBiasEstimator
from orchardnav.paths.path import Path
from orchardnav.sensors.measurements import GnssBatch
from orchardnav.vehicle.params import TrackedVehicleParams

DT, V = 0.05, 1.0
GAINS = dict(k_e=5.0, k_theta=2.5, k_soft=0.5)


def _closed_loop(
    controller: str,
    gains,
    alpha: float,
    seconds: float = 60.0,
    alpha_hat: float | None = None,
    estimator: bool = False,
    y0: float = 0.0,
):
    """A straight row; the vehicle slides sideways at a constant slip angle alpha. The
    controller sees the true pose (or the slip/bias EKF's estimate, ``estimator``) and
    alpha_hat (or the EKF's slip). Returns e_y [m] per period and the memory."""
    veh, lim = TrackedVehicleParams(), CommandLimits()
    path = Path.from_waypoints(np.array([[0.0, 0.0], [100.0, 0.0]]), ds=0.05)
    proc = ss.SlipProcess(tau=1e12)
    s = np.array([[0.0, y0, 0.0, 0.0, 0.0, alpha]])
    mem = make_memory(controller, gains, 1, DT, veh, lim)
    est = SlipBiasEstimator(SlipBiasConfig(), veh) if estimator else None
    st = est.init(s[:, :3]) if est is not None else None
    rng = np.random.default_rng(0)
    w_prev = np.zeros(1)
    u = np.zeros((1, 2))
    e_y = []
    for _ in range(int(seconds / DT)):
        if est is not None:
            z = s[:, :3] + rng.normal(0, [0.01, 0.01, 0.0035], (1, 3))
            b = GnssBatch(z, np.array([4]), np.array([0.01]), np.array([0.0035]), np.array([1]))
            st, _ = est.update(st, b)
            pose, slip = est.fused(st)[0], est.slip(st, u)
        else:
            pose = s[:, :3]
            slip = None if alpha_hat is None else np.array([[0.0, 0.0, alpha_hat]])
        pr = path.project(pose[:, 0], pose[:, 1], pose[:, 2])
        v = np.full(1, V)
        inp = ControlInput(pose, pr, path, v, np.zeros(1), w_prev, DT, veh, lim, mem, slip)
        w = limit_yaw_rate(yaw_rate_command(controller, gains, inp), w_prev, DT, lim)
        w_prev = w
        u = sprocket_speeds(v, w, veh)
        s = ss.step(s, u, DT, veh.sprocket_radius, veh.track_gauge, proc)
        if est is not None:
            st = est.predict(st, u, DT)
        e_y.append(float(path.project(s[:, 0], s[:, 1], s[:, 2]).e_y[0]))
    return np.array(e_y), mem


def _formula(alpha: float) -> float:
    """tan(k_theta alpha) (k_s + v) / k_e (the atan form of steady_offset)."""
    g = ImprovedStanleyGains(**GAINS)
    return float(np.tan(g.k_theta * alpha) * (g.k_soft + V) / g.k_e)


ALPHA = 0.05  # [rad], ~3 deg: a cross slope on soft ground


def test_improved_stanley_holds_the_predicted_steady_offset() -> None:
    e, _ = _closed_loop("improved", ImprovedStanleyGains(**GAINS), ALPHA)
    ss_off = np.mean(e[-200:])
    assert abs(ss_off) == pytest.approx(_formula(ALPHA), rel=0.05)
    assert abs(ss_off) == pytest.approx(
        steady_offset(ALPHA, V, ImprovedStanleyGains(**GAINS)), rel=0.15
    )  # the small-angle form of the issue
    assert np.std(e[-200:]) < 0.02 * abs(ss_off)  # settled


def test_slip_angle_feedforward_removes_the_offset() -> None:
    g = OffsetFreeStanleyGains(**GAINS, k_i=0.0)
    e, _ = _closed_loop("improved-offset-free", g, ALPHA, alpha_hat=ALPHA)
    assert abs(np.mean(e[-200:])) < 0.05 * _formula(ALPHA)


def test_integral_action_removes_the_offset_without_a_slip_estimate() -> None:
    alpha = 0.03  # k_theta alpha = 0.075 rad < i_max: reachable by the integral
    g = OffsetFreeStanleyGains(**GAINS, slip_feedforward=False, k_i=0.3, i_max=0.1)
    e, mem = _closed_loop("improved-offset-free", g, alpha, seconds=90.0)
    assert abs(np.mean(e[-200:])) < 0.05 * _formula(alpha)
    assert abs(g.k_i * mem.integral[0]) < g.i_max


def test_anti_windup_bounds_the_integral_and_waits_for_the_band() -> None:
    """alpha beyond what i_max can cancel: the integral saturates at i_max / k_i and the
    offset left is that of the remaining slip angle; started 1 m off (outside the band),
    the first seconds do not integrate."""
    alpha = 0.08
    g = OffsetFreeStanleyGains(**GAINS, slip_feedforward=False, k_i=0.3, i_max=0.1)
    e, mem = _closed_loop("improved-offset-free", g, alpha, seconds=90.0)
    assert abs(mem.integral[0]) == pytest.approx(g.i_max / g.k_i)
    left = np.tan(g.k_theta * alpha - g.i_max) * (g.k_soft + V) / g.k_e
    assert abs(np.mean(e[-200:])) == pytest.approx(left, rel=0.1)
    _, mem1 = _closed_loop("improved-offset-free", g, 0.0, seconds=0.5, y0=1.0)
    assert mem1.integral[0] == 0.0  # |e_y| = 1 m > int_band: nothing integrated


def test_estimated_slip_in_the_loop_removes_the_offset() -> None:
    """The slip/bias EKF, fed RTK-fixed poses every period, learns alpha; the
    feed-forward of its estimate alone (no integral) takes the offset below 20 %
    (measured: 11 %; with the integral 2.8 %)."""
    g = OffsetFreeStanleyGains(**GAINS, k_i=0.0)
    e, _ = _closed_loop("improved-offset-free", g, ALPHA, estimator=True)
    assert abs(np.mean(e[-200:])) < 0.2 * _formula(ALPHA)

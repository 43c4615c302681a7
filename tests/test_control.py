"""Stanley, improved Stanley and the tracks mapping."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from orchardnav.control.stanley import (
    ImprovedStanleyGains,
    StanleyGains,
    improved_stanley,
    stanley,
)
from orchardnav.control.tracks import (
    CommandLimits,
    limit_yaw_rate,
    sprocket_speeds,
    yaw_rate_from_steer,
)
from orchardnav.vehicle.kinematics import body_velocity
from orchardnav.vehicle.params import TrackedVehicleParams

VEH = TrackedVehicleParams()


def test_stanley_steers_back_towards_the_path():
    g = StanleyGains()
    assert stanley(0.3, 0.0, 1.0, g) < 0  # left of the path: turn right
    assert stanley(-0.3, 0.0, 1.0, g) > 0
    assert stanley(0.0, 0.1, 1.0, g) == pytest.approx(-0.1)  # heading left of path: turn right


def test_improved_feedforward_alone_gives_the_yaw_rate_the_path_needs():
    g = ImprovedStanleyGains(dynamic=False)
    kappa = 1 / 7.0
    d = improved_stanley(0.0, 0.0, 1.3, kappa, g, VEH.wheelbase_eq)
    assert yaw_rate_from_steer(d, 1.3, VEH.wheelbase_eq) == pytest.approx(1.3 * kappa)


def test_dynamic_gains_lower_the_lateral_gain_when_the_estimate_is_uncertain():
    g = ImprovedStanleyGains(dynamic=True, c_kappa=0.0)
    sure = improved_stanley(0.1, 0.0, 1.0, 0.0, g, 1.0, sigma_lat=0.0)
    unsure = improved_stanley(0.1, 0.0, 1.0, 0.0, g, 1.0, sigma_lat=0.3)
    assert sure < unsure < 0
    slow = improved_stanley(0.0, 0.1, 1.0, 0.0, g, 1.0)
    fast = improved_stanley(0.0, 0.1, 2.0, 0.0, g, 1.0)
    assert fast == pytest.approx(slow / 2)  # k_theta ~ v_ref / v: same heading-loop bandwidth


def test_sprocket_mapping_inverts_body_velocity_and_compensates_slip():
    v, w = np.array([1.0]), np.array([0.3])
    u = sprocket_speeds(v, w, VEH)
    vv, ww = body_velocity(u, np.zeros((1, 3)), VEH.sprocket_radius, VEH.track_gauge)
    assert vv[0] == pytest.approx(1.0) and ww[0] == pytest.approx(0.3)
    slip = np.array([[0.1, 0.2, 0.0]])
    u2 = sprocket_speeds(v, w, VEH, slip)
    vv, ww = body_velocity(u2, slip, VEH.sprocket_radius, VEH.track_gauge)
    assert vv[0] == pytest.approx(1.0) and ww[0] == pytest.approx(0.3)


def test_yaw_rate_limits():
    lim = CommandLimits(max_yaw_rate=0.2, max_yaw_accel=1.0)
    assert limit_yaw_rate(np.array([5.0]), np.array([0.0]), 0.05, lim)[0] == pytest.approx(0.05)
    assert limit_yaw_rate(np.array([5.0]), np.array([0.19]), 0.05, lim)[0] == pytest.approx(0.2)


finite = st.floats(-1e6, 1e6, allow_nan=False)
anyf = st.floats(allow_nan=True, allow_infinity=True)


@settings(max_examples=200, deadline=None, derandomize=True, database=None)  # reproducible
@given(anyf, anyf, st.floats(-5, 5), anyf, st.floats(0, 10))
def test_controllers_never_output_nan(ey, eth, v, kappa, sig):
    d1 = stanley(ey, eth, v, StanleyGains())
    d2 = improved_stanley(ey, eth, v, kappa, ImprovedStanleyGains(), 1.0, sig)
    assert np.isfinite(d1) and np.isfinite(d2)
    lim = CommandLimits()
    w = limit_yaw_rate(
        yaw_rate_from_steer(np.clip(d2, -lim.max_steer, lim.max_steer), v, 1.0), 0.0, 0.05, lim
    )
    u = sprocket_speeds(np.asarray(v), np.asarray(w), VEH)
    assert np.all(np.isfinite(u)) and np.all(np.abs(u) <= VEH.max_sprocket_speed)


def test_dynamic_gains_keep_the_linearised_closed_loop_poles_above_v_ref():
    """s^2 + a1 s + a0 with a1 = v dδ/de_θ / L and a0 = v^2 dδ/de_y / L (small errors)."""
    g = ImprovedStanleyGains(dynamic=True, c_kappa=0.0)
    L, eps = 1.0, 1e-6

    def coeffs(v):
        d_th = -improved_stanley(0.0, eps, v, 0.0, g, L) / eps
        d_y = -improved_stanley(eps, 0.0, v, 0.0, g, L) / eps
        return v * d_th / L, v * v * d_y / L

    a1_ref, a0_ref = coeffs(1.0)
    for v in (1.5, 2.0, 3.0):
        a1, a0 = coeffs(v)
        assert a1 == pytest.approx(a1_ref, rel=1e-5) and a0 == pytest.approx(a0_ref, rel=1e-5)
    a1_slow, _ = coeffs(0.5)  # below v_ref the gains stay nominal: slower poles
    assert a1_slow < a1_ref


def test_curvature_speed_limit_keeps_a_yaw_rate_margin():
    from orchardnav.control.tracks import curvature_speed_limit
    from orchardnav.paths.routes import circle_route, straight_route

    v = curvature_speed_limit(np.array([2.0]), circle_route(2.5), np.array([1.0]), 0.8)
    assert v[0] == pytest.approx(0.7 * 0.8 * 2.5)
    assert (
        curvature_speed_limit(np.array([2.0]), straight_route(50.0), np.array([1.0]), 0.8)[0] == 2.0
    )

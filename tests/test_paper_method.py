"""The paper's method exactly (``paper``, eq. (19)-(21)) and the full-strength baseline
(Hoffmann et al.'s Stanley on a front-axle-equivalent point); docs/paper.md."""

from __future__ import annotations

import numpy as np
import pytest

from orchardnav.control.registry import ControlInput, yaw_rate_command
from orchardnav.control.stanley import (
    FrontAxleStanleyGains,
    PaperGains,
    front_axle_stanley,
    paper_law,
    pose_compensation,
)
from orchardnav.control.tracks import CommandLimits
from orchardnav.navigation.methods import METHODS
from orchardnav.navigation.pipeline import NavigationPipeline
from orchardnav.paths.routes import circle_route, straight_route
from orchardnav.vehicle.params import TrackedVehicleParams

VEH = TrackedVehicleParams()
L = VEH.wheelbase_eq


def test_paper_law_signs_oppose_the_errors_and_no_softening():
    g = PaperGains(k_e=3.0, k_theta=2.0)
    z = np.zeros(1)
    v = np.ones(1)
    # left of the path -> steer right; heading left of the path -> steer right
    assert paper_law(np.array([0.1]), z, v, z, g, L)[0] < 0
    assert paper_law(z, np.array([0.05]), v, z, g, L)[0] < 0
    assert paper_law(np.array([-0.1]), z, v, z, g, L)[0] > 0
    # eq. (20) as printed: arctan(k_e e_y / v), no softening constant
    for speed in (0.5, 1.0, 2.0):
        got = paper_law(np.array([0.1]), z, np.array([speed]), z, g, L)[0]
        assert got == pytest.approx(-np.arctan(3.0 * 0.1 / speed))
    assert paper_law(np.array([0.1]), z, z, z, g, L)[0] == pytest.approx(-np.pi / 2)
    assert paper_law(np.array([0.1, -0.1]), z.repeat(2), np.full(2, np.nan), z.repeat(2), g, L)[
        0
    ] == pytest.approx(-np.pi / 2)  # NaN speed is 0: finite command


def test_paper_feedforward_alone_gives_the_path_yaw_rate():
    """eq. (21) psi = arctan(k_psi / g), k_psi = L_eq: on the path, omega = v / g."""
    for radius in (2.5, 10.0, -4.0):
        kappa = np.array([1.0 / radius])
        d = paper_law(np.zeros(1), np.zeros(1), np.ones(1), kappa, PaperGains(), L)
        assert 1.0 * np.tan(d[0]) / L == pytest.approx(1.0 / radius)


def test_eq19_is_the_small_error_form_of_eq20_feedback():
    """How ``paper`` reads eq. (19): delta = k1 e_y + k2 e_theta with k1 = k_e / v and
    k2 = k_theta is eq. (20)'s feedback for small errors (signs mapped), so eq. (19) is
    not added a second time by default; with k1, k2 set it is added."""
    g = PaperGains(k_e=3.0, k_theta=2.0)
    v = 1.25
    e = np.array([1e-4, -2e-4])
    th = np.array([3e-4, 1e-4])
    fb = paper_law(e, th, np.full(2, v), np.zeros(2), g, L)
    np.testing.assert_allclose(fb, pose_compensation(e, th, g.k_e / v, g.k_theta), rtol=1e-6)
    both = paper_law(e, th, np.full(2, v), np.zeros(2), PaperGains(3.0, 2.0, k1=1.0, k2=0.5), L)
    np.testing.assert_allclose(both - fb, pose_compensation(e, th, 1.0, 0.5), atol=1e-15)


def test_front_axle_stanley_is_hoffmann_on_the_front_point():
    g = FrontAxleStanleyGains(k=2.0, k_soft=0.5)
    e = np.array([0.2])
    th = np.array([0.0])
    v = np.array([1.0])
    assert front_axle_stanley(e, th, v, g)[0] == pytest.approx(-np.arctan(2.0 * 0.2 / 1.5))
    # yaw-rate damping: turning faster than the path asks steers back
    gd = FrontAxleStanleyGains(k=2.0, k_soft=0.5, k_yaw_damping=0.3)
    d = front_axle_stanley(np.zeros(1), th, v, gd, np.array([0.5]), np.array([0.4]))
    assert d[0] == pytest.approx(-0.3 * 0.1)


def _input(path, pose, v=1.0):
    pr = path.project(pose[:, 0], pose[:, 1], pose[:, 2])
    n = pose.shape[0]
    return ControlInput(
        pose, pr, path, np.full(n, v), np.zeros(n), np.zeros(n), 0.05, VEH, CommandLimits()
    )


def test_front_axle_reference_gives_stanley_its_curvature_handling():
    """On a circle, exactly on the path and tangent: the centre-referenced Stanley sees no
    error and commands nothing; the front point lies outside the circle, so the front-axle
    Stanley turns into the curve."""
    path = circle_route(5.0, laps=1.0)
    x, y, h, _ = path.sample(np.array([3.0]))
    pose = np.stack([x, y, h], axis=-1)
    inp = _input(path, pose)
    w_centre = yaw_rate_command("stanley", METHODS["baseline-centre"].gains, inp)
    w_front = yaw_rate_command("stanley-front", METHODS["baseline"].gains, inp)
    assert abs(w_centre[0]) < 1e-3
    assert w_front[0] > 0.05  # counter-clockwise circle: left turn
    # on a straight line the front point's error is e_y + d sin(e_theta)
    line = straight_route(50.0)
    pose = np.array([[10.0, 0.1, 0.05]])
    pf = yaw_rate_command(
        "stanley-front", FrontAxleStanleyGains(k=2.0, k_soft=0.5), _input(line, pose)
    )
    e_fa = 0.1 + L * np.sin(0.05)
    expect = 1.0 * np.tan(-0.05 - np.arctan(2.0 * e_fa / 1.5)) / L
    assert pf[0] == pytest.approx(expect, rel=1e-3)


def test_methods_paper_baseline_and_the_renamed_centre_variant():
    p = METHODS["paper"]
    assert p.controller == "paper" and not p.slip_compensation
    assert not p.curvature_speed and not p.integrity_speed
    assert len(p.estimator.hypotheses) >= 3 and p.estimator.gate_prob is None
    assert not p.estimator.noise.fix_aware
    b = METHODS["baseline"]
    assert b.controller == "stanley-front" and len(b.estimator.hypotheses) == 1
    assert not b.curvature_speed and not b.integrity_speed
    c = METHODS["baseline-centre"]
    from orchardnav.navigation.methods import REFERENCE  # each tuned alone (tuned.toml)

    assert c.controller == "stanley"
    assert REFERENCE["baseline-centre"].estimator == REFERENCE["baseline"].estimator


def test_no_integrity_slow_down_for_paper_but_the_stop_stays():
    path = straight_route(30.0)
    pp = NavigationPipeline(METHODS["paper"], path)
    pr = NavigationPipeline(METHODS["proposed"], path)
    assert pp.integrity.slow_speed_factor == 1.0
    assert pr.integrity.slow_speed_factor < 1.0
    assert pp.integrity.stop_sigma3 == pr.integrity.stop_sigma3 and pp.integrity.enabled

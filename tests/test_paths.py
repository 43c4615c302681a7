"""Tests of orchardnav.paths.path: B-spline paths, sampling, radius checks and projection."""

from __future__ import annotations

import numpy as np
import pytest

from orchardnav.errors import UserError
from orchardnav.geometry.angles import wrap_angle
from orchardnav.paths import Path, circle_route, row_route, straight_route


def circle_waypoints(radius: float, arc: float, n: int) -> np.ndarray:
    t = np.linspace(0.0, arc, n)
    return np.column_stack([radius * np.cos(t), radius * np.sin(t)])


def gentle_spline() -> Path:
    """A non-self-overlapping S-shaped spline, about 60 m long."""
    xs = np.linspace(0.0, 60.0, 13)
    return Path.from_waypoints(np.column_stack([xs, 4.0 * np.sin(xs / 10.0)]), ds=0.05)


# --------------------------------------------------------------------------- construction
def test_spline_on_circle_has_constant_curvature() -> None:
    path = Path.from_waypoints(circle_waypoints(20.0, 1.5 * np.pi, 28), ds=0.05)
    inner = (path.s > 5.0) & (path.s < path.length - 5.0)
    assert np.all(np.abs(path.curvature[inner] * 20.0 - 1.0) < 0.01)
    assert path.length == pytest.approx(20.0 * 1.5 * np.pi, rel=1e-3)
    # points lie on the circle and the heading is the CCW tangent
    assert np.allclose(np.hypot(path.x, path.y), 20.0, atol=0.02)
    tangent = np.arctan2(path.y, path.x) + np.pi / 2
    assert np.allclose(wrap_angle(path.heading - tangent), 0.0, atol=2e-3)


def test_two_point_path_is_an_exact_straight_line() -> None:
    path = Path.from_waypoints([[1.0, 2.0], [4.0, 6.0]], ds=0.05)
    assert path.length == pytest.approx(5.0, abs=1e-12)
    assert path.ds == pytest.approx(0.05)
    assert np.allclose(np.diff(path.s), path.ds)
    assert path.s[0] == 0.0
    assert np.allclose(path.x, 1.0 + 0.6 * path.s)
    assert np.allclose(path.y, 2.0 + 0.8 * path.s)
    assert np.allclose(path.heading, np.arctan2(4.0, 3.0))
    assert np.all(path.curvature == 0.0)
    assert path.segment_kinds == ("path",)


def test_uniform_spacing_and_exact_end() -> None:
    path = Path.from_waypoints([[0.0, 0.0], [1.03, 0.0]], ds=0.05)
    assert path.s[-1] == pytest.approx(1.03)
    assert path.ds <= 0.05
    assert np.allclose(np.diff(path.s), path.ds)


def test_three_points_give_a_quadratic() -> None:
    path = Path.from_waypoints([[0.0, 0.0], [5.0, 2.0], [10.0, 0.0]])
    assert np.all(path.curvature < 0.0)  # bends right
    assert path.x[-1] == pytest.approx(10.0)
    assert path.y[-1] == pytest.approx(0.0, abs=1e-12)


def test_duplicate_waypoints_are_removed() -> None:
    a = Path.from_waypoints([[0, 0], [0, 0], [5, 1], [5, 1], [10, 0]])
    b = Path.from_waypoints([[0, 0], [5, 1], [10, 0]])
    assert len(a) == len(b)
    assert np.allclose(a.x, b.x) and np.allclose(a.y, b.y)


@pytest.mark.parametrize(
    "xy",
    [
        [[1.0, 2.0]],
        [[1.0, 2.0], [1.0, 2.0], [1.0, 2.0]],
        np.zeros((0, 2)),
    ],
)
def test_fewer_than_two_distinct_waypoints_is_a_user_error(xy: object) -> None:
    with pytest.raises(UserError, match="at least 2 distinct"):
        Path.from_waypoints(xy)


@pytest.mark.parametrize("xy", [[1.0, 2.0, 3.0], [[0, 0, 0], [1, 1, 1]], [[0, 0], [np.nan, 1]]])
def test_malformed_waypoints_are_a_user_error(xy: object) -> None:
    with pytest.raises(UserError):
        Path.from_waypoints(xy)


def test_from_samples_without_heading_uses_finite_differences() -> None:
    t = np.linspace(0.0, np.pi, 2000)
    path = Path.from_samples(10.0 * np.cos(t), 10.0 * np.sin(t), ds=0.1)
    assert path.length == pytest.approx(10.0 * np.pi, rel=1e-5)
    assert np.allclose(path.curvature, 0.1, atol=1e-3)
    assert np.allclose(
        wrap_angle(path.heading - (np.arctan2(path.y, path.x) + np.pi / 2)), 0, atol=1e-3
    )


def test_from_samples_carries_segments_and_checks_kinds() -> None:
    x = np.linspace(0.0, 10.0, 101)
    seg = (x > 4.0).astype(int)
    path = Path.from_samples(x, np.zeros_like(x), segment=seg, segment_kinds=("lead", "row"))
    assert path.segment_kinds == ("lead", "row")
    assert np.all(path.segment[path.x < 3.9] == 0) and np.all(path.segment[path.x > 4.2] == 1)
    with pytest.raises(UserError):
        Path.from_samples(x, np.zeros_like(x), segment=seg, segment_kinds=("row",))
    with pytest.raises(UserError):
        Path.from_samples(x, np.zeros(5))


def test_path_arrays_are_read_only() -> None:
    path = straight_route(10.0)
    with pytest.raises(ValueError):
        path.x[0] = 1.0


# --------------------------------------------------------------------------- sampling
def test_sample_any_shape_and_clipping() -> None:
    path = circle_route(10.0)
    s = np.array([[-1.0, 0.0], [5.0, 1e6]])
    x, y, h, k = path.sample(s)
    assert x.shape == y.shape == h.shape == k.shape == (2, 2)
    assert (x[0, 0], y[0, 0]) == pytest.approx((0.0, 0.0), abs=1e-12)
    assert x[1, 1] == pytest.approx(path.x[-1]) and y[1, 1] == pytest.approx(path.y[-1])
    # a point between samples lies on the circle (linear interpolation: within a sagitta)
    assert np.hypot(x[1, 0], y[1, 0] - 10.0) == pytest.approx(10.0, abs=1e-4)
    assert h[1, 0] == pytest.approx(0.5, abs=1e-6)
    assert np.all(k == pytest.approx(0.1))


def test_curvature_ahead_previews_the_turn() -> None:
    path = row_route(n_rows=2, ds=0.05)
    s_row_end = 5.0 + 100.0 + 5.0  # lead-in + row + headland: the turn starts here
    assert path.curvature_ahead(s_row_end - 3.0, 0.0) == 0.0
    assert abs(path.curvature_ahead(s_row_end - 3.0, 3.5)) == pytest.approx(0.4)
    assert path.curvature_ahead(np.zeros((3, 2)), 1e9).shape == (3, 2)


# --------------------------------------------------------------------------- radius checks
def test_radius_violations_reports_a_tight_corner() -> None:
    corner = [[0.0, 0.0], [10.0, 0.0], [11.0, 0.0], [12.0, 1.0], [12.0, 2.0], [12.0, 12.0]]
    path = Path.from_waypoints(corner)
    runs = path.radius_violations(2.5)
    assert len(runs) >= 1
    s0, s1, r = min(runs, key=lambda run: run[2])
    assert r < 2.5
    assert 8.0 < s0 <= s1 < 15.0  # around the corner
    with pytest.raises(UserError, match="minimum turning radius"):
        path.require_min_radius(2.5)


def test_spline_does_not_overshoot_uneven_waypoints() -> None:
    """A long row followed by a short corner stays near the polyline (not-a-knot: 5 m)."""
    corner = np.array(
        [[0.0, 0.0], [10.0, 0.0], [11.0, 0.0], [12.0, 1.0], [12.0, 2.0], [12.0, 12.0]]
    )
    path = Path.from_waypoints(corner)
    seg = [np.linspace(corner[i], corner[i + 1], 400) for i in range(len(corner) - 1)]
    poly = np.concatenate(seg)
    dist = np.hypot(path.x[:, None] - poly[None, :, 0], path.y[:, None] - poly[None, :, 1])
    assert dist.min(axis=1).max() < 0.3
    assert path.length == pytest.approx(23.4, abs=0.3)


def test_radius_violations_accepts_a_gentle_path() -> None:
    path = Path.from_waypoints(circle_waypoints(20.0, np.pi, 15))
    assert path.radius_violations(2.5) == []
    path.require_min_radius(2.5)
    assert circle_route(2.5).radius_violations(2.5) == []  # exactly at the limit is fine
    assert len(circle_route(2.4).radius_violations(2.5)) == 1


# --------------------------------------------------------------------------- projection
def test_e_y_sign_on_an_east_going_straight() -> None:
    path = straight_route(20.0)
    pr = path.project([5.0, 5.0], [1.0, -1.0], [0.0, 0.0])
    assert pr.e_y == pytest.approx([1.0, -1.0])
    assert pr.s == pytest.approx([5.0, 5.0])
    assert pr.distance == pytest.approx([1.0, 1.0])


def test_e_y_sign_on_a_ccw_circle() -> None:
    path = circle_route(10.0)  # centre (0, 10)
    inside = path.project(0.5, 10.0, 0.0)  # west of the start of the quarter ... inside
    outside = path.project(12.0, 10.0, 0.0)  # beyond the east point (s = pi/2 * 10)
    assert path.project(0.0, 1.0, 0.0).e_y == pytest.approx(1.0, abs=1e-4)  # inside = left
    assert path.project(0.0, -1.0, 0.0, s_guess=0.0).e_y < 0.0
    assert float(outside.e_y) == pytest.approx(-2.0, abs=1e-3)
    assert float(outside.s) == pytest.approx(5.0 * np.pi, abs=1e-4)
    assert float(inside.e_y) > 0.0


def test_e_y_sign_on_a_westward_row() -> None:
    path = row_route(n_rows=2, spacing=3.75)  # row 1 runs west on y = 3.75
    s_mid_row1 = 5.0 + 100.0 + path.length - 2 * 5.0 - 2 * 100.0 - 10.0 + 50.0
    x, y, h, _ = path.sample(s_mid_row1)
    assert float(y) == pytest.approx(3.75) and abs(float(h)) == pytest.approx(np.pi)
    north = path.project(x, 3.75 + 0.3, np.pi, s_guess=s_mid_row1)
    south = path.project(x, 3.75 - 0.3, np.pi, s_guess=s_mid_row1)
    assert float(north.e_y) == pytest.approx(-0.3)  # north of a westward row is its right
    assert float(south.e_y) == pytest.approx(0.3)


def test_e_theta_is_wrapped_near_pi() -> None:
    west = straight_route(10.0, heading=np.pi)
    pr = west.project([-5.0, -5.0, -5.0], [0.0, 0.0, 0.0], [-np.pi + 0.01, np.pi - 0.02, 0.0])
    assert pr.e_theta == pytest.approx([0.01, -0.02, np.pi])
    east = straight_route(10.0)
    e = east.project(5.0, 0.0, 3 * np.pi - 0.01).e_theta
    assert float(e) == pytest.approx(np.pi - 0.01)
    assert np.all(np.abs(pr.e_theta) <= np.pi)


def test_projection_clamps_beyond_the_ends() -> None:
    path = straight_route(10.0)
    pr = path.project([-3.0, 14.0, 13.0], [0.5, -0.5, 0.0], [0.0, 0.0, 0.0])
    assert pr.s == pytest.approx([0.0, 10.0, 10.0])
    assert pr.x_p == pytest.approx([0.0, 10.0, 10.0])
    assert pr.e_y == pytest.approx([0.5, -0.5, 0.0])
    assert pr.distance == pytest.approx([np.hypot(3.0, 0.5), np.hypot(4.0, 0.5), 3.0])


def test_projection_is_continuous_along_an_offset_path() -> None:
    path = row_route(n_rows=3, row_length=20.0)
    s_true = np.arange(0.0, path.length, 0.01)
    x, y, h, _ = path.sample(s_true)
    offset = 0.4  # left of the path; inside the omega bulbs' outer arcs
    px, py = x - offset * np.sin(h), y + offset * np.cos(h)
    s_prev = 0.0
    ss, ey = [], []
    for xi, yi, hi in zip(px, py, h, strict=True):
        pr = path.project(xi, yi, hi, s_guess=s_prev)
        s_prev = float(pr.s)
        ss.append(s_prev)
        ey.append(float(pr.e_y))
    ss, ey = np.array(ss), np.array(ey)
    assert np.all(np.diff(ss) > -1e-9)  # progress never goes backwards
    assert np.max(np.diff(ss)) < 0.05  # no jumps (the largest steps are around outer arcs)
    assert np.allclose(ey, offset, atol=2e-3)
    assert np.abs(ss - s_true).max() < 0.03


@pytest.mark.parametrize("r", [7.0, 9.8, 10.2, 13.0])
def test_projection_on_a_circle_is_exact_inside_and_outside(r: float) -> None:
    """s and e_y follow the true circle, with no dead zones at the polyline's vertices."""
    path = circle_route(10.0)
    phi = np.linspace(0.05, 6.2, 5001)
    pr = path.project(r * np.sin(phi), 10.0 - r * np.cos(phi), phi, s_guess=10.0 * phi)
    assert np.allclose(pr.s, 10.0 * phi, atol=1e-4)
    assert np.allclose(pr.e_y, 10.0 - r, atol=1e-4)  # inside (r < 10) is left: positive
    assert np.allclose(pr.e_theta, 0.0, atol=1e-6)
    assert np.allclose(pr.curvature, 0.1)
    assert np.all(np.diff(pr.s) > 0.0)


def test_windowed_equals_global_on_a_non_overlapping_path() -> None:
    path = gentle_spline()
    rng = np.random.default_rng(7)
    s_true = rng.uniform(0.0, path.length, 500)
    x, y, h, _ = path.sample(s_true)
    n = rng.normal(0.0, 0.5, 500)
    px, py = x - n * np.sin(h), y + n * np.cos(h)
    theta = h + rng.normal(0.0, 0.2, 500)
    s_guess = s_true + rng.uniform(-1.5, 1.5, 500)
    win = path.project(px, py, theta, s_guess=s_guess)
    glob = path.project(px, py, theta)
    for a, b in zip(win, glob, strict=True):
        assert np.allclose(a, b, atol=1e-9)
    assert np.allclose(win.e_y, n, atol=1e-3)
    assert np.allclose(win.s, s_true, atol=0.05)


def test_window_keeps_the_right_lap_on_a_two_lap_circle() -> None:
    path = circle_route(10.0, laps=2.0)
    lap = 2.0 * np.pi * 10.0
    phi = np.linspace(0.3, 6.0, 25)  # angle travelled from the start
    r = 10.0 + 0.3  # outside (right of the path)
    px, py = r * np.sin(phi), 10.0 - r * np.cos(phi)
    for k in (0, 1):
        s_expected = phi * 10.0 + k * lap
        pr = path.project(px, py, phi, s_guess=s_expected - 0.5)
        assert np.allclose(pr.s, s_expected, atol=1e-3)
        assert np.allclose(pr.e_y, -0.3, atol=1e-3)


def test_global_fallback_when_the_guess_is_lost() -> None:
    path = straight_route(100.0)
    pr = path.project([70.0, 30.0], [0.2, -0.2], [0.0, 0.0], s_guess=[10.0, np.nan])
    assert pr.s == pytest.approx([70.0, 30.0])
    assert pr.e_y == pytest.approx([0.2, -0.2])
    # without a clearly closer global candidate the window result is kept
    rows = row_route(n_rows=2, row_length=50.0)
    s_row0 = 30.0  # x = 25 on row 0
    near_row1 = rows.project(25.0, 2.2, 0.0, s_guess=s_row0)  # 2.2 m off row 0, 1.55 m off row 1
    assert float(near_row1.e_y) == pytest.approx(2.2)
    lost = rows.project(25.0, 3.5, 0.0, s_guess=s_row0)  # 3.5 off row 0, 0.25 off row 1
    assert float(lost.e_y) == pytest.approx(0.25)  # row 1 runs west: south is left


def test_batched_projection_equals_elementwise() -> None:
    path = row_route(n_rows=3, row_length=30.0)
    rng = np.random.default_rng(11)
    n = 60
    s_true = rng.uniform(-2.0, path.length + 2.0, n)
    x, y, _, _ = path.sample(s_true)
    px = x + rng.normal(0.0, 0.4, n)
    py = y + rng.normal(0.0, 0.4, n)
    theta = rng.uniform(-np.pi, np.pi, n)
    s_guess = s_true + rng.uniform(-1.0, 1.0, n)
    for guess in (s_guess, None):
        batch = path.project(px, py, theta, s_guess=guess)
        for i in range(n):
            single = path.project(px[i], py[i], theta[i], None if guess is None else guess[i])
            for field, a, b in zip(batch._fields, batch, single, strict=True):
                assert np.shape(b) == ()
                assert a[i] == pytest.approx(float(b), abs=1e-12), field
    shaped = path.project(px.reshape(6, 10), py.reshape(6, 10), 0.0, s_guess.reshape(6, 10))
    assert all(np.shape(v) == (6, 10) for v in shaped)
    assert shaped.index.dtype.kind == "i"
    assert np.allclose(shaped.s.ravel(), path.project(px, py, 0.0, s_guess).s)


def test_direct_construction_requires_uniform_arc_length() -> None:
    s = np.array([0.0, 1.0, 3.0])
    z = np.zeros(3)
    with pytest.raises(ValueError, match="uniformly spaced"):
        Path(s, s, z, z, z, np.zeros(3, dtype=int), ("path",))
    with pytest.raises(ValueError, match="segment_kinds"):
        Path(np.arange(3.0), z, z, z, z, np.array([0, 1, 1]), ("path",))

"""Tests of orchardnav.paths.routes: row routes with omega / U headland turns, lines, circles."""

from __future__ import annotations

import numpy as np
import pytest

from orchardnav.geometry.angles import wrap_angle
from orchardnav.paths import Path, circle_route, row_route, row_segments, straight_route

VINEYARD_LENGTH = 478.7227  # [m] 4 rows x 100 m, 3.75 m spacing, R_min 2.5 m, omega turns


def omega_length(spacing: float, r: float) -> float:
    """Arc length of the three-arc omega turn [m] (independent closed form)."""
    phi = np.arctan2(spacing / 2 + r, np.sqrt(4 * r * r - (spacing / 2 + r) ** 2))
    return r * (3 * np.pi - 4 * phi)


def segment_mask(path: Path, seg: int) -> np.ndarray:
    return path.segment == seg


# --------------------------------------------------------------------------- lengths
def test_default_vineyard_is_about_480_m() -> None:
    path = row_route()
    expected = 4 * 100.0 + 5.0 + 5.0 + 3 * (2 * 5.0 + omega_length(3.75, 2.5))
    assert path.length == pytest.approx(expected, abs=1e-3)
    assert path.length == pytest.approx(VINEYARD_LENGTH, abs=1e-3)
    assert 475.0 < path.length < 485.0
    assert path.ds == pytest.approx(0.05, rel=1e-3)


def test_u_turn_length() -> None:
    path = row_route(n_rows=3, spacing=6.0, r_min=2.5)
    expected = 300.0 + 10.0 + 2 * (10.0 + np.pi * 2.5 + (6.0 - 5.0))
    assert path.length == pytest.approx(expected, abs=1e-3)


def test_segment_kinds_and_row_segments() -> None:
    path = row_route()
    assert path.segment_kinds == (
        "lead", "row", "turn", "row", "turn", "row", "turn", "row", "lead",
    )  # fmt: skip
    assert row_segments(path) == [1, 3, 5, 7]
    no_leads = row_route(n_rows=2, lead_in=0.0, lead_out=0.0)
    assert no_leads.segment_kinds == ("row", "turn", "row")
    assert row_segments(no_leads) == [0, 2]
    assert row_route(n_rows=1).segment_kinds == ("lead", "row", "lead")
    assert row_segments(straight_route(5.0)) == []


# --------------------------------------------------------------------------- radius
@pytest.mark.parametrize("first_turn", ["left", "right"])
@pytest.mark.parametrize(
    ("spacing", "r_min", "shape"),
    [(3.75, 2.5, "omega"), (3.5, 2.5, "omega"), (4.99, 2.5, "omega"), (6.0, 2.5, "U"),
     (5.0, 2.5, "U"), (2.0, 3.0, "omega")],
)  # fmt: skip
def test_curvature_never_exceeds_one_over_r_min(
    spacing: float, r_min: float, shape: str, first_turn: str
) -> None:
    path = row_route(n_rows=4, row_length=30.0, spacing=spacing, r_min=r_min, first_turn=first_turn)
    assert path.radius_violations(r_min) == []
    assert np.max(np.abs(path.curvature)) == pytest.approx(1.0 / r_min)  # turns use r_min
    turn = segment_mask(path, 2)
    k = path.curvature[turn]
    if shape == "omega":  # bulb: turns away first, so both signs appear in one turn
        assert k.min() < -0.99 / r_min and k.max() > 0.99 / r_min
    else:
        assert np.all(k * np.sign(k.sum()) >= 0.0)
    # any tighter requirement is reported
    assert path.radius_violations(r_min * 1.05) != []


# --------------------------------------------------------------------------- geometry
@pytest.mark.parametrize("spacing", [3.75, 6.0])
@pytest.mark.parametrize("first_turn", ["left", "right"])
def test_rows_are_straight_and_at_the_right_y(spacing: float, first_turn: str) -> None:
    path = row_route(n_rows=4, row_length=40.0, spacing=spacing, first_turn=first_turn)
    sign = 1.0 if first_turn == "left" else -1.0
    for k, seg in enumerate(row_segments(path)):
        m = segment_mask(path, seg)
        assert np.allclose(path.y[m], sign * k * spacing, atol=1e-9)
        assert np.all(path.curvature[m] == 0.0)
        heading = 0.0 if k % 2 == 0 else np.pi
        assert np.allclose(wrap_angle(path.heading[m] - heading), 0.0, atol=1e-9)
        assert path.x[m].min() == pytest.approx(0.0, abs=path.ds)
        assert path.x[m].max() == pytest.approx(40.0, abs=path.ds)
        assert np.ptp(path.s[m]) == pytest.approx(40.0, abs=1.5 * path.ds)


def test_route_starts_and_ends_with_the_leads() -> None:
    path = row_route(n_rows=4, spacing=3.75, lead_in=5.0, lead_out=7.0)
    assert (path.x[0], path.y[0], path.heading[0]) == pytest.approx((-5.0, 0.0, 0.0))
    # the last row (k = 3) runs west and ends at x = 0; the lead-out continues west
    assert (path.x[-1], path.y[-1]) == pytest.approx((-7.0, 3 * 3.75), abs=1e-9)
    assert abs(path.heading[-1]) == pytest.approx(np.pi)
    assert path.segment_kinds[path.segment[0]] == "lead"
    assert path.segment_kinds[path.segment[-1]] == "lead"


def test_headland_straights_and_bulb_extent() -> None:
    path = row_route(n_rows=2, row_length=100.0, spacing=3.75, r_min=2.5, headland=5.0)
    turn = segment_mask(path, 2)
    x_t, y_t = path.x[turn], path.y[turn]
    # the turn stays beyond the row end, reaches the headland straight + bulb depth
    r, d = 2.5, 3.75
    bulb = np.sqrt(4 * r * r - (d / 2 + r) ** 2) + r
    assert x_t.min() == pytest.approx(100.0, abs=path.ds)
    assert x_t.max() == pytest.approx(105.0 + bulb, abs=1e-3)
    assert y_t.min() == pytest.approx(d / 2 - r, abs=1e-3)  # the middle arc's lowest point
    straight = path.curvature[turn] == 0.0
    assert np.ptp(path.s[turn][straight & (y_t == 0.0)]) == pytest.approx(5.0, abs=2 * path.ds)


@pytest.mark.parametrize(
    "kwargs",
    [{}, {"spacing": 6.0}, {"first_turn": "right"}, {"spacing": 2.0, "r_min": 3.0, "n_rows": 5}],
)
def test_route_is_continuous_in_position_and_heading(kwargs: dict) -> None:
    path = row_route(**kwargs)
    step = np.hypot(np.diff(path.x), np.diff(path.y))
    assert np.all(step <= 2 * path.ds)
    assert np.all(step >= 0.99 * path.ds)  # no stalls either
    dh = np.abs(wrap_angle(np.diff(path.heading)))
    r_min = kwargs.get("r_min", 2.5)
    assert np.all(dh <= path.ds / r_min + 1e-6)
    # heading agrees with the direction of travel of the samples (the chord may differ from
    # the mean tangent by up to ds / (2 r_min) where an arc starts or reverses)
    travel = np.arctan2(np.diff(path.y), np.diff(path.x))
    mid = wrap_angle(path.heading[:-1] + 0.5 * wrap_angle(np.diff(path.heading)))
    assert np.all(np.abs(wrap_angle(travel - mid)) <= 0.5 * path.ds / r_min)
    # at every segment boundary: no jump in position or heading
    b = np.flatnonzero(np.diff(path.segment)) + 1
    assert b.size == len(path.segment_kinds) - 1
    assert np.all(step[b - 1] <= 2 * path.ds)
    assert np.all(dh[b - 1] <= path.ds / r_min + 1e-6)


def test_turns_end_on_the_next_row() -> None:
    path = row_route(n_rows=3, row_length=50.0, spacing=3.75, headland=5.0)
    for seg, (x_end, y_end, h_end) in zip(
        (2, 4), ((50.0, 3.75, np.pi), (0.0, 7.5, 0.0)), strict=True
    ):
        m = np.flatnonzero(segment_mask(path, seg))
        last = m[-1] + 1  # first sample of the following row
        assert (path.x[last], path.y[last]) == pytest.approx((x_end, y_end), abs=path.ds)
        assert wrap_angle(path.heading[last] - h_end) == pytest.approx(0.0, abs=1e-9)


def test_first_turn_right_mirrors_left() -> None:
    left = row_route(n_rows=3, row_length=20.0)
    right = row_route(n_rows=3, row_length=20.0, first_turn="right")
    assert right.length == pytest.approx(left.length)
    assert np.allclose(right.x, left.x) and np.allclose(right.y, -left.y)
    assert np.allclose(right.heading, wrap_angle(-left.heading))
    assert np.allclose(right.curvature, -left.curvature)


@pytest.mark.slow
def test_e_y_sign_on_the_vineyard_rows() -> None:
    path = row_route()
    rows = row_segments(path)
    for k, seg in enumerate(rows):
        m = np.flatnonzero(segment_mask(path, seg))
        i = m[m.size // 2]
        pr = path.project(path.x[i], path.y[i] + 0.2, path.heading[i], s_guess=path.s[i])
        expected = 0.2 if k % 2 == 0 else -0.2  # north is left going east, right going west
        assert float(pr.e_y) == pytest.approx(expected, abs=1e-9)
        assert float(pr.s) == pytest.approx(path.s[i], abs=1e-9)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"n_rows": 0},
        {"n_rows": 2.5},
        {"row_length": 0.0},
        {"row_length": -10.0},
        {"spacing": 0.0},
        {"r_min": 0.0},
        {"r_min": -2.5},
        {"headland": -1.0},
        {"lead_in": -1.0},
        {"lead_out": float("nan")},
        {"ds": 0.0},
        {"first_turn": "up"},
    ],
)
def test_invalid_route_arguments(kwargs: dict) -> None:
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        row_route(**kwargs)


# --------------------------------------------------------------------------- line, circle
def test_straight_route() -> None:
    path = straight_route(12.0, heading=np.pi / 3, origin=(2.0, -1.0), ds=0.1)
    assert path.length == pytest.approx(12.0)
    assert (path.x[0], path.y[0]) == pytest.approx((2.0, -1.0))
    assert (path.x[-1], path.y[-1]) == pytest.approx(
        (2.0 + 12.0 * np.cos(np.pi / 3), -1.0 + 12.0 * np.sin(np.pi / 3))
    )
    assert np.allclose(path.heading, np.pi / 3)
    assert np.all(path.curvature == 0.0)
    with pytest.raises(ValueError, match="length"):
        straight_route(0.0)


def test_circle_route() -> None:
    path = circle_route(7.0, laps=1.5, origin=(1.0, 2.0), start_heading=np.pi / 2)
    assert path.length == pytest.approx(2 * np.pi * 7.0 * 1.5, rel=1e-6)
    assert np.all(path.curvature == 1.0 / 7.0)
    centre = (1.0 - 7.0, 2.0)  # left of the start when heading north
    assert np.allclose(np.hypot(path.x - centre[0], path.y - centre[1]), 7.0, atol=1e-4)
    assert path.heading[0] == pytest.approx(np.pi / 2)
    assert np.all(np.diff(np.unwrap(path.heading)) > 0.0)  # counter-clockwise
    assert (path.x[-1], path.y[-1]) == pytest.approx((centre[0] - 7.0, centre[1]), abs=1e-3)
    one = circle_route(5.0)
    assert (one.x[-1], one.y[-1]) == pytest.approx((0.0, 0.0), abs=1e-6)  # open, but closes
    with pytest.raises(ValueError, match="radius"):
        circle_route(-1.0)

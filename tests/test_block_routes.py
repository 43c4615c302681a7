"""Routes from a real block (issue 20): rows file -> route, turn types, row order, geofence,
pivot and reverse driving in the pipeline, resume."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path as FsPath

import numpy as np
import pytest

from orchardnav.errors import UserError
from orchardnav.geometry.angles import wrap_angle
from orchardnav.geometry.polygon import check_polygon, signed_margin
from orchardnav.io.rows_io import read_boundary, read_rows, write_boundary_geojson, write_rows_csv
from orchardnav.navigation.methods import METHODS
from orchardnav.paths.block import (
    Row,
    block_route,
    dubins_words,
    row_order,
    synthetic_block,
)
from orchardnav.runtime import Navigator
from orchardnav.safety import integrity as ig


def small_block(n: int = 5, margin: float = 6.0):
    return synthetic_block(n_rows=n, length=(30.0, 34.0), margin=margin)


# ------------------------------------------------------------------------------ geometry
def test_dubins_words_end_at_the_goal() -> None:
    rng = np.random.default_rng(3)
    for _ in range(30):
        a = (*rng.uniform(-5, 5, 2), rng.uniform(-np.pi, np.pi))
        b = (*rng.uniform(-5, 5, 2), rng.uniform(-np.pi, np.pi))
        words = dubins_words(a, b, 2.5)
        assert words, (a, b)  # a Dubins path always exists (CSC for distant poses)
        for _, ops in words:
            assert all(o[0] in "SA" for o in ops)
    # two antiparallel lines 3.5 m apart: the Omega (RLR) exists, 7 m apart a U (LSL)
    assert "RLR" in dict(dubins_words((0, 0, 0), (0, 3.5, np.pi), 2.5))
    assert "LSL" in dict(dubins_words((0, 0, 0), (0, 7.0, np.pi), 2.5))


def test_row_orders() -> None:
    assert row_order(6, "serpentine") == [0, 1, 2, 3, 4, 5]
    assert row_order(6, "skip-1") == [0, 2, 4, 5, 3, 1]
    assert row_order(7, "skip-2") == [0, 3, 6, 4, 1, 2, 5]
    assert row_order(4, "custom:3,1,2", ["1", "2", "3", "4"]) == [2, 0, 1]
    for bad in ("skip-0", "skip-x", "custom:9", "custom:1,1", "zigzag"):
        with pytest.raises(UserError):
            row_order(4, bad, ["1", "2", "3", "4"])


def test_polygon_checks() -> None:
    sq = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float)
    m = signed_margin([5, 1, 12], [5, 5, 5], check_polygon(sq, "sq"))
    np.testing.assert_allclose(m, [5, 1, -2])
    with pytest.raises(UserError, match="intersects itself"):
        check_polygon(np.array([[0, 0], [10, 10], [10, 0], [0, 10]], float), "bowtie")


# ------------------------------------------------------------------------------ routes
def _turn_points(br):
    p = br.path
    turn = np.array([k in ("turn", "reverse") for k in p.segment_kinds])[p.segment]
    return p.x[turn], p.y[turn]


@pytest.mark.parametrize("turn", ["omega", "bulb", "pivot", "three-point"])
def test_each_turn_type_builds_a_feasible_route(turn: str) -> None:
    rows, poly = small_block(margin=10.0 if turn == "bulb" else 6.0)
    br = block_route(rows, order="serpentine", turn=turn, r_min=2.5, boundary=poly)
    p = br.path
    assert len(br.turns) == 4 and not br.misfits
    assert {t.chosen.type for t in br.turns} == {turn}
    # uniform samples, no jumps in position, the turns inside the boundary with clearance
    step = np.hypot(np.diff(p.x), np.diff(p.y))
    near = np.zeros(step.size, dtype=bool)  # a stop sample sits on its corner (< ds/2 moved)
    for k in p.stops.index:
        near[max(k - 1, 0) : k + 1] = True
    assert step[~near].max() < p.ds * 1.001 and step[~near].min() > 0.99 * p.ds
    assert np.all((step[near] > 0.49 * p.ds) & (step[near] < 1.51 * p.ds))
    tx, ty = _turn_points(br)
    assert signed_margin(tx, ty, poly).min() >= 0.5 - 0.02
    # every row segment is its row, in order, and straight all along (curvature 0)
    assert [br.segment_rows[s] for s in sorted(br.segment_rows)] == ["1", "2", "3", "4", "5"]
    for sid in br.segment_rows:
        k = np.flatnonzero(p.segment == sid)[2:-2]
        assert np.abs(p.curvature[k]).max() < 1e-9
        assert np.ptp(p.heading[k]) < 1e-9
    st = p.stops
    if turn == "pivot":
        assert st.s.size == 8 and np.all(st.pivot)
        assert np.all(np.isinf([t.chosen.radius for t in br.turns]))
        # in-place turns: the heading jumps at one sample, position is continuous there
        k = st.index
        sweep = np.abs(wrap_angle(st.heading_out - st.heading_in))
        np.testing.assert_allclose(sweep[0::2] + sweep[1::2], np.pi, atol=0.1)  # per turn
        assert np.all(np.hypot(p.x[k] - p.x[k - 1], p.y[k] - p.y[k - 1]) < p.ds * 1.51)
    elif turn == "three-point":
        assert st.s.size == 8 and not np.any(st.pivot)
        assert np.all(p.direction[st.index[0::2]] == -1)  # after the 1st cusp: reverse
        assert np.all(p.direction[st.index[1::2]] == 1)
        # a cusp does not turn the vehicle: the body heading is continuous
        np.testing.assert_allclose(wrap_angle(st.heading_out - st.heading_in), 0, atol=1e-6)
        assert "reverse" in p.segment_kinds
        assert min(t.chosen.radius for t in br.turns) == pytest.approx(2.5)
    else:
        assert st.s.size == 0
        r = min(t.chosen.radius for t in br.turns)
        assert r >= 2.5 - 1e-9
        assert np.abs(p.curvature).max() <= 1 / 2.5 + 1e-6
        if turn == "bulb":  # as wide as the headland allows: 10 m fits R = 3.125 m
            assert min(t.chosen.radius for t in br.turns) > 2.5


@pytest.mark.slow
def test_acceptance_block_auto_turns_and_the_strict_omega(tmp_path: FsPath) -> None:
    """30 rows of 80-120 m, 3.5 m apart, 2 degrees off parallel; boundary 6 m, then 2 m."""
    rows, poly6 = synthetic_block(margin=6.0)
    _, poly2 = synthetic_block(margin=2.0)
    assert len(rows) == 30
    br6 = block_route(rows, order="skip-1", turn="auto", r_min=2.5, boundary=poly6)
    assert not br6.misfits and len(br6.turns) == 29
    assert {t.chosen.type for t in br6.turns} == {"omega"}
    tx, ty = _turn_points(br6)
    assert signed_margin(tx, ty, poly6).min() >= 0.5 - 0.02
    lines = br6.report_lines()
    assert sum(ln.startswith("turn ") for ln in lines) == 29
    assert all(" omega [" in ln for ln in lines if ln.startswith("turn "))

    br2 = block_route(rows, order="skip-1", turn="auto", r_min=2.5, boundary=poly2)
    assert not br2.misfits
    assert {t.chosen.type for t in br2.turns} == {"pivot"}
    assert not br2.turns[0].options["omega"].fits  # the omega no longer fits
    tx, ty = _turn_points(br2)
    assert signed_margin(tx, ty, poly2).min() >= 0.5 - 0.02

    write_rows_csv(rows, tmp_path / "rows.csv")
    write_boundary_geojson(poly2, tmp_path / "b2.geojson")
    base = [sys.executable, "-m", "orchardnav", "route", "rows", str(tmp_path / "rows.csv")]
    base += ["--order", "skip-1", "--r-min", "2.5", "--headland-boundary"]
    base += [str(tmp_path / "b2.geojson")]
    p = subprocess.run(
        [*base, "--turn", "omega", "--strict", "--out", str(tmp_path / "o")],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert p.returncode == 2
    err = p.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: turn 1 (row 1 -> row 3")
    assert "does not fit" in err[0] and "boundary" in err[0]
    assert not list(tmp_path.glob("o*"))  # no files written
    # the report says it for every turn (one line each) without --strict too
    p = subprocess.run(
        [*base, "--turn", "omega", "--out", str(tmp_path / "o")],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert p.returncode == 0
    assert sum("DOES NOT FIT" in ln for ln in p.stdout.splitlines()) == 29
    p = subprocess.run(
        [*base, "--turn", "auto", "--strict", "--out", str(tmp_path / "a")],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr
    for suffix in (".csv", ".png", ".segments.csv", ".report.txt"):
        assert (tmp_path / f"a{suffix}").is_file()
    seg = (tmp_path / "a.segments.csv").read_text().splitlines()
    assert seg[0].startswith("segment,kind,row,turn,turn_type")
    assert sum(",pivot," in ln for ln in seg) == 29


def test_rows_file_layouts_and_geodetic(tmp_path: FsPath) -> None:
    from orchardnav.geometry.datum import check_datum, to_geodetic

    wide = tmp_path / "wide.csv"
    wide.write_text("id,start_x,start_y,end_x,end_y\nA,0,0,40,0\nB,0,3.5,40,3.6\n")
    rows, datum = read_rows(wide)
    assert datum is None and [r.id for r in rows] == ["A", "B"]
    long = tmp_path / "long.csv"
    long.write_text("id,x,y\nA,0,0\nA,20,0.3\nA,40,0\nB,0,3.5\nB,40,3.6\n")
    rows, _ = read_rows(long)
    assert rows[0].xy.shape == (3, 2)  # a spline row
    br = block_route(rows, turn="omega")
    assert np.abs(br.path.curvature).max() <= 1 / 2.5 + 1e-6 or br.path.length > 80
    dat = check_datum(46.0664, 11.1211)
    lat, lon = to_geodetic(np.array([0.0, 40, 0, 40]), np.array([0.0, 0, 3.5, 3.6]), dat)
    geo = tmp_path / "geo.csv"
    geo.write_text(
        "row,start_lat,start_lon,end_lat,end_lon\n"
        f"1,{float(lat[0])!r},{float(lon[0])!r},{float(lat[1])!r},{float(lon[1])!r}\n"
        f"2,{float(lat[2])!r},{float(lon[2])!r},{float(lat[3])!r},{float(lon[3])!r}\n"
    )
    rows_g, datum_g = read_rows(geo)
    assert datum_g is not None
    np.testing.assert_allclose(rows_g[1].xy, [[0, 3.5], [40, 3.6]], atol=1e-6)
    poly = np.array([[-8, -8], [50, -8], [50, 12], [-8, 12]], float)
    write_boundary_geojson(poly, tmp_path / "b.geojson", datum_g)
    np.testing.assert_allclose(read_boundary(tmp_path / "b.geojson", datum_g), poly, atol=1e-6)
    for text in ("id,a\n1,2\n", "id,start_x,start_y,end_x,end_y\n1,0,0,10,0\n"):
        (tmp_path / "bad.csv").write_text(text)
        with pytest.raises(UserError):
            read_rows(tmp_path / "bad.csv")


# ------------------------------------------------------------------------------ pipeline
class Kinematic:
    """A tracked vehicle without slip or noise, driven by the sprocket commands (one
    control period late), feeding a Navigator encoders and GNSS at 20 Hz / 10 Hz."""

    def __init__(self, nav: Navigator, pose: tuple[float, float, float]):
        self.nav, self.pose = nav, np.array(pose, float)
        self.u = np.zeros(2)
        veh = nav.vehicle
        self.r, self.B = veh.sprocket_radius, veh.track_gauge
        self.log: list[tuple[float, ...]] = []

    def run(self, t_end: float, dt: float = 0.05, t0: float = 0.0) -> float:
        t = t0
        k = 0
        while t < t_end:
            self.nav.add_encoders(t, *self.u)
            if k % 2 == 0:
                x, y, th = self.pose
                self.nav.add_gnss(t, x, y, th, 4, 0.01)
            c = self.nav.command(t)
            self.log.append((t, *self.pose, c.speed, c.yaw_rate, c.s, c.e_y, c.status == "stop"))
            if c.reason == "end of path":
                return t
            u_new = np.array([c.omega_left, c.omega_right])
            v = self.r * (self.u[0] + self.u[1]) / 2
            w = self.r * (self.u[1] - self.u[0]) / self.B
            x, y, th = self.pose
            self.pose = np.array(
                [x + dt * v * math.cos(th), y + dt * v * math.sin(th), th + dt * w]
            )
            self.u = u_new
            t += dt
            k += 1
        return t


def _true_errors(path, log) -> np.ndarray:
    a = np.array(log)
    lo, hi = path.leg_bounds()
    leg = np.minimum(path.leg_of(a[:, 6]), lo.size - 1)
    pr = path.project(
        a[:, 1], a[:, 2], a[:, 3], s_guess=a[:, 6],
        window_back=1.0, window_ahead=2.0, s_lo=lo[leg], s_hi=hi[leg],
    )  # fmt: skip
    return pr.e_y


@pytest.mark.parametrize("turn", ["pivot", "three-point"])
@pytest.mark.parametrize("method", ["proposed", "baseline"])
def test_pipeline_drives_pivot_and_reverse_turns(turn: str, method: str) -> None:
    rows = [
        Row("1", np.array([[0.0, 0.0], [12.0, 0.0]])),
        Row("2", np.array([[0.0, 3.5], [12.0, 3.6]])),
    ]
    br = block_route(rows, turn=turn, r_min=2.5, lead_in=1.0, lead_out=2.0)
    path = br.path
    nav = Navigator(path, METHODS[method])
    x0, y0, h0, _ = path.sample(0.0)
    sim = Kinematic(nav, (float(x0), float(y0), float(h0)))
    t_end = sim.run(120.0)
    assert t_end < 119.0, "did not reach the end"
    log = np.array(sim.log)
    v, w = log[:, 4], log[:, 5]
    ey = _true_errors(path, sim.log)
    assert np.max(np.abs(ey)) < 0.25
    assert not np.any((log[:, 8] > 0) & (log[:, 6] < path.length - 0.2))  # no integrity stop
    if turn == "pivot":
        turning = (v == 0) & (np.abs(w) > 0.1)
        assert turning.sum() > 20  # turned in place, with zero speed
        assert np.all(v >= 0)
    else:
        assert np.sum(v < 0) > 20  # drove backwards
        assert np.min(v) >= -1.0 - 1e-9
    # the heading at the end matches the last row's direction
    assert abs(wrap_angle(sim.pose[2] - path.heading[-1])) < 0.1


def test_projection_stays_on_its_leg_at_a_cusp() -> None:
    rows = [
        Row("1", np.array([[0.0, 0.0], [12.0, 0.0]])),
        Row("2", np.array([[0.0, 3.5], [12.0, 3.5]])),
    ]
    path = block_route(rows, turn="three-point", r_min=2.5, lead_in=1.0).path
    st = path.stops
    lo, hi = path.leg_bounds()
    # a pose on the reverse straight, 0.5 m before its end: on leg 1 it is there ...
    s_q = hi[1] - 0.5
    x, y, h, _ = path.sample(s_q)
    pr = path.project(x, y, h, s_guess=s_q, s_lo=lo[1], s_hi=hi[1])
    assert lo[1] <= pr.s <= hi[1] and abs(pr.s - s_q) < 1e-6
    # ... and on leg 0 (the forward run before the first cusp) it clamps to leg 0's end
    pr0 = path.project(x, y, h + np.pi, s_guess=hi[0], s_lo=lo[0], s_hi=hi[0])
    assert lo[0] <= pr0.s <= hi[0] + 1e-9
    assert st.s.size == 2


def test_resume_mid_row_7_follows_row_7() -> None:
    rows, _ = synthetic_block(n_rows=9, length=(40.0, 44.0))
    br = block_route(rows, order="serpentine", turn="omega", r_min=2.5)
    path = br.path
    row7 = next(s for s, rid in br.segment_rows.items() if rid == "7")
    k7 = np.flatnonzero(path.segment == row7)
    mid = int(k7[k7.size // 2])
    pose = (float(path.x[mid]) + 0.05, float(path.y[mid]), float(path.body_heading[mid]))
    nav = Navigator(path, "proposed", resume=True)
    sim = Kinematic(nav, pose)
    sim.run(10.0)
    log = np.array(sim.log)
    s = log[:, 6]
    assert abs(s[0] - path.s[mid]) < 0.2  # resumed where it stands, not at the start
    assert np.all(path.segment[np.rint(s / path.ds).astype(int)] == row7)  # stays on row 7
    assert s[-1] - s[0] > 7.0  # and drives along it
    assert np.max(np.abs(log[:, 7])) < 0.1
    # facing the other way, it resumes on a neighbouring row driven in that direction
    back = (pose[0], pose[1], float(wrap_angle(pose[2] + np.pi)))
    nav2 = Navigator(path, "proposed", resume=True)
    nav2.add_gnss(0.0, *back, 4, 0.01)
    s_hint = float(nav2.pipeline.s_hint[0])
    rid = br.segment_rows.get(int(path.segment[round(s_hint / path.ds)]))
    assert rid in ("6", "8")
    assert nav2.command(0.0).status == "stop"  # 3.5 m off that row, facing against row 7
    # after a lost estimate (a 5 s gap) it continues where it stopped
    t = sim.run(12.0, t0=10.0)
    s_before = sim.log[-1][6]
    sim.run(t + 5.5, t0=t + 5.0)
    assert abs(sim.log[-1][6] - s_before) < 1.5


def test_geofence_stops_and_latches() -> None:
    rows = [
        Row("1", np.array([[0.0, 0.0], [20.0, 0.0]])),
        Row("2", np.array([[0.0, 3.5], [20.0, 3.5]])),
    ]
    path = block_route(rows, turn="omega", lead_in=1.0).path
    fence = np.array([[-3.0, -3.0], [10.0, -3.0], [10.0, 7.0], [-3.0, 7.0]])
    nav = Navigator(path, "proposed", boundary=fence)
    sim = Kinematic(nav, (-1.0, 0.0, 0.0))
    sim.run(20.0)
    log = np.array(sim.log)
    stopped = np.flatnonzero(log[:, 8] > 0)
    assert stopped.size and log[stopped[0], 1] > 9.0  # stops at the fence (x = 10 m) ...
    assert np.all(log[stopped[0] :, 8] > 0)  # ... for good
    assert np.max(log[:, 1]) < 10.2
    c = nav.command(20.05)
    assert c.status == "stop" and "geofence" in c.reason
    assert ig.REASON_NAMES[ig.REASON_GEOFENCE] == "geofence"


def test_stops_survive_a_route_csv_round_trip(tmp_path: FsPath) -> None:
    from orchardnav.io.route_io import read_route, write_route_csv

    rows, poly = small_block(n=3)
    for turn in ("pivot", "three-point"):
        p = block_route(rows, turn=turn, boundary=poly).path
        write_route_csv(p, tmp_path / "r.csv")
        q, _ = read_route(tmp_path / "r.csv")
        np.testing.assert_array_equal(q.stops.index, p.stops.index)
        np.testing.assert_array_equal(q.direction, p.direction)
        np.testing.assert_allclose(q.stops.heading_out, p.stops.heading_out, atol=1e-12)


# ------------------------------------------------------------------------------ simulator
@pytest.mark.parametrize("turn, margin, n_stops", [("auto", 2.0, 4), ("three-point", 6.0, 4)])
def test_scenario_rows_file_runs_in_the_simulator(
    tmp_path: FsPath, turn: str, margin: float, n_stops: int
) -> None:
    from orchardnav.sim.loop import run_closed_loop
    from orchardnav.sim.scenario import load_scenario

    rows, poly = synthetic_block(n_rows=3, length=(20.0, 22.0), margin=margin)
    write_rows_csv(rows, tmp_path / "rows.csv")
    write_boundary_geojson(poly, tmp_path / "b.geojson")
    (tmp_path / "s.toml").write_text(
        '[route]\nkind = "rows_file"\nfile = "rows.csv"\nboundary = "b.geojson"\n'
        f'order = "serpentine"\nturn = "{turn}"\nr_min = 2.5\n'
    )
    sc = load_scenario(str(tmp_path / "s.toml"))
    res = run_closed_loop(sc, [METHODS["proposed"]], [0], record={0})
    p = res.path
    assert p.geofence is not None and p.stops.s.size == n_stops  # two turns, 2 stops each
    assert np.all(p.stops.pivot) == (turn == "auto")  # 2 m: pivots; three-point: cusps
    tr = res.runs["proposed"].trials[0]
    assert tr.finished and tr.safety.stops == 0
    d = res.runs["proposed"].series[0].data
    a = np.column_stack([d["t"], d["x"], d["y"], d["theta"], d["v_cmd"], d["omega_cmd"]])
    log = np.column_stack([a, d["s_est"], d["e_y_est"], d["status"]])
    assert np.max(np.abs(_true_errors(p, log[d["active"] > 0]))) < 0.25
    if turn == "three-point":
        assert np.sum(d["v_cmd"] < 0) > 20
    (tmp_path / "bad.toml").write_text('[route]\nkind = "rows_file"\n')
    with pytest.raises(UserError):
        load_scenario(str(tmp_path / "bad.toml"))


def test_a_new_path_with_stops_starts_on_its_first_leg() -> None:
    """``Navigator.set_path`` after a route with a pivot, to a second such route that
    starts where the vehicle stands: the second is driven from its first leg (its own
    pivot, to its end), not from the leg the first route ended on."""
    rows = [
        Row("1", np.array([[0.0, 0.0], [12.0, 0.0]])),
        Row("2", np.array([[0.0, 3.5], [12.0, 3.6]])),
    ]
    first = block_route(rows, turn="pivot", r_min=2.5, lead_in=1.0, lead_out=2.0).path
    nav = Navigator(first, METHODS["proposed"])
    x0, y0, h0, _ = (float(v) for v in first.sample(0.0))
    sim = Kinematic(nav, (x0, y0, h0))
    t1 = sim.run(120.0)
    assert t1 < 119.0, "did not reach the end of the first route"
    # the same block turned and moved so that its path starts at the vehicle's pose
    xe, ye, he = sim.pose
    a = he - h0
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])

    def moved(p: np.ndarray) -> np.ndarray:
        return (p - [x0, y0]) @ rot.T + [xe, ye]

    second = block_route(
        [Row(r.id + "b", moved(r.xy)) for r in rows], turn="pivot", r_min=2.5,
        lead_in=1.0, lead_out=2.0,
    ).path  # fmt: skip
    assert second.stops.s.size > 0
    n1 = len(sim.log)
    nav.set_path(second)
    t2 = sim.run(t1 + 120.0, t0=t1 + 0.05)
    assert t2 < t1 + 119.0, "did not reach the end of the second route"
    log = sim.log[n1:]
    assert np.max(np.abs(_true_errors(second, log))) < 0.25
    v, w = np.array(log)[:, 4], np.array(log)[:, 5]
    assert np.sum((v == 0) & (np.abs(w) > 0.1)) > 20  # its pivot: turned in place
    assert abs(wrap_angle(sim.pose[2] - second.heading[-1])) < 0.1


def test_set_path_swaps_a_geofence_from_the_path_and_keeps_one_given() -> None:
    from dataclasses import replace

    from orchardnav.navigation.pipeline import NavigationPipeline
    from orchardnav.paths.routes import straight_route

    def square(c: float, h: float) -> np.ndarray:
        return np.array([[c - h, -h], [c + h, -h], [c + h, h], [c - h, h]])

    a = replace(straight_route(10.0), geofence=square(5.0, 20.0))
    b = replace(straight_route(10.0), geofence=square(5.0, 30.0))
    p = NavigationPipeline(METHODS["proposed"], a, 1)
    np.testing.assert_array_equal(p.boundary, check_polygon(a.geofence, "geofence"))
    p.set_path(b)
    np.testing.assert_array_equal(p.boundary, check_polygon(b.geofence, "geofence"))
    p.set_path(straight_route(10.0))  # no geofence
    assert p.boundary is None
    given = square(0.0, 50.0)
    q = NavigationPipeline(METHODS["proposed"], a, 1, boundary=given)
    q.set_path(b)
    np.testing.assert_array_equal(q.boundary, check_polygon(given, "geofence"))

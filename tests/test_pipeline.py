"""One navigation pipeline: the simulator, the Navigator and replay run the same step."""

import dataclasses

import numpy as np
import pytest

from orchardnav.control.mpc import P_CACHE_SIZE, MpcMemory
from orchardnav.navigation.methods import METHODS, get_methods
from orchardnav.navigation.pipeline import NavigationPipeline
from orchardnav.paths.routes import row_route, straight_route
from orchardnav.runtime import Navigator
from orchardnav.safety.integrity import IntegrityParams
from orchardnav.sensors.measurements import GnssBatch
from orchardnav.sim.loop import pipeline_params, run_closed_loop
from orchardnav.sim.scenario import load_scenario


def _short(name, duration):
    sc = load_scenario(name)
    return dataclasses.replace(sc, sim=dataclasses.replace(sc.sim, duration=duration))


def feed(nav: Navigator, d: dict, k: int):
    """Give the Navigator row k of a recorded series exactly as the loop's pipeline got it."""
    t = float(d["t"][k])
    nav.add_encoders(t, float(d["enc_left"][k]), float(d["enc_right"][k]))
    if d["fix"][k] >= 0:
        nav.add_gnss(
            t,
            float(d["z_x"][k]),
            float(d["z_y"][k]),
            heading=float(d["z_theta"][k]),
            fix=int(d["fix"][k]),
            h_acc=float(d["h_acc"][k]),
            heading_acc=float(d["heading_acc"][k]),
        )
    return nav.command(t)


@pytest.mark.parametrize("method", ["proposed", "baseline", "mpc"])
def test_navigator_fed_the_simulated_sensor_stream_gives_the_simulated_commands(method):
    sc = _short("vineyard", 40.0)
    res = run_closed_loop(sc, get_methods([method]), [3, 4], record={1})
    ser = res.runs[method].series[1]
    d = ser.data
    nav = Navigator(
        res.path,
        method,
        vehicle=sc.vehicle,
        limits=sc.limits,
        integrity=sc.integrity,
        params=pipeline_params(sc),
    )
    n_fix = 0
    for k in range(d["t"].size):
        cmd = feed(nav, d, k)
        n_fix += d["fix"][k] >= 0
        assert cmd.omega_left == pytest.approx(d["u_left"][k], abs=1e-9)
        assert cmd.omega_right == pytest.approx(d["u_right"][k], abs=1e-9)
        est = nav.estimate()
        assert est is not None
        np.testing.assert_allclose(est.pose, [d["x_est"][k], d["y_est"][k], d["theta_est"][k]],
                                   atol=1e-9)  # fmt: skip
        np.testing.assert_allclose(est.mode_probabilities, ser.mode_probs[k], atol=1e-9)
        assert est.covariance[0, 0] == pytest.approx(d["cov_xx"][k], abs=1e-12)
    # it steered (the tuned baseline's soft gains give a track-speed difference of 0.15 rad/s
    # here, the proposed method 1.25 rad/s)
    assert n_fix >= 350 and np.any(np.abs(d["u_left"] - d["u_right"]) > 0.1)


def _drive(navs, offsets, steps=60):
    """Step the navigators interleaved (one after the other each period); their commands."""
    out = [[] for _ in navs]
    for nav, off in zip(navs, offsets, strict=True):
        nav.add_gnss(0.0, 0.0, off, heading=0.0, h_acc=0.01)
    for k in range(1, steps):
        t = 0.05 * k
        for i, (nav, off) in enumerate(zip(navs, offsets, strict=True)):
            nav.add_encoders(t, 6.6, 6.7)
            if k % 2 == 0:
                nav.add_gnss(t, 0.05 * k, off, heading=0.0, h_acc=0.01)
            c = nav.command(t)
            out[i].append((c.omega_left, c.omega_right))
    return out


@pytest.mark.parametrize("method", ["proposed", "mpc"])
def test_two_navigators_on_one_path_command_as_each_alone(method):
    path = row_route(n_rows=2, row_length=20.0)
    offsets = (0.2, -0.3)
    pair = _drive([Navigator(path, method), Navigator(path, method)], offsets)
    solo = [_drive([Navigator(path, method)], (off,))[0] for off in offsets]
    assert pair == solo  # nothing shared between navigators: bit-identical
    assert solo[0] != solo[1]


def test_stop_never_reverses_a_track():
    """A STOP while turning hard gives zero on both tracks at once (no unwinding of the
    yaw rate through its rate limit, which would counter-rotate the tracks)."""
    tight = IntegrityParams(slow_fix_age=0.5, stop_fix_age=1.0)
    nav = Navigator(straight_route(50.0), "proposed", integrity=tight)
    nav.add_gnss(0.0, 0.0, 0.6, heading=0.0, h_acc=0.01)  # 0.6 m left: turn right hard
    u = (0.0, 0.0)
    turning, stopped = [], []
    for k in range(1, 60):  # no more fixes: slow after 0.5 s, stop after 1 s
        t = 0.05 * k
        nav.add_encoders(t, *u)
        c = nav.command(t)
        u = (c.omega_left, c.omega_right)
        (stopped if c.status == "stop" else turning).append(c)
    assert max(abs(c.yaw_rate) for c in turning) > 0.3
    assert turning[-1].omega_left > turning[-1].omega_right  # still turning right at the stop
    assert stopped and stopped[0].reason == "fix age"
    assert all(c.omega_left == 0.0 == c.omega_right == c.yaw_rate for c in stopped)


def test_encoder_check_without_commands_keeps_both_readings_in_a_slow_pivot():
    """Replay (no command issued): a slow pivot turn's readings are the input, unchanged."""
    nav = Navigator(straight_route(50.0), "proposed")
    nav.add_gnss(0.0, 0.0, 0.0, heading=0.0, h_acc=0.01)
    for k in range(1, 100):
        t = 0.05 * k
        assert nav.add_encoders(t, -1.2, 1.2)  # pivot: tracks in opposite directions
        if k % 2 == 0:
            nav.add_gnss(t, 0.0, 0.0, heading=0.0 + 0.0, h_acc=0.01)
    np.testing.assert_array_equal(nav.pipeline.u[0], [-1.2, 1.2])
    assert nav.counters.extra.get("implausible_encoder", 0) == 0


@pytest.mark.slow
def test_mpc_memory_stays_bounded_with_jittering_period_and_speed():
    """10^4 MPC cycles of one navigator's memory, the period jittering by +-4 ms every
    cycle and the speed changing every 20: the solver and the cost-matrix cache (one
    entry per speed seen, 500 speeds, 30x its size) stay bounded."""
    from orchardnav.control.registry import ControlInput
    from orchardnav.control.tracks import CommandLimits
    from orchardnav.vehicle.params import TrackedVehicleParams

    path = straight_route(100.0)
    nav = Navigator(path, "mpc")
    mem = nav.pipeline.memory
    assert isinstance(mem, MpcMemory)
    rng = np.random.default_rng(5)
    veh, lim = TrackedVehicleParams(), CommandLimits()
    proj = path.project(np.array([10.0]), np.array([0.1]), np.array([0.02]))
    w = np.zeros(1)
    v = np.ones(1)
    for k in range(10_000):
        if k % 20 == 0:
            v = np.array([rng.uniform(0.3, 2.0)])
        dt = 0.05 + rng.uniform(-0.004, 0.004)
        inp = ControlInput(np.zeros((1, 3)), proj, path, v, np.full(1, 0.01), w, dt, veh,
                           lim, mem)  # fmt: skip
        w = MpcMemory.command(mem, inp)
        assert np.isfinite(w[0])
    assert len(mem._P_cache) <= P_CACHE_SIZE and len(mem.solvers) == 1
    assert mem.stats["solves"] == 10_000 and mem.stats["failures"] <= 1  # fallback: v kappa


def test_pipeline_batch_rows_are_independent_of_each_other():
    """A vehicle without a fix in the batch does not change the others' commands."""
    path = straight_route(30.0)
    one = NavigationPipeline(METHODS["proposed"], path, 1)
    two = NavigationPipeline(METHODS["proposed"], path, 2)
    for k in range(40):
        t = 0.05 * k
        one.encoders(t, np.array([[6.6, 6.7]]))
        two.encoders(t, np.array([[6.6, 6.7], [1.0, 2.0]]))
        if k % 2 == 0:
            z = np.array([[0.05 * k, 0.1, 0.0]])
            b1 = GnssBatch(z, np.array([4]), np.array([0.01]), np.array([0.003]), np.ones(1, bool))
            b2 = GnssBatch(
                np.vstack([z, [[np.nan, np.nan, np.nan]]]),
                np.array([4, 0]),
                np.array([0.01, np.nan]),
                np.array([0.003, np.nan]),
                np.ones(2, bool),
            )
            one.gnss(t, b1)
            two.gnss(t, b2)
        c1, c2 = one.command(t), two.command(t)
        assert c1.u[0].tolist() == c2.u[0].tolist()
        assert c2.u[1].tolist() == [0.0, 0.0] and not c2.has_estimate[1]


def test_lever_arm_and_heading_offset_move_the_fix_to_the_reference_point():
    """Antenna 0.4 m ahead, 0.1 m left; baseline 1.5 deg off the axis: the filter starts at
    the reference point with the vehicle's heading (closed form)."""
    from orchardnav.navigation.pipeline import PipelineParams

    off = np.radians(1.5)
    params = PipelineParams(lever_arm=(0.4, 0.1), heading_offset=off)
    nav = Navigator(straight_route(30.0), "proposed", params=params)
    th = 0.3
    x, y = 2.0, 1.0  # reference point
    ax = x + 0.4 * np.cos(th) - 0.1 * np.sin(th)
    ay = y + 0.4 * np.sin(th) + 0.1 * np.cos(th)
    nav.add_gnss(0.0, ax, ay, heading=th - off, h_acc=0.01)  # raw = theta - offset
    est = nav.estimate()
    np.testing.assert_allclose(est.pose, [x, y, th], atol=1e-12)


def test_a_mismatched_antenna_is_what_the_navigator_must_be_told():
    """The world's receiver 0.4 m ahead / 0.1 m left, 1.5 deg off: told (scenario
    [antenna]) the navigator tracks as well as with a centred antenna; not told, it
    holds the antenna on the path instead of the vehicle."""
    from orchardnav.sim.scenario import AntennaSpec

    base = _short("straight", 30.0)
    off = float(np.radians(1.5))
    world = dataclasses.replace(
        base, gnss=dataclasses.replace(base.gnss, lever_arm=(0.4, 0.1), heading_offset=off)
    )
    told = dataclasses.replace(world, antenna=AntennaSpec(0.4, 0.1, off))
    # the reference definition: the magnitudes below are for its gains (k_e 5, k_theta 2.5;
    # a tuned k_theta/k_e near 1 lets the heading offset cancel part of the lever arm)
    from orchardnav.navigation.methods import REFERENCE

    m = [REFERENCE["proposed"]]
    rmse = {}
    for name, sc in (("centred", base), ("told", told), ("not told", world)):
        tr = run_closed_loop(sc, m, [100000, 100001]).runs["proposed"].trials
        rmse[name] = float(np.mean([t.lateral.rmse for t in tr]))
    assert rmse["told"] < 1.5 * rmse["centred"] + 0.005
    assert rmse["not told"] > 0.07 and rmse["not told"] > 3 * rmse["told"]

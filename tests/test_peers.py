"""Peer methods: regulated pure pursuit, LTV MPC (OSQP), ekf-robust; the ablation methods."""

import dataclasses

import numpy as np
import pytest

from orchardnav.control.mpc import MpcGains, mpc, mpc_stats
from orchardnav.control.pure_pursuit import PurePursuitGains, lookahead_distance, pure_pursuit
from orchardnav.control.registry import CONTROLLERS, ControlInput
from orchardnav.control.tracks import CommandLimits
from orchardnav.paths.routes import circle_route, straight_route
from orchardnav.sim.loop import run_closed_loop
from orchardnav.sim.methods import ABLATION_NAMES, METHODS, PEER_NAMES, get_methods
from orchardnav.sim.scenario import load_scenario
from orchardnav.vehicle.params import TrackedVehicleParams


def _inp(path, x, y, th, v=1.0, omega_prev=0.0, limits=None):
    x, y, th = np.broadcast_arrays(*(np.atleast_1d(np.asarray(a, float)) for a in (x, y, th)))
    n = x.size
    proj = path.project(x, y, th)
    return ControlInput(
        np.stack([x, y, th], -1),
        proj,
        path,
        np.full(n, v),
        np.full(n, 0.01),
        np.full(n, omega_prev),
        0.05,
        TrackedVehicleParams(),
        limits or CommandLimits(),
    )


def test_peer_controllers_are_registered_and_methods_exist():
    assert {"pure-pursuit", "mpc"} <= set(CONTROLLERS)
    for name in (*PEER_NAMES, *ABLATION_NAMES):
        assert METHODS[name].name == name
    # the peers start from the proposed estimator (each is then tuned on its own: tuned.toml)
    from orchardnav.navigation.methods import REFERENCE

    assert REFERENCE["pure-pursuit"].estimator == REFERENCE["proposed"].estimator
    assert REFERENCE["mpc"].estimator == REFERENCE["proposed"].estimator
    for name in ("pure-pursuit", "mpc"):
        hyp = [h.name for h in METHODS[name].estimator.hypotheses]
        assert hyp == [h.name for h in METHODS["proposed"].estimator.hypotheses]
    robust = METHODS["ekf-robust"].estimator
    assert len(robust.hypotheses) == 1 and robust.gate_prob is not None
    assert robust.noise.fix_aware and robust.reacquire_after is None


def test_ablations_switch_off_exactly_one_part():
    from orchardnav.navigation.methods import METHODS as TUNED_METHODS
    from orchardnav.navigation.methods import REFERENCE

    # each variant is then tuned on its own (tuned.toml); the part stays off
    tm = TUNED_METHODS
    assert len(tm["proposed-no-imm"].estimator.hypotheses) == 1
    assert not tm["proposed-no-ff"].gains.feedforward
    assert tm["proposed-no-preview"].gains.preview_time == 0.0
    assert not tm["proposed-no-dynamic"].gains.dynamic
    assert not tm["proposed-no-slipcomp"].slip_compensation
    METHODS = REFERENCE  # the reference definitions differ from proposed in one part only
    p = METHODS["proposed"]
    assert len(METHODS["proposed-no-imm"].estimator.hypotheses) == 1
    assert METHODS["proposed-no-imm"].estimator.noise == p.estimator.noise
    assert METHODS["proposed-no-imm"].estimator.gate_prob == p.estimator.gate_prob
    assert METHODS["proposed-no-ff"].gains == dataclasses.replace(p.gains, feedforward=False)
    assert METHODS["proposed-no-preview"].gains == dataclasses.replace(p.gains, preview_time=0.0)
    assert METHODS["proposed-no-dynamic"].gains == dataclasses.replace(p.gains, dynamic=False)
    nsc = METHODS["proposed-no-slipcomp"]
    assert not nsc.slip_compensation and nsc.gains == p.gains and nsc.estimator == p.estimator
    for name in ABLATION_NAMES:
        assert METHODS[name].controller == p.controller


def test_lookahead_is_speed_scaled_clamped_and_regulated():
    g = PurePursuitGains(k_la=1.5, l_min=0.5, l_max=3.0, r_reg=4.0)
    ld = lookahead_distance(g, np.array([0.1, 1.0, 5.0]))
    np.testing.assert_allclose(ld, [0.5, 1.5, 3.0])
    reg = lookahead_distance(g, np.array([1.0, 1.0]), kappa_max=np.array([0.0, 1 / 2.0]))
    np.testing.assert_allclose(reg, [1.5, 0.75])  # R 2 m < R_reg 4 m halves it


def test_pure_pursuit_steers_back_to_the_path_and_follows_a_circle():
    path = straight_route(30.0)
    w = pure_pursuit(PurePursuitGains(), _inp(path, [5.0, 5.0, 5.0], [0.3, -0.3, 0.0], 0.0))
    assert w[0] < 0 < w[1] and abs(w[2]) < 1e-9  # left of the path -> turn right
    circ = circle_route(10.0, laps=1.0)
    x, y, h, _ = circ.sample(np.array([5.0]))
    w = pure_pursuit(PurePursuitGains(r_reg=0.0), _inp(circ, x, y, h))
    assert w[0] == pytest.approx(1.0 / 10.0, rel=0.02)  # on an arc pure pursuit is exact


def test_mpc_feedback_feedforward_and_limits():
    path = straight_route(40.0)
    lim = CommandLimits(max_yaw_rate=0.2, max_yaw_accel=2.0)
    w = mpc(MpcGains(), _inp(path, [5.0, 5.0, 5.0], [0.3, -0.3, 0.0], 0.0, limits=lim))
    assert w[0] < 0 < w[1] and abs(w[2]) < 1e-4
    assert np.all(np.abs(w) <= 0.1 + 1e-6)  # |u_0 - omega_prev| <= accel * dt = 0.1
    big = mpc(MpcGains(), _inp(path, [5.0], [1.0], 0.0, omega_prev=-0.19, limits=lim))
    assert -0.2 - 1e-6 <= big[0] < -0.15  # saturated at the yaw-rate limit
    circ = circle_route(10.0, laps=1.0)
    x, y, h, _ = circ.sample(np.array([5.0]))
    w = mpc(MpcGains(), _inp(circ, x, y, h, omega_prev=0.1))
    assert w[0] == pytest.approx(0.1, abs=0.01)  # the feed-forward v kappa
    st = mpc_stats()
    assert st["solves"] >= 5 and st["failures"] == 0 and st["mean_solve_us"] > 0


def test_mpc_command_does_not_depend_on_the_other_vehicles_in_the_batch():
    path = straight_route(40.0)
    alone = mpc(MpcGains(), _inp(path, [5.0], [0.2], [0.05]))
    together = mpc(MpcGains(), _inp(path, [5.0, 7.0, 3.0], [0.2, -0.4, 0.1], [0.05, 0.1, -0.2]))
    assert alone[0] == together[0]  # one OSQP problem per vehicle: bit-identical


def _short(name, duration, **initial):
    sc = load_scenario(name)
    sc = dataclasses.replace(sc, sim=dataclasses.replace(sc.sim, duration=duration))
    if initial:
        sc = dataclasses.replace(sc, initial=dataclasses.replace(sc.initial, **initial))
    return sc


def test_peers_converge_in_closed_loop_and_mpc_is_deterministic():
    sc = _short("straight", 25.0, lateral_offset=0.3, heading_offset=0.0)
    sc = dataclasses.replace(sc, canopy=dataclasses.replace(sc.canopy, zones=(), open_density=0.0))
    names = list(PEER_NAMES)
    res = run_closed_loop(sc, get_methods(names), [0], record={0})
    for n in names:
        d = res.runs[n].series[0].data
        assert abs(d["e_y"][0]) == pytest.approx(0.3, abs=0.02)
        assert np.abs(d["e_y"][d["t"] > 18.0]).max() < 0.05, n
    again = run_closed_loop(sc, get_methods(["mpc"]), [0])
    assert again.runs["mpc"].trials == res.runs["mpc"].trials


def test_peers_and_ablations_run_on_a_short_vineyard():
    sc = _short("vineyard", 12.0)
    names = ["proposed", *ABLATION_NAMES, "ekf-robust"]
    res = run_closed_loop(sc, get_methods(names), [0])
    rm = {n: res.runs[n].trials[0]["lateral"]["rmse"] for n in names}
    assert all(np.isfinite(v) and v < 0.2 for v in rm.values())
    # the slip compensation changes the commands, so the result differs
    assert rm["proposed-no-slipcomp"] != rm["proposed"]

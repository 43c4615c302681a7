"""The compiled kernels (numba) equal the numpy reference on the same inputs.

Inputs include headings near +/- pi, encoder dropouts (NaN), GNSS outages (no epoch, no
fix), missing headings, outliers that the chi-square gate rejects (and re-acquires after
``reacquire_after`` epochs) and fix-type upgrades. States agree to 1e-9; every discrete
outcome (gate decisions, counters, run lengths, fix bookkeeping) is equal. (Bit for bit
where numpy's exp/log are libm's: tests/test_bit_identity.py.)
"""

from __future__ import annotations

import dataclasses
import math
import os
import subprocess
import sys

import numpy as np
import pytest

from orchardnav.errors import UserError
from orchardnav.estimation.tracked import PoseEstimator
from orchardnav.kernels import ENV, backend
from orchardnav.kernels.backends import COMPILED, REFERENCE
from orchardnav.navigation.methods import BASELINE_EKF, PROPOSED_IMM, get_methods
from orchardnav.paths.routes import row_route
from orchardnav.runtime import Navigator
from orchardnav.sensors.measurements import GnssBatch
from orchardnav.sim.loop import run_closed_loop
from orchardnav.sim.scenario import load_scenario
from orchardnav.vehicle.params import TrackedVehicleParams

pytest.importorskip("numba")

#: the two backends by the names of ``ORCHARDNAV_KERNELS``
BACKENDS = {"numpy": REFERENCE, "numba": COMPILED}


def _pair(monkeypatch, config):
    """The same estimator built with the numpy reference and with the compiled kernels."""
    ref = REFERENCE.estimator(PoseEstimator(config, TrackedVehicleParams()))
    fast = COMPILED.estimator(PoseEstimator(config, TrackedVehicleParams()))
    assert getattr(ref, "_compiled", None) is None and fast._compiled is not None
    return ref, fast


def _assert_states(a, b):
    for u, v in zip(a.imm, b.imm, strict=True):
        np.testing.assert_allclose(u, v, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(a.reject_run, b.reject_run)
    np.testing.assert_array_equal(a.last_fix, b.last_fix)


@pytest.mark.slow
@pytest.mark.parametrize("config", [PROPOSED_IMM, BASELINE_EKF], ids=["imm", "ekf"])
@pytest.mark.parametrize("n", [1, 64])
def test_estimator_kernels_equal_the_numpy_reference(monkeypatch, config, n):
    ref, fast = _pair(monkeypatch, config)
    rng = np.random.default_rng(n)
    truth = np.column_stack(
        [rng.normal(0, 5, n), rng.normal(0, 5, n), np.pi - rng.uniform(0, 0.02, n)]
    )
    truth[::2, 2] = -truth[::2, 2]  # half of them just above -pi
    sr, sf = ref.init(truth), fast.init(truth)
    rejected = upgraded = 0
    for k in range(300):
        u = rng.normal(6.7, 1.0, (n, 2))
        u[rng.random(n) < 0.05, 0] = np.nan  # encoder dropout
        sr, sf = ref.predict(sr, u, 0.05), fast.predict(sf, u, 0.05)
        _assert_states(sr, sf)
        truth[:, 2] += rng.normal(0, 0.02, n)  # keeps crossing +/- pi
        if k % 2:
            continue
        xr, _ = ref.fused(sr)
        z = xr + rng.normal(0, [0.02, 0.02, 0.005], (n, 3))
        z[:, 2] = np.arctan2(np.sin(z[:, 2]), np.cos(z[:, 2]))
        jump = rng.random(n) < 0.15  # outliers: gated, then re-acquired when persistent
        z[jump, :2] += 3.0
        z[rng.random(n) < 0.1, 2] += 1.0
        z[rng.random(n) < 0.15, 2] = np.nan  # no heading
        z[rng.random(n) < 0.05, 0] = np.nan  # invalid position
        fix = rng.choice([0, 1, 2, 3, 4, 4, 4], n)
        fix[(k // 20) % 2 == 0] = fix.max()
        h_acc = np.where(rng.random(n) < 0.1, np.nan, 0.01 * fix + 0.005)
        arrived = rng.random(n) < (0.0 if 100 <= k < 140 else 0.85)  # an outage
        b = GnssBatch(z, fix, h_acc, np.full(n, 0.004), arrived)
        upgraded += int(np.sum(arrived & (fix > sr.last_fix) & (sr.last_fix < 4)))
        sr, cr = ref.update(sr, b)
        sf, cf = fast.update(sf, b)
        _assert_states(sr, sf)
        for u_, v_ in zip(cr[:3], cf[:3], strict=True):
            np.testing.assert_array_equal(u_, v_)
        np.testing.assert_allclose(cr.nis, cf.nis, rtol=1e-9, atol=1e-9)  # NaN where unused
        np.testing.assert_array_equal(cr.dof, cf.dof)
        rejected += int(np.sum(cr.rejected_position) + np.sum(cr.rejected_heading))
        for u_, v_ in zip(ref.fused(sr), fast.fused(sf), strict=True):
            np.testing.assert_allclose(u_, v_, rtol=0, atol=1e-9)
    assert np.all(np.isfinite(sf.imm.P))
    if config.gate_prob is not None:
        assert rejected > 0 and upgraded > 0  # the gate and the inflation were exercised


def test_kernel_selection_by_environment(monkeypatch):
    monkeypatch.setenv(ENV, "numpy")
    assert backend() == "numpy"
    monkeypatch.setenv(ENV, "numba")
    assert backend() == "numba"
    monkeypatch.setenv(ENV, "fortran")
    with pytest.raises(UserError, match=ENV):
        backend()


def _navigator_run(monkeypatch, kind: str):
    monkeypatch.setenv(ENV, kind)
    nav = Navigator(row_route())
    rng = np.random.default_rng(5)
    out = []
    for k in range(400):
        t = 0.05 * k
        nav.add_encoders(t, 6.6 + rng.normal(0, 0.05), 6.7 + rng.normal(0, 0.05))
        if k % 2 == 0 and not 200 <= k < 240:  # a 2 s outage
            nav.add_gnss(t, 0.05 * k, 0.1 + rng.normal(0, 0.01), heading=0.0, h_acc=0.01)
        c = nav.command(t)
        est = nav.estimate()
        out.append((c.omega_left, c.omega_right, *est.pose, *est.mode_probabilities))
    return np.array(out)


@pytest.mark.slow
def test_navigator_cycle_is_the_same_with_both_kernels(monkeypatch):
    a = _navigator_run(monkeypatch, "numpy")
    b = _navigator_run(monkeypatch, "numba")
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)


def _same(a, b, where=""):
    """Equal structure and discrete values, floats to rel 1e-9 (dicts, sequences, dataclasses)."""
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        a, b = dataclasses.asdict(a), dataclasses.asdict(b)
    if isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for k in a:
            _same(a[k], b[k], f"{where}.{k}")
    elif isinstance(a, list | tuple):
        assert len(a) == len(b), where
        for i, (u, v) in enumerate(zip(a, b, strict=True)):
            _same(u, v, f"{where}[{i}]")
    elif isinstance(a, float) and not isinstance(a, bool):
        assert math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12) or (a != a and b != b), where
    else:
        assert a == b, where


def test_closed_loop_summaries_are_the_same_with_both_kernels(monkeypatch):
    sc = load_scenario("vineyard")
    sc = dataclasses.replace(sc, sim=dataclasses.replace(sc.sim, duration=30.0))
    res = {}
    for kind in ("numpy", "numba"):
        monkeypatch.setenv(ENV, kind)
        r = run_closed_loop(sc, get_methods(["proposed", "baseline"]), [0, 1, 2])
        res[kind] = {m: run.trials for m, run in r.runs.items()}
    _same(res["numpy"], res["numba"])


def _projections(path, rng, steps):
    path = steps.path(path)
    n = 2000
    s = rng.uniform(-5.0, path.length + 5.0, n)  # beyond both ends too
    x, y, h, _ = path.sample(s)
    x = x + rng.normal(0, 0.5, n)
    y = y + rng.normal(0, 0.5, n)
    x[:50] += rng.normal(0, 20, 50)  # far from the window: the global fallback
    th = h + rng.normal(0, 0.3, n)
    th[:20] = np.pi  # e_theta near +/- pi
    sg = s + rng.normal(0, 0.5, n)
    sg[::17] = np.nan  # no hint: global search
    lo, hi = np.full(n, 100.0), np.full(n, 200.0)
    return [
        path.project(x, y, th, s_guess=sg, window_back=1.0, window_ahead=2.0),
        path.project(x, y, th),
        path.project(x, y, th, s_guess=sg, s_lo=lo, s_hi=hi),
        path.project(x[0], y[0], th[0], s_guess=sg[0]),
        path.project(x.reshape(40, 50), y.reshape(40, 50), th.reshape(40, 50), s_guess=0.0),
        path.curvature_ahead(s, np.abs(x) % 3.0),
        steps.curvature_speed_limit(np.abs(y) % 2.0, path, s, 0.6),
    ]


@pytest.mark.parametrize("route", ["row", "reverse"])
def test_path_kernels_equal_the_numpy_reference(monkeypatch, route, reverse_route):
    path = row_route() if route == "row" else reverse_route
    out = {}
    for kind in ("numpy", "numba"):
        out[kind] = _projections(path, np.random.default_rng(7), BACKENDS[kind])
    for a, b in zip(out["numpy"], out["numba"], strict=True):
        if isinstance(a, tuple):
            for f in a._fields:
                u, v = getattr(a, f), getattr(b, f)
                assert np.shape(u) == np.shape(v) and np.asarray(u).dtype == np.asarray(v).dtype
                np.testing.assert_allclose(u, v, rtol=0, atol=1e-9, err_msg=f)
        else:
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


@pytest.mark.parametrize("shape", ["rows", "along-y", "circle", "reverse"])
def test_global_sweep_finds_the_kd_trees_nearest_sample(shape, reverse_route):
    """``path_nb.nearest_sweep`` (the compiled global search) returns the KD tree's sample
    and distance, exactly, near the path, far from it and outside its extent; where two
    samples are equally near (the reverse route's samples lie on each other) it says so
    (the callers then take the KD tree's choice)."""
    pytest.importorskip("numba")
    from orchardnav.kernels import path_nb
    from orchardnav.kernels.paths import sweep
    from orchardnav.paths.path import Path
    from orchardnav.paths.routes import circle_route

    if shape == "rows":
        path = row_route()
    elif shape == "circle":
        path = circle_route(8.0)
    elif shape == "reverse":
        path = reverse_route
    else:  # a row along y: sorted by y
        y = np.arange(0.0, 60.0 + 1e-9, 0.05)
        path = Path.from_waypoints(np.column_stack([np.full(2, 3.0), y[[0, -1]]]), ds=0.05)
    rng = np.random.default_rng(3)
    s = rng.uniform(0.0, path.length, 3000)
    x, y, _, _ = path.sample(s)
    scale = np.repeat([0.01, 0.5, 3.0, 40.0], 750)  # on the path ... far outside it
    qx, qy = x + rng.normal(0, 1, 3000) * scale, y + rng.normal(0, 1, 3000) * scale
    gd, gi = path._tree.query(np.column_stack([qx, qy]))
    ties = 0
    for k in range(qx.size):
        i, d, tie = path_nb.nearest_sweep(*sweep(path), float(qx[k]), float(qy[k]))
        assert d == gd[k] and (i == gi[k] or tie), k
        ties += tie
    assert (ties > 1000) if shape == "reverse" else (ties < 5)
    assert path_nb.nearest_sweep(*sweep(path), np.nan, 0.0)[0] == -1


def test_global_search_asks_the_kd_tree_only_for_ties(reverse_route):
    """``Path.project`` without a hint (the compiled twin) builds no KD tree where the
    nearest sample is unique, and takes the tree's choice where samples tie (the reverse
    route lies on itself); a non-finite query still raises the tree's error."""
    pytest.importorskip("numba")
    path = COMPILED.path(row_route())
    r = path.project(np.array([3.0, 50.0]), np.array([0.2, -7.0]), np.zeros(2))
    assert "_tree" not in path.__dict__
    gi = path._tree.query([[3.0, 0.2], [50.0, -7.0]])[1]
    assert np.array_equal(r.index, gi)
    x, y, h, _ = reverse_route.sample(np.linspace(0.0, reverse_route.length, 40))
    r = COMPILED.path(reverse_route).project(x, y, h)
    assert "_tree" in reverse_route.__dict__
    assert np.array_equal(r.index, reverse_route._tree.query(np.column_stack([x, y]))[1])
    with pytest.raises(ValueError, match="finite"):
        COMPILED.path(row_route()).project(np.array([np.nan]), np.array([0.0]), np.array([0.0]))


_JH_COMPARE = """
import numpy as np
from orchardnav.kernels import world_nb
from orchardnav.kernels.world import JH_BUCKETS, bucket_index
from orchardnav.world.terramechanics import jh_inverse, jh_table

tab_f, tab_x = jh_table()
tab_b = bucket_index(tab_f)
edges = np.arange(JH_BUCKETS + 1) / JH_BUCKETS
rng = np.random.default_rng(11)
rho = np.concatenate([
    rng.uniform(0.0, 1.0, 20000), 10.0 ** rng.uniform(-9, 0, 20000), tab_f,
    np.nextafter(tab_f, 1.0), np.nextafter(tab_f, -1.0), edges, np.nextafter(edges, 0.0),
    [0.0, -0.0, -1.0, 1.0, 2.0, np.inf, -np.inf, np.nan, 5e-324],
])
got = np.array([world_nb._inverse(r, tab_f, tab_x, tab_b) for r in rho])
ref = jh_inverse(rho)
same = (got == ref) | (np.isnan(got) & np.isnan(ref))
print(rho.size, int((~same).sum()))
"""


def test_janosi_hanamoto_inverse_kernel_equals_the_reference():
    """The compiled inverse (the table's bucket index, then a bisection inside the bucket)
    gives ``jh_inverse``'s bits: random and log-spaced fractions, the table's own values
    and their neighbours, the bucket edges, both ends, beyond them and NaN. Compared in a
    subprocess whose numpy calls libm's exp, as the kernel does (tests/cpu_features.py:
    the reference's Newton step differs in the last bit with numpy's AVX-512 exp)."""
    pytest.importorskip("numba")
    from cpu_features import libm_env
    from orchardnav.kernels.world import JH_BUCKETS, bucket_index
    from orchardnav.world.terramechanics import jh_table

    tab_f, _ = jh_table()
    tab_b = bucket_index(tab_f)
    assert tab_b.shape == (JH_BUCKETS + 1,) and np.all(np.diff(tab_b) >= 0)
    edges = np.arange(JH_BUCKETS + 1) / JH_BUCKETS
    assert np.all(tab_f[tab_b] <= edges)
    inner = tab_b < tab_f.size - 1  # the last index at or below each edge:
    assert np.all(tab_f[tab_b[inner] + 1] > edges[inner])
    out = subprocess.run(
        [sys.executable, "-c", _JH_COMPARE], env=libm_env(), capture_output=True, text=True,
        timeout=600, check=False,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-2000:]
    n, unequal = map(int, out.stdout.split())
    assert n > 50000 and unequal == 0
    with pytest.raises(ValueError, match="increase"):
        bucket_index(np.array([0.0, 0.5, 0.5, 0.7]))


def test_world_slip_kernel_equals_the_numpy_reference(monkeypatch):

    rng = np.random.default_rng(0)
    b, k = 300, 5
    v, w = rng.normal(1, 0.5, (b, k)), rng.normal(0, 0.5, (b, k))
    v[0, 0], w[0] = 0.0, 0.0  # standing, straight
    v[1], w[2] = 50.0, 5.0  # the tracks spin, a pivot
    soil = np.abs(rng.normal([5, 30, 0.02, 0.05, 0.6], [3, 5, 0.01, 0.02, 0.1], (b, 1, 5)))
    args = (
        v, w, rng.normal(0, 2, (b, k)), rng.normal(0, 0.1, (b, 1)), rng.normal(0, 0.1, (b, 1)),
        soil, np.exp(rng.normal(0, 0.3, (b, 1, 2))),
    )  # fmt: skip
    kw = dict(mass=1500.0, gauge=0.9, contact_length=1.2, track_width=0.25, cg_height=0.6)
    out = {}
    for kind in ("numpy", "numba"):
        out[kind] = BACKENDS[kind].slip_from_physics(*args, **kw, cos_slope=0.99)
    assert out["numba"].shape == (b, k, 3)
    np.testing.assert_allclose(out["numpy"], out["numba"], rtol=0, atol=1e-12)
    assert np.any(np.abs(out["numpy"][..., :2]) == 0.95)  # the spin branch was taken


@pytest.mark.parametrize("slope_deg", [0.0, 6.0])
def test_world_step_kernel_equals_the_numpy_reference(monkeypatch, slope_deg):
    """One control period of the world (OU noise, soil patches, actuator with and without
    the rate limit, slip, kinematics) over 300 periods, headings crossing +/- pi."""
    from orchardnav.world import truth

    sc = load_scenario("vineyard")
    tp = dataclasses.replace(sc.terrain, side_slope_deg=slope_deg, downhill_yaw_deg=30.0)
    terrain = truth.Terrain(tp, sc.canopy)
    assert terrain.n_patches == 4
    rng = np.random.default_rng(3)
    b = 200
    pose = np.column_stack(  # some of them inside the soil patches
        [rng.uniform(10, 120, b), rng.uniform(-2, 13, b), np.pi - rng.uniform(0, 0.01, b)]
    )
    pose[::2, 2] *= -1.0
    soil = terrain.draw_trial(rng.random((b, terrain.n_uniform)))
    world = {k: truth.init_world(pose, soil) for k in ("numpy", "numba")}
    vehicle = TrackedVehicleParams()
    binds = 0
    for k in range(300):
        w0 = world["numpy"]
        target = rng.normal(6.7, 2.0, (b, 2)) + rng.normal(0, 3.0, (b, 1)) * [[-1, 1]]
        hold = rng.random(b) < 0.5  # close to the current speed: the closed form
        target[hold] = w0.omega[hold] + rng.normal(0, 0.1, (hold.sum(), 2))
        target[rng.random(b) < 0.05, 0] = np.nan  # no command: zero
        target[:5] = 200.0  # beyond the sprocket speed limit: saturated
        normals = rng.normal(size=(b, truth.N_NORMAL))
        lag = 1.0 - np.exp(-0.01 / vehicle.actuator_tau)
        w_max = vehicle.max_sprocket_speed
        t_ok = np.clip(np.nan_to_num(target), -w_max, w_max)
        big = lag * np.abs(t_ok - w0.omega) > vehicle.max_sprocket_accel * 0.01
        binds += int(np.sum(np.any(big, axis=1)))
        slip = {}
        for kind in ("numpy", "numba"):
            world[kind], slip[kind] = BACKENDS[kind].advance(
                world[kind], target, 0.05, 5, normals, terrain, vehicle
            )
        for f in truth.WorldState._fields:
            u, v = getattr(world["numpy"], f), getattr(world["numba"], f)
            np.testing.assert_allclose(u, v, rtol=0, atol=1e-9, err_msg=f"{f} period {k}")
        np.testing.assert_allclose(slip["numpy"], slip["numba"], rtol=0, atol=1e-9)
    th = world["numpy"].pose[:, 2]
    assert np.all(np.abs(th) <= np.pi) and np.any(np.abs(th) > 3.0)
    assert 0 < binds < 300 * b  # both actuator branches were taken


def test_integrity_kernel_equals_the_numpy_reference(monkeypatch):
    """Statuses and reasons identical over 400 steps (hysteresis, NaN inputs, fix ages)."""
    from orchardnav.safety import integrity as ig

    rng = np.random.default_rng(5)
    n, p = 300, ig.IntegrityParams()
    state = {k: ig.init_integrity(n) for k in ("numpy", "numba")}
    seen = set()
    for k in range(400):
        t = np.full(n, 0.05 * k)
        t[::7] = 0.0  # vehicles that do not run: t = 0 (as the pipeline passes them)
        sig = np.abs(rng.normal(0.05, 0.04, n))
        sig[rng.random(n) < 0.05] = np.nan  # no estimate
        fix = rng.random(n) < (0.0 if 100 <= k < 250 else 0.8)  # an outage: the age grows
        e_y, e_th = rng.normal(0, 0.6, n), rng.normal(0, 0.7, n)
        e_y[rng.random(n) < 0.03] = np.nan
        e_th[rng.random(n) < 0.03] = np.nan
        for kind in ("numpy", "numba"):
            state[kind] = BACKENDS[kind].integrity_step(state[kind], t, sig, fix, e_y, e_th, p)
        a, b = state["numpy"], state["numba"]
        np.testing.assert_array_equal(a.status, b.status)
        np.testing.assert_array_equal(a.reason, b.reason)
        np.testing.assert_array_equal(a.t_last_fix, b.t_last_fix)
        assert a.status.dtype == b.status.dtype and a.reason.dtype == b.reason.dtype
        seen |= set(a.reason.tolist())
    assert {ig.REASON_SIGMA, ig.REASON_FIX_AGE, ig.REASON_OFF_PATH} <= seen
    assert any(r & ig.REASON_HEADING for r in seen)


def test_drive_model_kernel_equals_the_numpy_reference(monkeypatch):
    """The encoder check's drive model: constant commands (closed form), commands taking
    effect inside the interval (stepped), no command yet, non-finite and saturated ones."""
    from orchardnav.navigation.pipeline import NavigationPipeline

    rng = np.random.default_rng(6)
    n = 400
    pipes = {}
    for kind in ("numpy", "numba"):
        monkeypatch.setenv(ENV, kind)
        pipes[kind] = NavigationPipeline(get_methods(["proposed"])[0], row_route(), n)
    changed = 0
    for k in range(60):
        t0 = 0.05 * k + rng.normal(0, 0.002, n)
        t1 = t0 + rng.choice([0.05, 0.05, 0.049, 0.1, 0.013], n)
        cmd_t = t0[:, None] - 0.05 * np.arange(3, -1, -1)[None, :] + rng.normal(0, 0.02, (n, 4))
        cmd_t[rng.random(n) < 0.1, :2] = np.nan  # fewer commands issued yet
        cmd_u = rng.normal(6.7, 4.0, (n, 4, 2))
        cmd_u[rng.random(n) < 0.05, 3, 0] = np.nan
        cmd_u[:3] = 40.0  # beyond max_speed
        sel = rng.random(n) < 0.8
        eff = cmd_t + 0.05
        changed += int(np.sum(sel & np.any((eff > t0[:, None]) & (eff < t1[:, None]), axis=1)))
        out = {}
        for kind, pipe in pipes.items():
            monkeypatch.setenv(ENV, kind)
            pipe.cmd_t, pipe.cmd_u = cmd_t.copy(), cmd_u.copy()
            pipe.drive[:3] = 19.9  # reaches the saturated command
            out[kind] = pipe._drive_expected(t0, t1, sel)
        np.testing.assert_allclose(out["numpy"], out["numba"], rtol=0, atol=1e-9)
        np.testing.assert_allclose(pipes["numpy"].drive, pipes["numba"].drive, rtol=0, atol=1e-9)
    assert 0 < changed < 60 * n  # both branches taken
    assert np.all(pipes["numpy"].drive[:3] == 20.0)  # saturated


@pytest.mark.parametrize("start_fix", ["rtk_fixed", "none"])
def test_gnss_receiver_kernel_equals_the_numpy_reference(monkeypatch, start_fix):
    """Receiver epochs under varying canopy: the fix chain, biases, heading dropouts,
    multipath, forced outages (all / heading only), lever arm and heading offset near pi."""
    from orchardnav.sensors import gnss as gn

    p = gn.GnssParams(
        lever_arm=(0.4, -0.2), heading_offset=3.1, start_fix=start_fix,
        outages=(gn.Outage(5.0, 8.0, "all"), gn.Outage(12.0, 14.0, "heading")),
        multipath_prob=(0.05, 0.1),
    )  # fmt: skip
    rng = np.random.default_rng(8)
    b = 300
    state = {k: gn.init_state(p, rng.normal(size=(b, gn.N_INITIAL))) for k in ("numpy",)}
    state["numba"] = state["numpy"]
    fixes, jumps = set(), 0
    for k in range(200):
        t = 0.1 * k
        pose = np.column_stack(
            [rng.normal(0, 50, b), rng.normal(0, 50, b), rng.uniform(-np.pi, np.pi, b)]
        )
        dens = np.clip(rng.normal(0.5, 0.4, b), 0.0, 1.0)
        nrm, uni = rng.normal(size=(b, gn.N_NORMAL)), rng.random((b, gn.N_UNIFORM))
        out = {}
        for kind in ("numpy", "numba"):
            out[kind] = BACKENDS[kind].gnss_epoch(state[kind], pose, dens, t, nrm, uni, p)
            state[kind] = out[kind][0]
        (sa, ba), (sb, bb) = out["numpy"], out["numba"]
        np.testing.assert_array_equal(sa.fix, sb.fix)
        np.testing.assert_array_equal(sa.heading_ok, sb.heading_ok)
        assert sa.fix.dtype == sb.fix.dtype and ba.fix.dtype == bb.fix.dtype
        for u, v in zip((*sa[1:3], *ba), (*sb[1:3], *bb), strict=True):
            np.testing.assert_allclose(u, v, rtol=0, atol=1e-9)
        fixes |= set(sa.fix.tolist())
        jumps += int(np.sum(uni[:, 2] < np.clip(0.05 + 0.1 * dens, 0, 1)))
        if 5.0 <= t <= 8.0:
            assert np.all(sa.fix == 0) and np.all(np.isnan(ba.z))
        if 12.0 <= t <= 14.0:
            assert np.all(np.isnan(ba.z[:, 2]))
    assert fixes == {0, 2, 3, 4} and jumps > 0


def test_kernel_constants_follow_the_parameter_objects(monkeypatch):
    """The world and receiver kernels keep their constant arguments per parameter object
    (found by identity): two vehicles, terrains and receivers used in turn each give the
    numpy reference's step, and equal parameters in a new object give the same numbers."""
    from orchardnav.sensors import gnss as gn
    from orchardnav.world import truth

    sc = load_scenario("vineyard")
    terrains = [
        truth.Terrain(sc.terrain, sc.canopy),
        truth.Terrain(dataclasses.replace(sc.terrain, side_slope_deg=8.0), sc.canopy),
    ]
    vehicles = [TrackedVehicleParams(), TrackedVehicleParams(actuator_tau=0.3, mass=2400.0)]
    receivers = [gn.GnssParams(), gn.GnssParams(lever_arm=(0.5, 0.1), sigma_fixed=0.03)]
    rng = np.random.default_rng(12)
    b = 40
    pose = np.column_stack([rng.uniform(10, 120, b), rng.uniform(-2, 13, b), rng.normal(0, 1, b)])
    world = truth.init_world(pose, terrains[0].draw_trial(rng.random((b, terrains[0].n_uniform))))
    gstate = gn.init_state(receivers[0], rng.normal(size=(b, gn.N_INITIAL)))
    target = rng.normal(6.7, 1.0, (b, 2))
    seen = {}
    for k in range(8):
        i = k % 2
        if k >= 4:  # equal parameters, new objects
            vehicles[i] = dataclasses.replace(vehicles[i])
            receivers[i] = dataclasses.replace(receivers[i])
        normals = rng.normal(size=(b, truth.N_NORMAL))
        nrm, uni = rng.normal(size=(b, gn.N_NORMAL)), rng.random((b, gn.N_UNIFORM))
        dens = rng.uniform(0, 1, b)
        out = {}
        for kind in ("numpy", "numba"):
            steps = BACKENDS[kind]
            w, slip = steps.advance(world, target, 0.05, 5, normals, terrains[i], vehicles[i])
            _, batch = steps.gnss_epoch(gstate, pose, dens, 0.1 * k, nrm, uni, receivers[i])
            out[kind] = (w.pose, w.omega, slip, batch.z, batch.h_acc)
        for u, v in zip(out["numpy"], out["numba"], strict=True):
            np.testing.assert_allclose(u, v, rtol=0, atol=1e-9, equal_nan=True)
        seen.setdefault(i, []).append(out["numba"])
    # the two parameter sets give different steps: a mixed-up cache entry would show above
    assert not np.array_equal(seen[0][0][0], seen[1][0][0])
    assert not np.array_equal(seen[0][0][3], seen[1][0][3], equal_nan=True)


def test_track_command_kernel_equals_the_numpy_reference(monkeypatch):
    """The end of a command: yaw-rate limits, stopped vehicles, reverse legs, pivots, slip
    compensation (NaN and beyond the cap), saturation, the command history of the active
    vehicles; and the integrity speed factor and the mode-weighted slip it uses."""
    from orchardnav.navigation.pipeline import NavigationPipeline
    from orchardnav.safety import integrity as ig

    rng = np.random.default_rng(9)
    n = 500
    pipes = {}
    for kind in ("numpy", "numba"):
        monkeypatch.setenv(ENV, kind)
        pipes[kind] = NavigationPipeline(get_methods(["proposed"])[0], row_route(), n)
        pipes[kind].state = pipes[kind].estimator.init(rng.normal(0, 1, (n, 3)))
    mu = rng.dirichlet(np.ones(3), n)
    for p in pipes.values():
        p.state = p.state._replace(imm=p.state.imm._replace(mu=mu))
    for k in range(50):
        w = rng.normal(0, 0.6, n)
        v = np.where(rng.random(n) < 0.2, 0.0, rng.normal(1.0, 0.5, n))
        pivot_go = rng.random(n) < 0.1
        dirn = np.where(rng.random(n) < 0.3, -1.0, 1.0)
        act = rng.random(n) < 0.9
        t = np.full(n, 0.05 * k)
        u_held = rng.normal(6.7, 3.0, (n, 2))
        u_held[:20] *= 10.0  # large slip estimates: beyond the compensation's cap
        u_held[20:25] = np.nan  # a NaN slip estimate: not compensated
        v[:10] = 5.0  # beyond the sprocket speed limit
        status = rng.choice([ig.GO, ig.SLOW, ig.STOP], n)
        out = {}
        for kind, p in pipes.items():
            monkeypatch.setenv(ENV, kind)
            p.u = u_held.copy()
            slip = p.estimator.slip(p.state, p.u)
            fac = BACKENDS[kind].speed_factor(status, p.integrity)
            res = p._track_command(w, v * fac, pivot_go, dirn, slip, act, t, 0.05)
            out[kind] = (slip, fac, *res, p.omega_prev, p.t_cmd, p.cmd_t, p.cmd_u)
        for a, b in zip(out["numpy"], out["numba"], strict=True):
            assert a.shape == b.shape and a.dtype == b.dtype
            np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)
    u = out["numpy"][2]
    assert np.all(np.isnan(out["numpy"][0][20:25]))
    assert np.any(u == 0.0) and np.any(np.abs(u) == 20.0) and np.any(u < 0)


@pytest.mark.parametrize("dynamic", [True, False])
def test_stanley_kernel_equals_the_numpy_reference(monkeypatch, dynamic):
    from orchardnav.control.stanley import ImprovedStanleyGains, improved_stanley

    rng = np.random.default_rng(4)
    n = 500
    e_y, e_th = rng.normal(0, 0.5, n), rng.uniform(-np.pi, np.pi, n)
    v, ka, sig = rng.normal(1, 0.8, n), rng.normal(0, 0.3, n), np.abs(rng.normal(0, 0.1, n))
    e_y[:5], e_th[5:10], v[10:15], sig[15:20] = np.nan, np.inf, 0.0, np.nan  # non-finite
    g = ImprovedStanleyGains(k_e=5.0, k_theta=2.5, dynamic=dynamic)
    out = {}
    for kind in ("numpy", "numba"):
        steer = BACKENDS[kind].improved_stanley
        assert (steer is improved_stanley) == (kind == "numpy")
        out[kind] = (
            steer(e_y, e_th, v, ka, g, 1.2, sig),
            steer(e_y, e_th, v, ka, g, 1.2),
            steer(0.1, 0.0, 1.0, 0.0, g, 1.2, 0.02),
        )
    for a, b in zip(out["numpy"], out["numba"], strict=True):
        assert np.shape(a) == np.shape(b)
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


def _pipeline_events(monkeypatch, kind: str, method: str, n: int = 48):
    """A batched pipeline fed encoders, GNSS and commands with every kind of bad input:
    NaN readings and times, duplicates, out-of-order and slightly late epochs, outages,
    a gap longer than ``max_gap``, outliers (gated, then re-acquired 5 m off the path:
    the projection's global search), implausible encoder sides, inactive vehicles."""
    from orchardnav.kernels import command as kc
    from orchardnav.navigation.pipeline import NavigationPipeline

    monkeypatch.setenv(ENV, kind)
    path = row_route()
    meth = get_methods([method.removesuffix("-damped")])[0]
    if method.endswith("-damped"):  # Hoffmann's yaw-rate damping on
        meth = dataclasses.replace(
            meth, gains=dataclasses.replace(meth.gains, k_yaw_damping=0.3)
        )  # fmt: skip
    pipe = NavigationPipeline(meth, path, n)
    rng = np.random.default_rng(11)
    s0 = rng.uniform(0.0, 20.0, n)
    calls = {"compiled": 0, "searched": 0}
    orig = kc.CompiledCommand.__call__

    def counted(self, *a):
        res = orig(self, *a)
        calls["compiled"] += res is not None  # None: predict first, then called again
        return res

    class Tree:  # the path's KD tree, counting the global searches
        def __init__(self, tree):
            self.tree = tree

        def query(self, *a, **kw):
            calls["searched"] += 1
            return self.tree.query(*a, **kw)

    path.__dict__["_tree"] = Tree(path._tree)
    monkeypatch.setattr(kc.CompiledCommand, "__call__", counted)
    out = []
    t_prev = np.full(n, -1.0)
    for k in range(400):
        t = np.full(n, 0.05 * k)
        x, y, h, _ = path.sample(s0 + 0.05 * k)
        gap = (np.arange(n) < 4) & (100 <= k < 150)  # 2.5 s without inputs: a time jump
        u = rng.normal(6.7, 0.05, (n, 2))
        u[rng.random(n) < 0.05, 0] = np.nan
        u[rng.random(n) < 0.03, 1] += 5.0  # one implausible side
        te = t.copy()
        te[rng.random(n) < 0.03] = np.nan
        dup = rng.random(n) < 0.03
        te[dup] = t_prev[dup]  # duplicate (or, at the start, out of order)
        te[rng.random(n) < 0.02] -= 0.12  # out of order
        t_prev = t.copy()
        pipe.encoders(te, u, ~gap & (rng.random(n) < 0.95))
        if k % 2 == 0:
            z = np.column_stack([x, y, h]) + rng.normal(0, [0.02, 0.02, 0.005], (n, 3))
            z[:, 2] = np.arctan2(np.sin(z[:, 2]), np.cos(z[:, 2]))
            z[rng.random(n) < 0.1, :2] += 3.0  # outliers
            z[rng.random(n) < 0.15, 2] = np.nan
            if k >= 200:
                z[30:33, 1] += 5.0  # persistent: re-acquired off the path
            tg = t.copy()
            tg[rng.random(n) < 0.05] -= 0.03  # slightly late
            tg[rng.random(n) < 0.02] = np.nan
            arrived = ~gap & (rng.random(n) < 0.85)
            arrived[10:20] &= not 60 <= k < 80  # an outage
            fix = rng.choice([1, 2, 4, 4, 4], n)
            b = GnssBatch(z, fix, np.full(n, 0.01), np.full(n, 0.004), arrived)
            pipe.gnss(tg, b)
        c = pipe.command(t, active=~gap & (rng.random(n) < 0.95))
        xf, Pf = pipe.fused()
        # copies: the compiled events update the pipeline's arrays in place
        out.append(tuple(np.array(a) for a in (
            *c[:3], *c.proj, *c[4:], xf, Pf, pipe.t_filter, pipe.t_enc, pipe.t_gnss, pipe.u,
            pipe.s_hint, pipe.s_last, pipe.drive, pipe.cmd_t, pipe.cmd_u, *pipe.integ,
            pipe.fix_used, pipe.has_estimate, pipe.last_nis, pipe.last_dof,
        )))  # fmt: skip
    monkeypatch.setattr(kc.CompiledCommand, "__call__", orig)
    return out, {k: v.copy() for k, v in pipe.counters.items()}, calls


@pytest.mark.parametrize(
    "method", ["proposed", "baseline", "baseline-damped", "baseline-centre"]
)  # fmt: skip
def test_pipeline_events_and_command_kernels_equal_the_numpy_reference(monkeypatch, method):
    """The compiled events (``pipeline_nb.encoder_event``, ``gnss_event``, ``gnss_masks``)
    and the compiled command (``kernels.command``: improved and front-axle Stanley) give
    the reference's commands, projections, estimates, state and counters."""
    ref, c_ref, calls_ref = _pipeline_events(monkeypatch, "numpy", method)
    fast, c_fast, calls = _pipeline_events(monkeypatch, "numba", method)
    # the reference's global searches are the KD tree's (287 queries with proposed); the
    # kernels' the sweep (the same samples: test_global_sweep_finds_the_kd_trees_nearest_
    # sample), the KD tree only for a start without a hint (its heading from the path: 4)
    assert calls_ref["compiled"] == 0 and calls_ref["searched"] > 100
    assert calls["searched"] < 10
    if method != "baseline-centre":  # every command compiled, global searches included
        assert calls["compiled"] == 400
    else:  # plain Stanley: the general path
        assert calls["compiled"] == 0
    assert c_ref.keys() == c_fast.keys()
    for name, v in c_fast.items():
        np.testing.assert_array_equal(c_ref[name], v, err_msg=name)
        unused = ("gated_position", "gated_heading", "implausible_encoder")  # baseline's EKF
        no_gyro = name == "gated_gyro"  # none of these methods has a gyro (test_gyro.py)
        assert v.sum() > 0 or no_gyro or ("baseline" in method and name in unused), name
    for k, (a_row, b_row) in enumerate(zip(ref, fast, strict=True)):
        for i, (a, b) in enumerate(zip(a_row, b_row, strict=True)):
            a, b = np.asarray(a), np.asarray(b)
            assert a.shape == b.shape and a.dtype == b.dtype, (k, i)
            if a.dtype.kind == "f":
                np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9, err_msg=f"{k}, {i}")
            else:
                np.testing.assert_array_equal(a, b, err_msg=f"{k}, {i}")


@pytest.mark.parametrize("method", ["proposed", "baseline"])
def test_compiled_command_takes_the_kd_trees_choice_between_equally_near_samples(
    monkeypatch, method
):
    """A closed loop starts and ends on one point: a vehicle outside that corner is
    equally near to the first and the last sample. After ``set_path`` (no hint: the global
    search) the compiled command asks the KD tree there (a second kernel call), so it
    projects where the reference does (s = 0 or s = the loop's length: 65 m apart)."""
    pytest.importorskip("numba")
    from orchardnav.kernels import command as kc
    from orchardnav.navigation.pipeline import NavigationPipeline
    from orchardnav.paths.path import Path

    corners = [[0.0, 0.0], [20.0, 0.0], [20.0, 10.0], [0.0, 10.0], [0.0, 0.0]]
    loop = Path.from_waypoints(np.array(corners), ds=0.05)
    xy = np.array([[-0.3, -0.2], [-0.6, -0.6], [-0.1, -0.4], [5.0, 0.3], [0.2, 0.2]])
    n = len(xy)
    head = np.array([0.0, 0.3, -1.2, 0.1, 2.0])
    searched = {"n": 0}
    orig = kc.CompiledCommand._search

    def counted(self, fo, bo):
        searched["n"] += 1
        return orig(self, fo, bo)

    monkeypatch.setattr(kc.CompiledCommand, "_search", counted)
    out = {}
    for kind in ("numpy", "numba"):
        monkeypatch.setenv(ENV, kind)
        pipe = NavigationPipeline(get_methods([method])[0], loop, n)
        rows = []
        for k in range(6):
            t = 0.05 * k
            pipe.encoders(t, np.full((n, 2), 1.0))
            if k % 2 == 0:
                z = np.column_stack([xy, head])
                pipe.gnss(t, GnssBatch(z, np.full(n, 4), np.full(n, 0.01), np.full(n, 0.004),
                                       np.ones(n, bool)))  # fmt: skip
            if k == 3:
                pipe.set_path(loop)
            c = pipe.command(t)
            rows.append((c.u, c.proj.s, c.proj.index, c.proj.e_y, pipe.s_hint.copy()))
        out[kind] = rows
    assert searched["n"] == 1  # the tie after set_path went to the KD tree
    for a_row, b_row in zip(out["numpy"], out["numba"], strict=True):
        for a, b in zip(a_row, b_row, strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-9, atol=1e-9)
    at_corner = np.array([r[2][:2] for r in out["numpy"][3:]])  # outside the corner
    assert np.all((at_corner == 0) | (at_corner == len(loop) - 1))  # one of the two ends


def test_kernels_free_every_array_they_allocate(monkeypatch):
    """numba's allocation counters: after a closed loop (kernels loaded, caches warm) and
    a second one whose results are dropped, the live blocks are back where they were, so
    the reference counts balance. The per-vehicle helpers are compiled without reference
    counting (``_nrt=False``, docs/speed.md): one that handed an array back would free
    it early; numba's non-atomic counts (its ``_disable_atomicity``) leak."""
    import gc

    from numba.core.runtime import _nrt_python, rtsys

    monkeypatch.setenv(ENV, "numba")
    sc = load_scenario("vineyard")
    sc = dataclasses.replace(sc, sim=dataclasses.replace(sc.sim, duration=10.0))
    meths = get_methods(["proposed", "baseline"])
    _nrt_python.memsys_enable_stats()
    try:
        run_closed_loop(sc, meths, [0, 1])
        gc.collect()
        s0 = rtsys.get_allocation_stats()
        res = run_closed_loop(sc, meths, list(range(8)), record={0})
        s1 = rtsys.get_allocation_stats()
        assert s1.mi_alloc - s0.mi_alloc > 1000  # the kernels did allocate
        assert len(res.runs["proposed"].trials) == 8
        del res
        gc.collect()
        s2 = rtsys.get_allocation_stats()
    finally:
        _nrt_python.memsys_disable_stats()
    assert s2.mi_alloc - s2.mi_free == s0.mi_alloc - s0.mi_free
    assert s2.alloc - s2.free == s0.alloc - s0.free


def test_kernels_start_numba_without_scipy_linalg_and_np_dot_still_compiles():
    """``kernels._numba``: numba's start-up BLAS check (an import of scipy.linalg) is
    skipped once, not disabled: after a closed loop scipy.linalg is not loaded, numba's
    own ``ensure_blas`` is back, and a kernel calling ``np.dot`` compiles and runs."""
    code = (
        "import sys, dataclasses\n"
        "import numpy as np\n"
        "from orchardnav.sim.loop import run_closed_loop\n"
        "from orchardnav.sim.methods import get_methods\n"
        "from orchardnav.sim.scenario import load_scenario\n"
        "sc = load_scenario('vineyard')\n"
        "sc = dataclasses.replace(sc, sim=dataclasses.replace(sc.sim, duration=1.0))\n"
        "run_closed_loop(sc, get_methods(['proposed', 'baseline']), [0])\n"
        "import numba, numba.np.arraymath as am, numba.np.linalg as nl\n"
        "assert 'scipy.linalg' not in sys.modules, 'scipy.linalg loaded'\n"
        "assert am._HAVE_BLAS and nl.ensure_blas.__module__ == 'numba.np.linalg'\n"
        "f = numba.njit(lambda a, b: np.dot(a, b))\n"
        "a = np.arange(6.0).reshape(2, 3)\n"
        "assert np.array_equal(f(a, a.T), a @ a.T)\n"
        "assert 'scipy.linalg' in sys.modules\n"
        "print('ok')\n"
    )
    env = {**os.environ, ENV: "numba"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "ok"


def _event_pipes(method: str, rng: np.random.Generator, n: int) -> dict:
    """Two pipelines (reference and compiled backends) of ``method`` in one random event
    state: stale, duplicate, late and jumping time stamps, commands issued or not."""
    from orchardnav.navigation.pipeline import NavigationPipeline

    state = {
        "t_enc": rng.choice([-np.inf, 0.95, 1.0, 1.02], n),
        "t_gnss": rng.choice([-np.inf, 0.9, 1.0, 1.03], n),
        "t_filter": rng.choice([np.nan, 0.95, 1.0, 1.04, -2.0], n),
        "has_estimate": rng.random(n) < 0.7,
        "cmd_t": 0.9 + 0.025 * np.arange(4)[None, :] + rng.normal(0, 0.01, (n, 4)),
        "cmd_u": rng.normal(6.0, 3.0, (n, 4, 2)),
        "drive": rng.normal(6.0, 1.0, (n, 2)),
        "u": rng.normal(6.0, 1.0, (n, 2)),
    }
    state["cmd_t"][rng.random(n) < 0.2, :] = np.nan  # no command issued yet
    pipes = {}
    for kind, be in (("numpy", REFERENCE), ("numba", COMPILED)):
        pipe = NavigationPipeline(get_methods([method])[0], None, n, backend=be)
        for k, v in state.items():
            setattr(pipe, k, v.copy())
        pipes[kind] = pipe
    return pipes


def _assert_same_outputs(a: tuple, b: tuple) -> None:
    assert len(a) == len(b)
    for i, (x, y) in enumerate(zip(a, b, strict=True)):
        x, y = np.asarray(x), np.asarray(y)
        assert x.shape == y.shape, i
        if x.dtype.kind == "f":
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-12, err_msg=str(i))
        else:
            np.testing.assert_array_equal(x, y, err_msg=str(i))


@pytest.mark.parametrize("method", ["proposed", "baseline"])
def test_event_steps_of_both_backends_are_equal(method):
    """``navigation.events.ReferenceEvents`` (numpy) and ``kernels.events.CompiledEvents``
    give the same checks of an encoder reading and a GNSS epoch, step by step: readings
    taken, counts by reason, the dropped estimates, the intervals to predict, the masks."""
    from orchardnav.kernels.events import CompiledEvents
    from orchardnav.navigation import events as ev

    rng = np.random.default_rng(36)
    n = 64
    counted = np.zeros(7, dtype=np.int64)
    for _ in range(5):
        pipes = _event_pipes(method, rng, n)
        steps = {
            "numpy": ev.ReferenceEvents(pipes["numpy"]),
            "numba": CompiledEvents(pipes["numba"]),
        }
        t = 1.0 + rng.choice([0.05, 0.05, 0.0, -0.03, 3.5, np.nan], n)
        u = rng.normal(6.0, 1.0, (n, 2))
        u[rng.random(n) < 0.1, 0] = 40.0  # one side far from the drive model
        u[rng.random(n) < 0.05, 1] = np.nan
        m = rng.random(n) < 0.9
        enc = {k: s.encoder_event(t.copy(), u.copy(), m.copy()) for k, s in steps.items()}
        _assert_same_outputs(enc["numpy"], enc["numba"])
        np.testing.assert_allclose(pipes["numpy"].drive, pipes["numba"].drive, atol=1e-12)
        counted += enc["numpy"][5].sum(axis=1)
        arrived = rng.random(n) < 0.9
        gev = {k: s.gnss_event(t.copy(), arrived.copy()) for k, s in steps.items()}
        _assert_same_outputs(gev["numpy"], gev["numba"])
        z = rng.normal(0.0, 1.0, (n, 3))
        z[rng.random(n) < 0.1, 1] = np.nan
        batch = GnssBatch(z, rng.choice([0, 1, 4], n), np.full(n, 0.01), np.full(n, 0.004),
                          arrived)  # fmt: skip
        ok = gev["numpy"][1]
        masks = {k: s.gnss_masks(ok.copy(), batch) for k, s in steps.items()}
        _assert_same_outputs(masks["numpy"], masks["numba"])
        assert steps["numpy"].encoder_step is None and steps["numpy"].gnss_step is None
    for row in (ev.OUT_OF_ORDER, ev.DUPLICATE, ev.NON_FINITE, ev.TIME_JUMP):
        assert counted[row] > 0, row  # every check taken
    assert (counted[ev.IMPLAUSIBLE] > 0) == (method == "proposed")  # the EKF has no check

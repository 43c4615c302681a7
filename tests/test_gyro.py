"""The yaw-rate gyro and method ``proposed+imu`` (issue 13 item 4): the simulated gyro's
statistics against its datasheet, the estimator's Jacobians, what the gyro makes
observable, the pipeline's ``imu`` event, the closed loop, and that no other method's
results move."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from orchardnav.errors import UserError
from orchardnav.estimation import augmented as aug
from orchardnav.estimation import gyro_ekf as ge
from orchardnav.estimation.registry import estimator_name, make_estimator
from orchardnav.navigation.config import apply_config
from orchardnav.navigation.methods import METHODS, REFERENCE, params_to_config, uses_gyro
from orchardnav.navigation.pipeline import NavigationPipeline
from orchardnav.sensors import gyro as gy
from orchardnav.sensors.measurements import GnssBatch
from orchardnav.vehicle.params import TrackedVehicleParams

VEH = TrackedVehicleParams()
DEG = math.pi / 180.0


# ------------------------------------------------------------------------ the sensor
def test_datasheet_values_are_the_defaults_in_si_and_consistent() -> None:
    p = gy.GyroParams()
    assert p.noise_density == pytest.approx(0.008 * DEG)  # rad/s/sqrt(Hz)
    assert p.initial_bias == pytest.approx(0.2 * DEG)  # rad/s
    # the random walk reaches the in-run bias stability (8 deg/h) after BIAS_TIME
    assert p.bias_walk * math.sqrt(gy.BIAS_TIME) == pytest.approx(8.0 * DEG / 3600.0)
    # ARW 0.34 deg/sqrt(h) = 0.0057 deg/s/sqrt(Hz): sqrt(2) below the rate noise density
    arw = gy.ADIS16470["arw"] / 60.0
    assert arw * math.sqrt(2.0) == pytest.approx(gy.ADIS16470["noise_density"], rel=0.02)


def _readings(p: gy.GyroParams, steps: int, trials: int, dt: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    st = gy.GyroState(np.zeros(trials), rng.standard_normal((trials, 1)), p)
    out = np.empty((steps, trials))
    for k in range(steps):
        out[k] = gy.gyro_rates(st, np.zeros(trials), dt, rng.standard_normal((trials, 2)), p)
    return out


def test_white_noise_std_is_the_density_over_sqrt_dt() -> None:
    dt = 0.05
    p = gy.GyroParams(bias_walk=0.0, initial_bias=0.0)
    r = _readings(p, 40000, 1, dt, seed=7)[:, 0]
    # 40000 samples: the std's sampling error is 1/sqrt(2 n) = 0.35 %
    assert r.std() == pytest.approx(p.noise_density / math.sqrt(dt), rel=0.02)
    assert abs(r.mean()) < 4 * r.std() / math.sqrt(r.size)
    # white: no correlation between consecutive readings
    assert abs(np.corrcoef(r[1:], r[:-1])[0, 1]) < 0.02


def test_bias_walk_grows_with_sqrt_time_and_turn_on_bias_has_its_std() -> None:
    dt, steps, trials = 0.05, 2000, 3000
    p = gy.GyroParams(noise_density=0.0)
    r = _readings(p, steps, trials, dt, seed=11)
    b0 = r[0] - p.bias_walk * 0.0  # the first reading: turn-on bias + one walk step
    assert b0.std() == pytest.approx(p.initial_bias, rel=0.05)
    walk = r - r[0]  # the walk since the first reading (turn-on bias removed)
    for k in (200, 2000 - 1):  # 10 s and 100 s
        assert walk[k].std() == pytest.approx(p.bias_walk * math.sqrt(k * dt), rel=0.06)


def test_reading_is_the_true_mean_yaw_rate_over_the_period() -> None:
    p = gy.GyroParams(noise_density=0.0, bias_walk=0.0, initial_bias=0.0)
    st = gy.GyroState(np.array([3.1]), np.zeros((1, 1)), p)
    # crossing +-pi: the heading change is wrapped
    r = gy.gyro_rates(st, np.array([-3.1]), 0.05, np.zeros((1, 2)), p)
    assert r[0] == pytest.approx((2 * math.pi - 6.2) / 0.05)


# ------------------------------------------------------------------------ the estimator
def _state(est: ge.SlipBiasGyroEstimator, n: int = 4, seed: int = 3) -> ge.GyroState:
    rng = np.random.default_rng(seed)
    s = est.init(rng.normal(size=(n, 3)))
    x = s.x.copy()
    x[:, 3:6] += rng.normal(scale=0.05, size=(n, 3))
    x[:, 6:] = rng.normal(scale=0.01, size=(n, 4))
    return s._replace(x=x)


def test_transition_and_gyro_jacobians_match_central_differences() -> None:
    est = ge.SlipBiasGyroEstimator(ge.SlipBiasGyroConfig(), VEH)
    s = _state(est)
    rng = np.random.default_rng(5)
    u = rng.normal(6.0, 2.0, size=(4, 2))
    _, F, _ = est.transition(s, u, 0.05)
    _, H = ge.gyro_prediction(s.x, u, VEH.sprocket_radius, VEH.track_gauge)
    eps = 1e-6
    for j in range(ge.N_STATE):
        d = np.zeros(ge.N_STATE)
        d[j] = eps
        hi, lo = s._replace(x=s.x + d), s._replace(x=s.x - d)
        num_f = (est.transition(hi, u, 0.05)[0] - est.transition(lo, u, 0.05)[0]) / (2 * eps)
        np.testing.assert_allclose(F[:, :, j], num_f, atol=1e-8)
        r, b = VEH.sprocket_radius, VEH.track_gauge
        num_h = ge.gyro_prediction(hi.x, u, r, b)[0] - ge.gyro_prediction(lo.x, u, r, b)[0]
        np.testing.assert_allclose(H[:, j], num_h / (2 * eps), atol=1e-8)
    assert np.any(H[:, ge.I_G] != 0) and np.any(F[:, 2, ge.I_D] != 0)


def test_gyro_update_gates_an_outlier_and_rejects_nan() -> None:
    est = ge.SlipBiasGyroEstimator(ge.SlipBiasGyroConfig(), VEH)
    s = est.init(np.zeros((3, 3)))
    u = np.full((3, 2), 6.7)
    rate = np.array([0.0, 5.0, np.nan])  # plausible, 5 rad/s off, NaN
    new, rej = est.update_gyro(s, rate, u, np.full(3, 0.05), np.ones(3, bool))
    assert rej.tolist() == [False, True, False]
    assert not np.array_equal(new.P[0], s.P[0])  # fused
    np.testing.assert_array_equal(new.x[1:], s.x[1:])  # gated, NaN: untouched
    assert np.all(np.isfinite(new.x)) and new.gyro_run.tolist() == [0, 1, 0]


def test_persistent_rejection_is_reacquired() -> None:
    cfg = ge.SlipBiasGyroConfig(reacquire_after=3)
    est = ge.SlipBiasGyroEstimator(cfg, VEH)
    s = est.init(np.zeros((1, 3)))
    u = np.full((1, 2), 6.7)
    rej_seen = []
    for _ in range(6):  # the world turns 0.3 rad/s the model does not know about
        s, rej = est.update_gyro(s, np.array([0.3]), u, np.full(1, 0.05), np.ones(1, bool))
        rej_seen.append(bool(rej[0]))
    assert rej_seen[:3] == [True] * 3 and not rej_seen[3]
    h, _ = ge.gyro_prediction(s.x, u, VEH.sprocket_radius, VEH.track_gauge)
    assert abs(0.3 - h[0]) < 0.1  # the reading is explained now


def _straight_run(gyro: bool, seconds: float = 30.0, seed: int = 2):
    """Open-loop filter on a straight leg at 1 m/s with RTK fixes (position and heading at
    10 Hz) and, with ``gyro``, gyro readings at 20 Hz; the truth slips 0.02 more on the
    right. Returns the final state and the estimator."""
    rng = np.random.default_rng(seed)
    r, b = VEH.sprocket_radius, VEH.track_gauge
    il, ir = 0.03, 0.05
    w = 1.0 / (r * (1.0 - 0.04))
    u = np.array([[w, w]])
    yaw_rate = r * (w * (1 - ir) - w * (1 - il)) / b
    cfg = ge.SlipBiasGyroConfig() if gyro else aug.SlipBiasConfig()
    est = make_estimator(cfg, VEH)
    s = est.init(np.zeros((1, 3)))
    x = np.zeros(3)
    bias = 0.002
    p = gy.GyroParams()
    dt = 0.05
    for k in range(1, round(seconds / dt) + 1):
        v = 0.5 * r * w * (2 - il - ir)
        x = x + dt * np.array([v * math.cos(x[2]), v * math.sin(x[2]), yaw_rate])
        s = est.predict(s, u, dt)
        if gyro:
            g = yaw_rate + bias + p.white_sigma(dt) * rng.standard_normal()
            s, _ = est.update_gyro(s, np.array([g]), u, np.full(1, dt), np.ones(1, bool))
        if k % 2 == 0:
            z = x + rng.normal(scale=[0.01, 0.01, 0.003])
            batch = GnssBatch(z[None], np.array([4]), np.array([0.01]), np.array([0.003]),
                              np.ones(1, bool))  # fmt: skip
            s, _ = est.update(s, batch)
    return s


def test_the_gyro_makes_the_differential_slip_observable_on_a_straight_leg() -> None:
    out = {}
    for gyro in (False, True):
        s = _straight_run(gyro)
        P = s.P[0]
        var_diff = P[3, 3] + P[4, 4] - 2 * P[3, 4]
        out[gyro] = (math.sqrt(var_diff), s.x[0, 4] - s.x[0, 3])
    (sd0, d0), (sd1, d1) = out[False], out[True]
    # the steady-state std of i_r - i_l (reached within 10 s): 0.0133 without the gyro
    # (the heading sees the yaw rate only through theta's random walk), 0.0082 with it (the
    # unmodelled yaw rate d and the turn-on bias b_g limit what the gyro adds)
    assert sd1 < 0.7 * sd0
    assert abs(d1 - 0.02) < 2 * sd1 and abs(d1 - 0.02) < 0.005  # and it is learned
    assert abs(d0 - 0.02) < 3 * sd0


# ------------------------------------------------------------------------ method, config
def test_proposed_imu_is_proposed_slip_plus_a_gyro() -> None:
    m, base = METHODS["proposed+imu"], REFERENCE["proposed+slip"]
    assert uses_gyro(m) and not any(uses_gyro(x) for n, x in METHODS.items() if n != m.name)
    assert estimator_name(m.estimator) == "slip-bias-gyro-ekf"
    assert estimator_name(METHODS["proposed+slip"].estimator) == "slip-bias-ekf"
    assert m.controller == base.controller
    assert {t.path for t in base.tunable} < {t.path for t in m.tunable}
    ref = REFERENCE["proposed+imu"]
    hi = {t.path: t.high for t in ref.tunable}
    e0, e1 = ref.estimator.imu, apply_config(ref, params_to_config(hi)).estimator.imu
    assert e1.noise_scale == pytest.approx(e0.noise_scale * hi["estimator.gyro_noise"])
    assert e1.walk_scale == pytest.approx(e0.walk_scale * hi["estimator.gyro_walk"])
    assert e1.sigma_d == pytest.approx(e0.sigma_d * hi["estimator.yaw_disturbance"])
    with pytest.raises(UserError, match=r"estimator\.gyro_noise"):
        apply_config(REFERENCE["proposed+slip"], {"estimator": {"gyro_noise": 2.0}})


# ------------------------------------------------------------------------ the pipeline
def test_imu_event_counts_bad_readings_and_other_methods_ignore_it() -> None:
    from orchardnav.paths.routes import straight_route

    path = straight_route(30.0)
    p = NavigationPipeline(METHODS["proposed+imu"], path, 1)
    q = NavigationPipeline(METHODS["proposed+slip"], path, 1)
    for pipe in (p, q):
        pipe.gnss(0.0, GnssBatch(np.zeros((1, 3)), np.array([4]), np.array([0.01]),
                                 np.array([0.003]), np.ones(1, bool)))  # fmt: skip
        pipe.encoders(0.05, np.array([[6.7, 6.7]]))
    assert p.imu(0.05, 0.0)[0]
    assert not p.imu(0.05, 0.0)[0] and p.counters["duplicate"][0] == 1
    assert not p.imu(0.04, 0.0)[0] and p.counters["out_of_order"][0] == 1
    assert not p.imu(0.10, np.nan)[0] and p.counters["non_finite"][0] == 1
    assert not p.imu(0.15, 50.0)[0] and p.counters["gated_gyro"][0] == 1
    assert p.imu(0.20, 0.001)[0]
    before = q.estimator.fused(q.state)[1].copy()
    assert not q.imu(0.10, 0.0)[0]  # no gyro: ignored, nothing counted or changed
    assert all(int(v[0]) == 0 for v in q.counters.values())
    np.testing.assert_array_equal(q.estimator.fused(q.state)[1], before)


# ------------------------------------------------------------------------ closed loop
def _short(name: str, duration: float):
    from orchardnav.sim.scenario import load_scenario

    sc = load_scenario(name)
    return dataclasses.replace(sc, sim=dataclasses.replace(sc.sim, duration=duration))


@pytest.mark.parametrize(("name", "duration"), [("straight", 30.0), ("vineyard", 40.0)])
def test_proposed_imu_drives_closed_loop_without_nan(name: str, duration: float) -> None:
    from orchardnav.sim.loop import run_closed_loop

    res = run_closed_loop(_short(name, duration), [METHODS["proposed+imu"]], [100000],
                          record={0})  # fmt: skip
    t = res.runs["proposed+imu"].trials[0]
    d = res.runs["proposed+imu"].series[0].data
    for c in ("x_est", "y_est", "theta_est", "u_left", "u_right", "slip_right_est"):
        assert np.all(np.isfinite(d[c][10:])), c
    assert t.lateral.rmse < 0.05 and t.lateral.max < 0.2
    assert t.safety.departures == 0


def test_a_gyro_method_in_the_run_moves_no_other_method() -> None:
    """The gyro draws from its own block: proposed+slip next to proposed+imu is exactly
    proposed+slip alone (and the gyro is not simulated without a gyro method)."""
    from orchardnav.sim.loop import _Vehicles, run_closed_loop

    sc = _short("straight", 15.0)
    alone = run_closed_loop(sc, [METHODS["proposed+slip"]], [100000, 100001])
    both = run_closed_loop(sc, [METHODS["proposed+slip"], METHODS["proposed+imu"]],
                           [100000, 100001])  # fmt: skip
    assert alone.runs["proposed+slip"].trials == both.runs["proposed+slip"].trials
    from orchardnav.kernels.backends import REFERENCE
    from orchardnav.sim.build import build_path

    veh = _Vehicles(sc, build_path(sc.route, sc.source_dir), [1], 1, REFERENCE)
    assert veh.gyro is None and "gyro" not in veh.noise.step().names()


class _Tap:
    """A NavigationPipeline that records every event it is given, in order."""

    def __init__(self, pipe: NavigationPipeline) -> None:
        self.pipe, self.events = pipe, []

    def __getattr__(self, name):
        return getattr(self.pipe, name)

    def encoders(self, t, u, active=None):
        self.events.append(("encoders", t, np.array(u, float).copy()))
        return self.pipe.encoders(t, u, active)

    def imu(self, t, rate, active=None):
        self.events.append(("imu", t, np.array(rate, float).copy()))
        return self.pipe.imu(t, rate, active)

    def gnss(self, t, batch):
        self.events.append(("gnss", t, batch))
        return self.pipe.gnss(t, batch)

    def command(self, t, active=None):
        out = self.pipe.command(t, active)
        self.events.append(("command", t, out.u.copy()))
        return out


def test_the_navigator_fed_the_loops_events_commands_as_the_loop() -> None:
    """One pipeline: the on-vehicle API (encoders, imu, GNSS, command) given the events the
    simulator gave its pipeline gives the same commands."""
    from orchardnav.runtime import Navigator
    from orchardnav.sim.loop import make_pipeline, pipeline_params, run_closed_loop

    sc = _short("vineyard", 20.0)
    taps = []

    def build(scenario, method, path, n):
        taps.append(_Tap(make_pipeline(scenario, method, path, n)))
        return taps[-1]

    res = run_closed_loop(sc, [METHODS["proposed+imu"]], [100002], pipelines=build)
    nav = Navigator(res.path, "proposed+imu", vehicle=sc.vehicle, limits=sc.limits,
                    integrity=sc.integrity, params=pipeline_params(sc))  # fmt: skip
    n_cmd = n_imu = 0
    for kind, t, a in taps[0].events:
        if kind == "encoders":
            nav.add_encoders(t, float(a[0, 0]), float(a[0, 1]))
        elif kind == "imu":
            n_imu += nav.add_imu(t, float(a[0]))
        elif kind == "gnss" and a.arrived[0]:
            z = a.z[0]
            nav.add_gnss(t, z[0], z[1], z[2], int(a.fix[0]), float(a.h_acc[0]),
                         float(a.heading_acc[0]))  # fmt: skip
        elif kind == "command":
            c = nav.command(t)
            assert (c.omega_left, c.omega_right) == pytest.approx(tuple(a[0]), abs=1e-9)
            n_cmd += 1
    assert n_cmd == 400 and n_imu > 350


def test_gyro_updates_keep_the_covariance_spd_whatever_the_readings() -> None:
    """Property (hypothesis, derandomized): predict / gyro update sequences with any
    readings (NaN, inf, huge), inputs and intervals keep x finite and P symmetric PSD."""
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    est = ge.SlipBiasGyroEstimator(ge.SlipBiasGyroConfig(reacquire_after=2), VEH)
    reading = st.one_of(st.just(float("nan")), st.just(float("inf")), st.floats(-1e4, 1e4))
    step = st.tuples(reading, st.floats(-40, 40), st.floats(-40, 40), st.floats(1e-3, 1.0))

    @settings(max_examples=60, deadline=None, derandomize=True, database=None,
              suppress_health_check=[HealthCheck.too_slow])  # fmt: skip
    @given(steps=st.lists(step, min_size=1, max_size=12))
    def run(steps) -> None:
        s = est.init(np.zeros((1, 3)))
        for rate, ul, ur, dt in steps:
            u = np.array([[ul, ur]])
            s = est.predict(s, u, min(dt, 0.05))
            s, _ = est.update_gyro(s, np.array([rate]), u, np.array([dt]), np.ones(1, bool))
            assert np.all(np.isfinite(s.x)) and np.all(np.isfinite(s.P))
            np.testing.assert_allclose(s.P[0], s.P[0].T, atol=1e-12)
            assert np.linalg.eigvalsh(s.P[0]).min() > -1e-9

    run()

"""Injected faults: encoder faults, the fault scenarios, GNSS jumps/heading loss, runtime inputs.

See docs/faults.md for the table of faults and the tests that cover them.
"""

from __future__ import annotations

import dataclasses
import tomllib

import numpy as np
import pytest
from pydantic import ValidationError

from orchardnav.estimation.tracked import PoseEstimator
from orchardnav.geometry.angles import wrap_angle
from orchardnav.navigation.drive import DriveModel
from orchardnav.paths.routes import straight_route
from orchardnav.runtime import Navigator
from orchardnav.sensors import encoders as enc
from orchardnav.sensors import gnss as gn
from orchardnav.sensors.fix import FixType
from orchardnav.sensors.measurements import GnssBatch
from orchardnav.sim.build import build_path
from orchardnav.sim.loop import run_closed_loop
from orchardnav.sim.methods import BASELINE_EKF, PROPOSED_IMM, get_methods
from orchardnav.sim.scenario import builtin_text, load_scenario, parse_scenario
from orchardnav.vehicle import kinematics
from orchardnav.vehicle.params import TrackedVehicleParams
from orchardnav.world import truth
from orchardnav.world.actuator import actuator_response
from orchardnav.world.params import CanopyParams, TerrainParams

VEH = TrackedVehicleParams()
DT = 0.05


# ----------------------------------------------------------------------------- encoder faults
def _readings(n=4, value=6.7):
    return np.full((n, 2), value)


def test_encoder_fault_validation():
    with pytest.raises(ValidationError):
        enc.EncoderFault(start=5.0, end=5.0)
    with pytest.raises(ValidationError):
        enc.EncoderFault(start=1.0, end=2.0, kind="melted")
    with pytest.raises(ValidationError):
        enc.EncoderFault(start=1.0, end=2.0, side="middle")
    with pytest.raises(ValidationError):
        enc.EncoderFault(start=1.0, end=2.0, magnitude=float("nan"))
    with pytest.raises(ValidationError):
        enc.EncoderParams(faults=({"start": 0.0, "end": 1.0, "colour": "red"},))
    p = enc.EncoderParams(faults=({"start": 0.0, "end": 1.0, "kind": "zero"},))
    assert p.faults[0].kind == "zero" and p.faults[0].side == "left"


def test_encoder_speeds_without_time_ignore_faults_and_match_the_counts():
    rng = np.random.default_rng(0)
    phi_prev = rng.uniform(0, 100, (5, 2))
    phi = phi_prev + 0.3
    normals = rng.normal(size=(5, 2))
    faulty = enc.EncoderParams(faults=(enc.EncoderFault(start=0.0, end=1e9, kind="zero"),))
    plain = enc.encoder_speeds(phi, phi_prev, DT, normals, enc.EncoderParams())
    np.testing.assert_array_equal(enc.encoder_speeds(phi, phi_prev, DT, normals, faulty), plain)
    np.testing.assert_allclose(plain, 0.3 / DT, atol=2 * np.pi / 4096 / DT + 0.05)
    # with the time, inside the window the left encoder reads zero
    got = enc.encoder_speeds(phi, phi_prev, DT, normals, faulty, t=3.0)
    assert np.all(got[:, 0] == 0.0)
    np.testing.assert_array_equal(got[:, 1], plain[:, 1])


@pytest.mark.parametrize("side, cols", [("left", [0]), ("right", [1]), ("both", [0, 1])])
def test_zero_fault_only_inside_its_window_and_side(side, cols):
    f = (enc.EncoderFault(start=2.0, end=3.0, side=side, kind="zero"),)
    u = _readings()
    for t, inside in ((1.95, False), (2.0, True), (2.5, True), (3.0, True), (3.05, False)):
        out = enc.apply_faults(u, t, DT, f)
        other = [c for c in (0, 1) if c not in cols]
        if inside:
            assert np.all(out[:, cols] == 0.0)
        else:
            np.testing.assert_array_equal(out, u)
        np.testing.assert_array_equal(out[:, other], u[:, other])
    assert np.all(u == 6.7)  # the input is not modified


def test_stuck_fault_holds_the_last_reading():
    f = (enc.EncoderFault(start=1.0, end=2.0, side="right", kind="stuck"),)
    last = None
    held = []
    for k in range(60):
        t = k * DT
        u = np.array([[5.0 + 0.1 * k, 7.0 + 0.1 * k]])
        last = enc.apply_faults(u, t, DT, f, last)
        held.append(last[0].copy())
    held = np.array(held)
    inside = [k for k in range(60) if 1.0 <= k * DT <= 2.0]
    before = inside[0] - 1
    assert np.all(held[inside, 1] == held[before, 1])  # frozen at the value before
    assert held[inside[-1] + 1, 1] == pytest.approx(7.0 + 0.1 * (inside[-1] + 1))
    np.testing.assert_allclose(held[:, 0], 5.0 + 0.1 * np.arange(60))  # left untouched
    # without a previous reading a stuck (frozen) counter reads zero
    assert np.all(enc.apply_faults(_readings(), 1.5, DT, f)[:, 1] == 0.0)


def test_spike_fault_period_magnitude_and_alternating_sign():
    f = enc.EncoderFault(start=10.0, end=15.0, side="left", kind="spike", magnitude=20.0)
    u = _readings(1)
    d = []
    for k in range(180, 320):
        t = k * DT
        d.append(enc.apply_faults(u, t, DT, (f,))[0] - u[0])
    d = np.array(d)
    assert np.all(d[:, 1] == 0.0)
    spikes = d[:, 0][d[:, 0] != 0.0]
    assert spikes.size == 21  # 10.0, 10.25, ..., 15.0
    np.testing.assert_allclose(np.abs(spikes), 20.0)
    assert np.all(spikes[::2] > 0) and np.all(spikes[1::2] < 0)
    every = dataclasses.replace(f, period=0.0)
    vals = [enc.apply_faults(u, k * DT, DT, (every,))[0, 0] - 6.7 for k in range(200, 205)]
    np.testing.assert_allclose(vals, [20.0, -20.0, 20.0, -20.0, 20.0])


def _world(n):
    terrain = truth.Terrain(TerrainParams(), CanopyParams())
    soil = terrain.draw_trial(np.full((n, terrain.n_uniform), 0.5))
    return terrain, truth.init_world(np.zeros((n, 3)), soil)


@pytest.mark.slow
def test_the_world_drives_its_own_actuator_and_the_encoders_read_it():
    """The world's sprockets follow world.actuator (lag, rate limit, saturation)."""
    rng = np.random.default_rng(3)
    n = 6
    terrain, world = _world(n)
    om = world.omega.copy()
    for _ in range(80):
        # steps that make the rate limit bind, saturation and ordinary cruise
        target = rng.choice([0.0, 6.7, -3.0, 25.0, 4.0], size=(n, 2))
        phi0 = world.phi.copy()
        world, _ = truth.advance(
            world, target, DT, 5, rng.normal(size=(n, truth.N_NORMAL)), terrain, VEH
        )
        seq = actuator_response(om, target, DT, 5, VEH)
        np.testing.assert_allclose((world.phi - phi0) / DT, seq.mean(axis=1), atol=1e-9)
        np.testing.assert_allclose(world.omega, seq[:, -1], atol=1e-9)
        om = seq[:, -1]


@pytest.mark.parametrize(
    "world_drive",
    [
        VEH,
        dataclasses.replace(VEH, actuator_tau=0.06, max_sprocket_accel=10.0),
        dataclasses.replace(VEH, actuator_tau=0.15, max_sprocket_accel=15.0),
    ],
    ids=["default", "faster-lag-weaker-motor", "slower-lag"],
)
def test_navigator_drive_model_is_not_the_world_but_within_the_check_tolerance(world_drive):
    """The encoder check's drive model (navigation.drive) is a different, simpler model
    with its own parameters; in ordinary driving (start from rest, cruise, steering
    changes at the command-rate limit, a stop) against worlds whose actuators differ from
    it never puts one side outside the check's tolerance (a one-sided miss is what the
    pipeline treats as a sensor fault; both sides off, as in a rate-limited start from
    rest, means the drive is not following and the readings are trusted)."""
    drive = DriveModel()
    assert drive.max_accel != VEH.max_sprocket_accel  # its own parameters, not the world's
    n = 1
    om_w = np.zeros((n, 2))
    om_m = np.zeros((n, 2))
    one_sided = 0
    cruise = 1.0 / VEH.sprocket_radius
    diff_max = 0.0
    w_cmd = 0.0
    for k in range(400):
        t = k * DT
        if t < 15.0:  # a headland-like turn: yaw rate ramps at 2 rad/s^2 to +-0.4 rad/s
            w_cmd = np.clip(0.4 * np.sin(0.5 * t) * 1.5, -0.4, 0.4)
        d = w_cmd * VEH.track_gauge / 2 / VEH.sprocket_radius
        target = np.array([[cruise - d, cruise + d]]) if t < 18.0 else np.zeros((n, 2))
        seq_w = actuator_response(om_w, target, DT, 5, world_drive)
        mean_m, om_m = enc.expected_speeds(om_m, target, DT, 5, drive)
        _, bad = enc.check_speeds(seq_w.mean(axis=1), mean_m, PROPOSED_IMM.encoder_tolerance)
        one_sided += int(bad.sum() == 1)  # what the pipeline would replace as a fault
        diff_max = max(diff_max, float(np.max(np.abs(seq_w[:, -1] - om_m))))
        om_w = seq_w[:, -1]
    assert one_sided == 0
    assert diff_max > 0.05  # the two models do differ


def test_plausibility_check_flags_zero_stuck_spikes_and_nan():
    expected = np.array([[6.7, 9.0], [6.7, 9.0], [6.7, 9.0], [6.7, 9.0], [6.7, 9.0]])
    u = np.array([[6.75, 8.9], [0.0, 9.0], [6.7, 29.0], [np.nan, 9.0], [6.7, np.inf]])
    out, bad = enc.check_speeds(u, expected, tol=1.5)
    np.testing.assert_array_equal(
        bad, [[False, False], [True, False], [False, True], [True, False], [False, True]]
    )
    np.testing.assert_array_equal(out[bad], expected[bad])
    np.testing.assert_array_equal(out[~bad], u[~bad])
    # a per-vehicle tolerance (inf: no check)
    _, bad2 = enc.check_speeds(u[:2], expected[:2], tol=np.array([1.5, np.inf]))
    assert bad2.tolist() == [[False, False], [False, False]]


# --------------------------------------------------------------- the estimator under the faults
def _turning_drive(config, faults, check, steps=400, seed=0):
    """Left turn at ~1 m/s, RTK-fixed GNSS at 10 Hz; encoder readings with faults.

    Returns (t, position error, heading error) per step and asserts covariance health.
    """
    rng = np.random.default_rng(seed)
    est = PoseEstimator(config, VEH)
    pose = np.zeros((1, 3))
    u = np.array([[5.5, 7.8]])
    st = est.init(pose.copy())
    last = None
    rows = []
    for k in range(1, steps):
        t = k * DT
        pose = kinematics.step(pose, u, np.array([[0.03, 0.03, 0.0]]), DT, 0.15, 0.9)
        reading = enc.apply_faults(u + rng.normal(0, 0.01, (1, 2)), t, DT, faults, last)
        last = reading
        used = enc.check_speeds(reading, u)[0] if check else reading
        st = est.predict(st, used, DT)
        if k % 2 == 0:
            z = pose + rng.normal(0, [0.01, 0.01, 0.0035], (1, 3))
            batch = GnssBatch(
                z, np.array([4]), np.array([0.01]), np.array([0.0035]), np.ones(1, bool)
            )
            st, _ = est.update(st, batch)
        x, P = est.fused(st)
        assert np.all(np.isfinite(x)) and np.all(np.isfinite(P))
        np.testing.assert_allclose(P, np.swapaxes(P, -1, -2), atol=1e-12)
        assert np.all(np.linalg.eigvalsh(P[0]) > 0)
        assert st.mu.sum() == pytest.approx(1.0, abs=1e-9)
        err = np.hypot(*(x[0, :2] - pose[0, :2]))
        rows.append((t, err, abs(wrap_angle(x[0, 2] - pose[0, 2]))))
    return np.array(rows)


FAULTS = {
    "zero": enc.EncoderFault(start=5.0, end=8.0, side="right", kind="zero"),
    "stuck": enc.EncoderFault(start=5.0, end=8.0, side="left", kind="stuck"),
    "spike": enc.EncoderFault(start=5.0, end=8.0, side="left", kind="spike", magnitude=20.0),
}


@pytest.mark.slow
@pytest.mark.parametrize("kind", list(FAULTS))
def test_proposed_estimator_survives_encoder_faults_and_reconverges(kind):
    e = _turning_drive(PROPOSED_IMM, (FAULTS[kind],), check=False)
    after = e[:, 0] > 11.0  # 3 s after the fault
    assert e[after, 1].max() < 0.03 and e[after, 2].max() < 0.01


@pytest.mark.parametrize("kind", list(FAULTS))
def test_baseline_estimator_stays_finite_and_spd_under_encoder_faults(kind):
    e = _turning_drive(BASELINE_EKF, (FAULTS[kind],), check=False)
    assert np.all(np.isfinite(e))
    assert e[e[:, 0] < 5.0, 1].max() < 0.03  # sane before the fault


@pytest.mark.parametrize("kind", list(FAULTS))
def test_plausibility_check_keeps_the_estimate_through_encoder_faults(kind):
    e = _turning_drive(PROPOSED_IMM, (FAULTS[kind],), check=True)
    assert e[:, 1].max() < 0.03 and e[:, 2].max() < 0.01


# ----------------------------------------------------------------------------- fault scenarios
def _toml(name):
    return tomllib.loads(builtin_text(name))


@pytest.mark.parametrize(
    "name, fault_keys",
    [
        ("jumps", [("gnss", "multipath_prob"), ("gnss", "multipath_jump")]),
        ("heading-loss", [("gnss", "outages")]),
        ("encoder-fault", [("encoders", "faults")]),
    ],
)
def test_fault_scenarios_are_the_vineyard_with_only_the_fault_changed(name, fault_keys):
    base, sc = _toml("vineyard"), _toml(name)
    assert sc.pop("name") == name
    base.pop("name")
    sc.pop("description"), base.pop("description")
    for section, key in fault_keys:
        sc[section].pop(key)
        if not sc[section]:
            sc.pop(section)
    assert sc == base
    assert load_scenario(name).name == name


def _row_at(path, s):
    seg = int(np.asarray(path.segment)[round(s / path.ds)])
    return path.segment_kinds[seg], seg


def test_fault_scenario_contents():
    j = load_scenario("jumps").gnss
    default = gn.GnssParams()
    assert j.multipath_jump == (1.0, 5.0)
    assert j.multipath_prob[0] > default.multipath_prob[0]
    assert j.multipath_prob[1] > default.multipath_prob[1]

    h = load_scenario("heading-loss")
    (o,) = h.gnss.outages
    assert o.kind == "heading" and o.end - o.start == pytest.approx(30.0)
    path = build_path(h.route)
    # at the nominal speed the window lies inside one row
    (k0, s0), (k1, s1) = (_row_at(path, o.start * h.speed), _row_at(path, o.end * h.speed))
    assert k0 == k1 == "row" and s0 == s1

    e = load_scenario("encoder-fault")
    stuck, spike, zero = e.encoders.faults
    assert (stuck.kind, stuck.side, stuck.end - stuck.start) == ("stuck", "left", 10.0)
    assert (spike.kind, spike.side, spike.end - spike.start) == ("spike", "left", 5.0)
    assert spike.start == stuck.end
    assert zero.kind == "zero"
    path = build_path(e.route)
    assert _row_at(path, stuck.start)[0] == _row_at(path, spike.end)[0] == "row"
    assert _row_at(path, zero.start)[0] == _row_at(path, zero.end)[0] == "turn"


def test_invalid_encoder_fault_in_a_toml_names_the_field(tmp_path):
    bad = {"encoders": {"faults": [{"start": 5.0, "end": 1.0}]}}
    with pytest.raises(Exception, match="encoders"):
        parse_scenario(bad, "bad.toml")


def test_heading_outage_keeps_positions_and_drops_only_the_heading():
    p = gn.GnssParams(outages=(gn.Outage(start=1.0, end=2.0, kind="heading"),))
    rng = np.random.default_rng(1)
    n = 20
    state = gn.init_state(p, rng.normal(size=(n, gn.N_INITIAL)))
    pose = np.zeros((n, 3))
    for k in range(30):
        t = k * 0.1
        state, b = gn.gnss_epoch(
            state,
            pose,
            np.zeros(n),
            t,
            rng.normal(size=(n, gn.N_NORMAL)),
            rng.random((n, gn.N_UNIFORM)),
            p,
        )
        has_pos = b.fix != FixType.NONE
        assert np.all(np.isfinite(b.z[has_pos, :2]))
        if 1.0 <= t <= 2.0:
            assert np.all(np.isnan(b.z[:, 2])) and np.all(np.isnan(b.heading_acc))
            assert has_pos.mean() > 0.5  # the position keeps coming


def _short_straight(length=40.0, duration=30.0, **gnss):
    sc = load_scenario("straight")
    sc = dataclasses.replace(
        sc,
        route=dataclasses.replace(sc.route, length=length),
        sim=dataclasses.replace(sc.sim, duration=duration),
        canopy=dataclasses.replace(sc.canopy, zones=(), open_density=0.0),
        gnss=dataclasses.replace(sc.gnss, **gnss),
    )
    return sc


@pytest.mark.slow
def test_closed_loop_gates_frequent_multipath_jumps():
    sc = _short_straight(multipath_prob=(0.05, 0.0), multipath_jump=(1.0, 5.0))
    res = run_closed_loop(sc, get_methods(["proposed", "baseline"]), [0, 1])
    prop, base = res.runs["proposed"].trials, res.runs["baseline"].trials
    for t in prop:
        assert t.rejected.position >= 5  # ~0.05 x 300 epochs jump
        assert t.safety.departures == 0
        assert t.lateral.max < 0.1
    assert all(t.rejected.position == 0 for t in base)  # no gate
    assert max(t.lateral.max for t in base) > max(t.lateral.max for t in prop)


def test_closed_loop_applies_encoder_faults():
    sc = _short_straight(duration=12.0)
    faulty = dataclasses.replace(
        sc,
        encoders=enc.EncoderParams(
            faults=(enc.EncoderFault(start=3.0, end=6.0, side="both", kind="zero"),)
        ),
    )
    m = get_methods(["proposed"])
    a = run_closed_loop(sc, m, [0]).runs["proposed"].trials[0]
    b = run_closed_loop(faulty, m, [0]).runs["proposed"].trials[0]
    assert a.lateral != b.lateral


# ------------------------------------------------------------------------------ runtime inputs
def _nav_started():
    nav = Navigator(straight_route(100.0))
    assert nav.add_gnss(0.0, 0.0, 0.0, 0.0, FixType.RTK_FIXED, 0.01, 0.0035)
    assert nav.add_encoders(0.05, 6.7, 6.7)
    return nav


def _kalman(x, P, z, H, R):
    S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)
    nu = z - H @ x
    nu[H[:, 2] > 0] = wrap_angle(nu[H[:, 2] > 0])
    I_KH = np.eye(3) - K @ H
    return x + K @ nu, I_KH @ P @ I_KH.T + K @ R @ K.T


def test_heading_only_and_position_only_epochs_are_partial_updates():
    """Against a hand-written Kalman update of only the present components (single EKF)."""
    nav = Navigator(straight_route(100.0), method="baseline")
    from orchardnav.sim.methods import METHODS

    noise = METHODS["baseline"].estimator.noise  # what the Navigator runs (tuned defaults)
    sp, sh = noise.sigma_pos, noise.sigma_heading
    assert nav.add_gnss(0.0, 0.0, 0.0, 0.0, FixType.RTK_FIXED, 0.01, 0.0035)
    nav.add_encoders(0.05, 6.0, 7.0)
    nav.add_encoders(1.0, 6.0, 7.0)
    e0 = nav.estimate()
    # position-only (no heading)
    z = np.array([e0.pose[0] + 0.03, e0.pose[1] - 0.02])
    assert nav.add_gnss(1.0, z[0], z[1], float("nan"), FixType.RTK_FIXED, 0.01)
    e1 = nav.estimate()
    H = np.array([[1.0, 0, 0], [0, 1.0, 0]])
    x_ref, P_ref = _kalman(e0.pose, e0.covariance, z, H, sp**2 * np.eye(2))
    np.testing.assert_allclose(e1.pose, x_ref, atol=1e-9)
    np.testing.assert_allclose(e1.covariance, P_ref, rtol=1e-6, atol=1e-12)
    # heading-only (no position: NaN coordinates)
    nav.add_encoders(2.0, 6.0, 7.0)
    e2 = nav.estimate()
    zh = np.array([wrap_angle(e2.pose[2] + 0.004)])
    nav.add_gnss(2.0, float("nan"), float("nan"), zh[0], FixType.RTK_FIXED, 0.01, 0.0035)
    e3 = nav.estimate()
    x_ref, P_ref = _kalman(e2.pose, e2.covariance, zh, np.array([[0, 0, 1.0]]), np.eye(1) * sh**2)
    np.testing.assert_allclose(e3.pose, x_ref, atol=1e-9)
    np.testing.assert_allclose(e3.covariance, P_ref, rtol=1e-6, atol=1e-12)
    assert nav.counters.non_finite == 1  # the missing position of a fix is counted
    for P in (e1.covariance, e3.covariance):
        assert np.all(np.linalg.eigvalsh(P) > 0)


def test_heading_measurements_either_side_of_pi_are_not_rejected():
    path = straight_route(100.0)
    # drive west: the heading wraps at +-pi
    west = Navigator(path)
    assert west.add_gnss(0.0, 0.0, 0.0, np.pi - 0.001, FixType.RTK_FIXED, 0.01, 0.0035)
    for k in range(1, 60):
        t = 0.05 * k
        west.add_encoders(t, -0.0, -0.0)
        h = np.pi - 0.001 if k % 2 else -np.pi + 0.001  # alternate across the cut
        if k % 2 == 0:
            assert west.add_gnss(t, 0.0, 0.0, h, FixType.RTK_FIXED, 0.01, 0.0035)
    assert west.counters.gated_heading == 0
    est = west.estimate()
    assert abs(wrap_angle(est.pose[2] - np.pi)) < 0.005


def test_far_from_the_path_or_facing_the_wrong_way_stops_with_a_reason():
    path = straight_route(100.0)
    far = Navigator(path)
    far.add_gnss(0.0, 20.0, 8.0, 0.0, FixType.RTK_FIXED, 0.01, 0.0035)
    c = far.command(0.05)
    assert c.status == "stop" and "off path" in c.reason and c.omega_left == 0.0
    wrong = Navigator(path)
    wrong.add_gnss(0.0, 10.0, 0.0, np.pi, FixType.RTK_FIXED, 0.01, 0.0035)
    c = wrong.command(0.05)
    assert c.status == "stop" and "wrong heading" in c.reason
    assert np.isfinite(c.omega_left) and np.isfinite(c.omega_right)


def test_non_finite_time_stamps_and_values_are_counted_never_raised():
    nav = _nav_started()
    assert not nav.add_encoders(float("nan"), 6.7, 6.7)
    assert not nav.add_encoders(float("inf"), 6.7, 6.7)
    assert not nav.add_encoders(0.1, float("nan"), 6.7)
    assert not nav.add_gnss(float("nan"), 1.0, 0.0)
    assert not nav.add_gnss(0.2, float("inf"), 0.0, 0.0, FixType.RTK_FIXED, 0.01)
    assert nav.counters.non_finite == 5
    cmd = nav.command(float("nan"))
    assert cmd.status == "stop" and cmd.omega_left == 0.0
    cmd = nav.command(0.3)
    assert np.isfinite(cmd.omega_left) and np.isfinite(cmd.omega_right)
    est = nav.estimate()
    assert np.all(np.isfinite(est.pose)) and np.all(np.linalg.eigvalsh(est.covariance) > 0)


def test_backwards_time_stamp_is_out_of_order_and_duplicate_is_counted():
    nav = _nav_started()
    nav.add_encoders(0.5, 6.7, 6.7)
    x = nav.estimate().pose
    fix = (x[0], x[1], x[2], FixType.RTK_FIXED, 0.01, 0.0035)
    assert nav.add_gnss(0.5, *fix)
    assert not nav.add_gnss(0.5, *fix)
    assert not nav.add_gnss(0.2, *fix)
    assert not nav.add_encoders(0.5, 6.7, 6.7)
    assert not nav.add_encoders(0.3, 6.7, 6.7)
    assert nav.counters.duplicate == 2  # the GNSS epoch and the encoder reading again
    assert nav.counters.out_of_order == 2


def test_forward_time_jump_does_not_dead_reckon_for_hours():
    nav = _nav_started()
    orig = nav.estimator.predict
    calls = 0

    def counting(*args, **kwargs):
        nonlocal calls
        calls += 1
        if calls > 2000:
            raise RuntimeError("unbounded dead reckoning over a time jump")
        return orig(*args, **kwargs)

    nav.estimator.predict = counting
    nav.add_encoders(1e6, 6.7, 6.7)
    cmd = nav.command(1e6 + 0.05)
    assert np.isfinite(cmd.omega_left) and calls <= 2000


def test_slightly_late_gnss_epoch_is_applied_older_is_out_of_order():
    nav = _nav_started()
    nav.add_encoders(1.0, 6.7, 6.7)
    x = nav.estimate().pose
    # 50 ms late (receiver latency, within late_tolerance 0.1 s): applied at the filter time
    assert nav.add_gnss(0.95, x[0], x[1], x[2], FixType.RTK_FIXED, 0.01, 0.0035)
    assert nav.estimate().t == pytest.approx(1.0)
    # 300 ms late: out of order, not applied
    assert not nav.add_gnss(0.7, x[0], x[1], x[2], FixType.RTK_FIXED, 0.01, 0.0035)
    assert nav.counters.out_of_order == 1

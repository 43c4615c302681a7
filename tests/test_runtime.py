"""The on-vehicle runtime API driven by a simulated vehicle."""

import numpy as np
import pytest

from orchardnav.paths.routes import straight_route
from orchardnav.runtime import Navigator
from orchardnav.sensors.fix import FixType
from orchardnav.vehicle import kinematics


def _drive(nav, steps, rng, start=(0.0, 0.3, 0.0), faults=None):
    pose = np.array([start])
    u = np.zeros((1, 2))
    out = []
    for k in range(steps):
        t = 0.05 * k
        nav.add_encoders(t, *(u[0] + rng.normal(0, 0.02, 2)))
        if k % 2 == 0:
            z = pose[0] + rng.normal(0, [0.01, 0.01, 0.0035])
            if faults:
                z = faults(k, z)
            nav.add_gnss(t, z[0], z[1], z[2], FixType.RTK_FIXED, 0.01, 0.0035)
        cmd = nav.command(t)
        assert np.isfinite(cmd.omega_left) and np.isfinite(cmd.omega_right)
        u = np.array([[cmd.omega_left, cmd.omega_right]])
        for _ in range(5):
            pose = kinematics.step(pose, u, np.array([[0.03, 0.03, 0.0]]), 0.01, 0.15, 0.9)
        out.append((t, pose[0].copy(), cmd))
    return out


def test_navigator_converges_onto_the_path():
    nav = Navigator(straight_route(100.0))
    out = _drive(nav, 600, np.random.default_rng(0))
    late = [abs(p[1]) for t, p, _ in out if t > 20]
    assert max(late) < 0.05
    est = nav.estimate()
    assert est is not None and est.mode_probabilities.sum() == pytest.approx(1.0)
    assert np.all(np.linalg.eigvalsh(est.covariance) > 0)
    assert est.mode_names == ["firm", "soft", "turn-skid"]


def test_bad_measurements_are_rejected_and_counted_never_raised():
    nav = Navigator(straight_route(100.0))
    rng = np.random.default_rng(1)

    def faults(k, z):
        if k == 100:
            return np.array([np.nan, z[1], z[2]])
        if k == 120:
            return z + np.array([4.0, 3.0, 0.0])
        return z

    out = _drive(nav, 300, rng, faults=faults)
    assert nav.counters.non_finite == 1
    assert nav.counters.gated_position >= 1
    assert not nav.add_gnss(1.0, 0.0, 0.0)  # far older than the filter time
    assert nav.counters.out_of_order == 1
    t_last_fix = 0.05 * 298
    assert not nav.add_gnss(t_last_fix, 10.0, 0.0)  # the same epoch again
    assert nav.counters.duplicate == 1
    assert not nav.add_encoders(0.5, 1.0, 1.0)
    assert nav.counters.out_of_order == 2
    assert all(np.isfinite(c.omega_left) for _, _, c in out)


def test_no_fix_yet_means_stop_and_end_of_path_means_stop():
    nav = Navigator(straight_route(5.0))
    assert nav.command(0.0).status == "stop"
    out = _drive(nav, 300, np.random.default_rng(2), start=(0.0, 0.0, 0.0))
    assert out[-1][2].status == "stop" and out[-1][2].omega_left == 0.0
    assert out[-1][1][0] == pytest.approx(5.0, abs=0.3)

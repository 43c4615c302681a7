"""The method ``proposed+slip`` (issue 13): registered with tunables that apply, its
estimator overrides refused for other methods, and a closed loop that runs the same with
the numba kernels selected (the 8-state EKF never enters the 3-state IMM kernels)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from orchardnav.errors import UserError
from orchardnav.estimation.augmented import SlipBiasConfig, SlipBiasEstimator
from orchardnav.estimation.registry import estimator_name, make_estimator
from orchardnav.navigation.config import apply_config
from orchardnav.navigation.methods import METHODS, REFERENCE, params_to_config
from orchardnav.vehicle.params import TrackedVehicleParams


def test_proposed_slip_is_registered_with_its_estimator_and_controller() -> None:
    m = METHODS["proposed+slip"]
    assert isinstance(m.estimator, SlipBiasConfig)
    assert estimator_name(m.estimator) == "slip-bias-ekf"
    assert isinstance(make_estimator(m.estimator, TrackedVehicleParams()), SlipBiasEstimator)
    assert m.controller == "improved-offset-free" and m.slip_compensation
    assert m.slip_compensation_common  # the learned differential slip is not fed back
    others = [x for n, x in METHODS.items() if n not in (m.name, "proposed+imu")]
    assert not any(x.slip_compensation_common for x in others)  # proposed+imu: + a gyro


def test_every_tunable_of_proposed_slip_changes_its_field() -> None:
    ref = REFERENCE["proposed+slip"]
    hi = {t.path: t.high for t in ref.tunable}
    m = apply_config(ref, params_to_config(hi))
    e0, e1 = ref.estimator, m.estimator
    assert m.gains.k_i == hi["gains.k_i"] and m.gains.k_e == hi["gains.k_e"]
    assert e1.slip.sigma_slip == pytest.approx(e0.slip.sigma_slip * hi["estimator.slip_noise"])
    assert e1.slip.sigma_alpha == pytest.approx(e0.slip.sigma_alpha * hi["estimator.slip_noise"])
    assert e1.slip.tau == hi["estimator.slip_tau"]
    assert e1.bias.scale == pytest.approx(hi["estimator.bias_scale"])
    assert e1.noise.inflation[3] == hi["estimator.inflation"]
    s = hi["estimator.process_noise"]
    assert e1.hypotheses[0].sigma_u == pytest.approx(e0.hypotheses[0].sigma_u * s)


def test_slip_keys_are_refused_for_an_estimator_without_slip_states() -> None:
    with pytest.raises(UserError, match=r"estimator\.slip_noise"):
        apply_config(REFERENCE["proposed"], {"estimator": {"slip_noise": 2.0}})


def test_closed_loop_runs_alike_with_and_without_the_numba_kernels(monkeypatch) -> None:
    pytest.importorskip("numba")
    from orchardnav.sim.loop import run_closed_loop
    from orchardnav.sim.scenario import load_scenario

    sc = load_scenario("straight")
    sc = replace(sc, sim=replace(sc.sim, duration=70.0))  # past the wet patch (50-65 m)
    out = {}
    for k in ("numpy", "numba"):
        monkeypatch.setenv("ORCHARDNAV_KERNELS", k)
        res = run_closed_loop(sc, [METHODS["proposed+slip"]], [100000])
        t = res.runs["proposed+slip"].trials[0]
        out[k] = (float(t.lateral.rmse), float(t.lateral.max))  # 70 s: not to the end
    np.testing.assert_allclose(out["numpy"], out["numba"], rtol=1e-6)
    assert out["numpy"][0] < 0.05 and out["numpy"][1] < 0.2


def test_the_runtime_navigator_drives_with_proposed_slip() -> None:
    """The on-vehicle API with the new method: a short straight drive from RTK fixes and
    encoder readings gives finite commands that go forward, and the slip estimate."""
    from orchardnav.paths.path import Path
    from orchardnav.runtime import Navigator

    path = Path.from_waypoints(np.array([[0.0, 0.0], [50.0, 0.0]]), ds=0.05)
    nav = Navigator(path, "proposed+slip")
    x = 0.0
    cmd = None
    for k in range(100):  # 5 s at 20 Hz, fixes at 10 Hz, the vehicle at 1 m/s
        t = 0.05 * k
        nav.add_encoders(t, 6.87, 6.87)
        if k % 2 == 0:
            nav.add_gnss(t, x, 0.01, 0.0, h_acc=0.01, heading_acc=0.0035)
        cmd = nav.command(t)
        x += 0.05 * 1.0
    assert cmd is not None and cmd.status == "go"
    assert np.isfinite(cmd.omega_left) and cmd.omega_left > 0 and cmd.omega_right > 0
    slip = nav.pipeline.slip()[0]
    assert np.all(np.isfinite(slip)) and abs(slip[2]) < 0.05

"""A new estimator plugs in through estimation.registry, without touching the pipeline.

The plug-in here is a dead-reckoning estimator (no GNSS update after the first fix): a
real, different filter, so the test sees the registry choose it, and the default's
registration still gives today's proposed method bit for bit.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from orchardnav.estimation.registry import (
    ESTIMATORS,
    Estimator,
    estimator_name,
    make_estimator,
    register_estimator,
)
from orchardnav.estimation.tracked import EstimatorConfig, PoseEstimator, UpdateCounts
from orchardnav.navigation.methods import METHODS
from orchardnav.paths.routes import straight_route
from orchardnav.runtime import Navigator
from orchardnav.sensors.fix import FixType
from orchardnav.vehicle.params import TrackedVehicleParams


@dataclasses.dataclass(frozen=True)
class DeadReckoningConfig(EstimatorConfig):
    """The tracked filter's prediction only: GNSS is used to start, never to correct."""


class DeadReckoning:
    def __init__(self, config: DeadReckoningConfig, vehicle: TrackedVehicleParams):
        self.inner = PoseEstimator(config, vehicle)
        self.updates = 0

    def __getattr__(self, name):  # init, predict, fused, slip, take, put, ... as the EKF
        return getattr(self.inner, name)

    @property
    def model_names(self) -> list[str]:
        return self.inner.model_names

    @property
    def n_models(self) -> int:
        return self.inner.n_models

    def update(self, state, batch):
        self.updates += 1
        n = batch.z.shape[0]
        no = np.zeros(n, dtype=bool)
        return state, UpdateCounts(no, no, no, np.full(n, np.nan), np.zeros(n))


@pytest.fixture
def dead_reckoning():
    register_estimator("dead-reckoning", DeadReckoningConfig)(DeadReckoning)
    yield
    from orchardnav.estimation import registry

    ESTIMATORS.pop("dead-reckoning")
    registry._BY_CONFIG.pop(DeadReckoningConfig)


def _drive(nav: Navigator, steps: int = 200) -> list[tuple[float, float, float]]:
    """Feed a vehicle standing still at (0, 0.3, 0) with a constant GNSS fix at (0, 0, 0)."""
    out = []
    for k in range(steps):
        t = 0.05 * k
        nav.add_encoders(t, 0.0, 0.0)
        if k % 2 == 0:
            nav.add_gnss(t, 0.0, 0.0 if k else 0.3, 0.0, FixType.RTK_FIXED, 0.01, 0.0035)
        nav.command(t)
        est = nav.estimate()
        out.append(tuple(est.pose) if est is not None else (np.nan,) * 3)
    return out


def test_the_default_config_builds_the_tracked_imm():
    cfg = METHODS["proposed"].estimator
    assert estimator_name(cfg) == "tracked-imm"
    est = make_estimator(cfg, TrackedVehicleParams())
    assert isinstance(est, PoseEstimator) and isinstance(est, Estimator)


def test_a_registered_estimator_runs_in_the_unchanged_pipeline(dead_reckoning):
    method = dataclasses.replace(METHODS["proposed"], estimator=DeadReckoningConfig())
    assert estimator_name(method.estimator) == "dead-reckoning"
    nav = Navigator(straight_route(50.0), method=method)
    assert isinstance(nav.pipeline.estimator, DeadReckoning)
    plug = _drive(nav)
    assert nav.pipeline.estimator.updates > 50  # every later fix went to the plug-in
    # standing still with no correction: the estimate stays at the first fix (y = 0.3)
    assert plug[-1][1] == pytest.approx(0.3, abs=1e-9)
    # the default filter follows the fixes at y = 0 instead
    ref = _drive(Navigator(straight_route(50.0), method="proposed"))
    assert abs(ref[-1][1]) < 0.05


def test_an_unregistered_config_is_refused_with_the_known_ones():
    @dataclasses.dataclass(frozen=True)
    class Unknown:
        pass

    with pytest.raises(TypeError, match="EstimatorConfig"):
        make_estimator(Unknown(), TrackedVehicleParams())

"""Parameters of the simulated world (terrain, slip, canopy). Sources: docs/world-parameters.md.

Pydantic dataclasses: typed, frozen, validated once when a scenario is loaded.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import ConfigDict, Field, model_validator
from pydantic.dataclasses import dataclass

STRICT = ConfigDict(extra="forbid", frozen=True)

Pos = Annotated[float, Field(gt=0)]
NonNeg = Annotated[float, Field(ge=0)]
Ratio = Annotated[float, Field(ge=-0.5, le=0.9)]


@dataclass(config=STRICT)
class Box:
    """Axis-aligned ENU rectangle [m]."""

    x: tuple[float, float]
    y: tuple[float, float]

    @model_validator(mode="after")
    def _ordered(self) -> Box:
        if self.x[0] >= self.x[1] or self.y[0] >= self.y[1]:
            raise ValueError("box bounds must be [min, max] with min < max")
        return self


@dataclass(config=STRICT)
class SoilPatch:
    """A patch of soil with its own base slip, drawn per trial from ``slip`` = [lo, hi]."""

    x: tuple[float, float]
    y: tuple[float, float]
    slip: tuple[Ratio, Ratio]

    @model_validator(mode="after")
    def _ordered(self) -> SoilPatch:
        Box(self.x, self.y)
        if self.slip[0] > self.slip[1]:
            raise ValueError("slip range must be [lo, hi] with lo <= hi")
        return self


@dataclass(config=STRICT)
class TerrainParams:
    """Slip of the ground truth (unknown to the estimators).

    Attributes:
        firm_slip: base slip ratio range of firm ground, drawn per trial [-].
        patches: wet/loose/severe soil patches.
        turn_slip_gain: differential slip per rad/s of yaw rate (outer +, inner -) [s/rad].
        turn_slip_angle_gain: slip angle per m/s^2 of lateral acceleration, outward [s^2/m].
        side_slope_deg: cross slope [deg]; downhill_yaw_deg: ENU direction of downhill [deg].
        slope_slip_angle_gain: slip angle per rad of lateral slope [-].
        slope_slip_gain: extra longitudinal slip per rad of lateral slope [-].
        ou_slip_sigma / ou_slip_tau: Ornstein-Uhlenbeck variation of the slip common to both
            tracks (the same soil lies under both) [-], [s].
        ou_slip_diff_sigma: OU variation of each track's own slip (left/right differ) [-].
        ou_alpha_sigma / ou_alpha_tau: OU variation of the slip angle [rad], [s].
        yaw_disturbance_sigma / yaw_disturbance_tau: OU yaw-rate disturbance [rad/s], [s].
    """

    firm_slip: tuple[Ratio, Ratio] = (0.02, 0.05)
    patches: tuple[SoilPatch, ...] = ()
    turn_slip_gain: NonNeg = 0.12
    turn_slip_angle_gain: NonNeg = 0.04
    side_slope_deg: Annotated[float, Field(ge=0, le=30)] = 0.0
    downhill_yaw_deg: float = -90.0
    slope_slip_angle_gain: NonNeg = 0.35
    slope_slip_gain: NonNeg = 0.2
    ou_slip_sigma: NonNeg = 0.01
    ou_slip_tau: Pos = 5.0
    ou_slip_diff_sigma: NonNeg = 0.003
    ou_alpha_sigma: NonNeg = 0.004
    ou_alpha_tau: Pos = 3.0
    yaw_disturbance_sigma: NonNeg = 0.01
    yaw_disturbance_tau: Pos = 0.5


@dataclass(config=STRICT)
class CanopyZone:
    """Canopy density in [0, 1] over an ENU rectangle (0 open sky, 1 closed canopy)."""

    x: tuple[float, float]
    y: tuple[float, float]
    density: Annotated[float, Field(ge=0, le=1)]


@dataclass(config=STRICT)
class CanopyParams:
    """Canopy map: density outside every zone, and the zones (the largest density wins)."""

    open_density: Annotated[float, Field(ge=0, le=1)] = 0.0
    zones: tuple[CanopyZone, ...] = ()

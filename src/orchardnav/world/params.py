"""Parameters of the simulated world (terrain and soil, canopy). Sources: docs/world-parameters.md.

Pydantic dataclasses: typed, frozen, validated once when a scenario is loaded.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import AfterValidator, ConfigDict, Field, model_validator
from pydantic.dataclasses import dataclass

STRICT = ConfigDict(extra="forbid", frozen=True)

Pos = Annotated[float, Field(gt=0)]
NonNeg = Annotated[float, Field(ge=0)]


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


def _known_soil(name: str) -> str:
    from orchardnav.world.soil import soil_class

    soil_class(name)  # ValueError naming the known classes
    return name


SoilName = Annotated[str, AfterValidator(_known_soil)]


@dataclass(config=STRICT)
class SoilPatch:
    """A patch of ground of one soil class (``world.soil.SOIL_CLASSES``) over an ENU
    rectangle; where patches overlap, the last one listed wins."""

    x: tuple[float, float]
    y: tuple[float, float]
    soil: SoilName

    @model_validator(mode="after")
    def _ordered(self) -> SoilPatch:
        Box(self.x, self.y)
        return self


@dataclass(config=STRICT)
class TerrainParams:
    """The ground of the simulated truth (unknown to the estimators); slip follows from it
    through the terramechanics model (``world.terramechanics``, docs/world-parameters.md).

    Attributes:
        ground: soil class everywhere outside the patches.
        patches: regions of other soil classes.
        side_slope_deg: slope angle [deg]; downhill_yaw_deg: ENU direction of downhill [deg].
        strength_sigma / strength_tau: Ornstein-Uhlenbeck variation of the log shear
            strength common to both tracks (the same soil lies under both) [-], [s].
        strength_diff_sigma: OU variation of each track's own log shear strength [-].
        ou_alpha_sigma / ou_alpha_tau: OU slip-angle wander from uneven ground [rad], [s].
        yaw_disturbance_sigma / yaw_disturbance_tau: OU yaw-rate disturbance (weeds, ruts,
            clods) [rad/s], [s].
    """

    ground: SoilName = "firm"
    patches: tuple[SoilPatch, ...] = ()
    side_slope_deg: Annotated[float, Field(ge=0, le=30)] = 0.0
    downhill_yaw_deg: float = -90.0
    strength_sigma: NonNeg = 0.10
    strength_tau: Pos = 5.0
    strength_diff_sigma: NonNeg = 0.03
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

"""Soil classes of the simulated world, with the published ranges of their parameters.

Each class gives a range for every terramechanical parameter; a trial draws one value per
parameter and per soil region uniformly inside the range (a field differs from day to day,
the paper's six trials were on different dates). The ranges are taken from published
tables (docs/world-parameters.md cites every one) and fixed before any gain tuning; they
are never tuned to flatter a method.

Parameters (per class, each a [lo, hi] range):

- ``cohesion`` c [kPa] and ``friction_deg`` phi [deg]: Mohr-Coulomb shear strength
  tau_max = c + sigma tan(phi) (Wong, Theory of Ground Vehicles, Table 2.3, Bekker and
  Mohr-Coulomb parameters of measured terrains);
- ``shear_modulus`` K [m]: the shear deformation modulus of the Janosi-Hanamoto relation
  tau = tau_max (1 - exp(-j / K));
- ``motion_resistance`` f_r [-]: external motion resistance of a track per unit load;
- ``lateral_resistance`` mu_max [-]: coefficient of lateral resistance of the tracks in a
  skid-steer turn about one track (Wong's mu_t at R = B/2).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from orchardnav._types import Array
from orchardnav.errors import UserError

#: order of the parameters in a drawn (..., N_SOIL_PARAMS) array
SOIL_PARAM_NAMES = (
    "cohesion",
    "friction_deg",
    "shear_modulus",
    "motion_resistance",
    "lateral_resistance",
)
N_SOIL_PARAMS = len(SOIL_PARAM_NAMES)


@dataclass(frozen=True)
class SoilClass:
    """A named soil class: the published range of each parameter (see the module docstring)."""

    name: str
    description: str
    cohesion: tuple[float, float]  # [kPa]
    friction_deg: tuple[float, float]  # [deg]
    shear_modulus: tuple[float, float]  # K [m]
    motion_resistance: tuple[float, float]  # f_r [-]
    lateral_resistance: tuple[float, float]  # mu_max [-]

    def ranges(self) -> Array:
        """(N_SOIL_PARAMS, 2) [lo, hi] in the order of :data:`SOIL_PARAM_NAMES`."""
        return np.array([getattr(self, n) for n in SOIL_PARAM_NAMES], dtype=float)

    def mid(self) -> Array:
        """(N_SOIL_PARAMS,) the middle of every range."""
        return self.ranges().mean(axis=1)


#: The soil classes (docs/world-parameters.md, "Soil classes", has the sources row by row).
SOIL_CLASSES: dict[str, SoilClass] = {
    c.name: c
    for c in (
        SoilClass(
            "firm",
            "firm, dry loam of a driven inter-row or headland",
            cohesion=(3.1, 6.1),  # Grenville loam 3.1, Michigan sandy loam 11 % 4.83,
            friction_deg=(20.0, 30.0),  # North Gower clayey loam 6.1 kPa; phi 20-29.8 deg
            shear_modulus=(0.006, 0.010),  # Wong: compacted clay ~0.6 cm, firm sand ~1 cm
            motion_resistance=(0.04, 0.07),
            lateral_resistance=(0.6, 0.8),
        ),
        SoilClass(
            "loose",
            "loose, cultivated or ploughed sandy soil",
            cohesion=(1.0, 1.7),  # LLL dry sand 1.04, LETE sand 1.3, LLL sandy loam 15 % 1.72
            friction_deg=(28.0, 31.0),  # 28, 31.1, 29 deg
            shear_modulus=(0.015, 0.025),  # Wong: loose sand ~2.5 cm
            motion_resistance=(0.10, 0.15),
            lateral_resistance=(0.4, 0.6),
        ),
        SoilClass(
            "wet",
            "wet clayey soil (after rain or irrigation)",
            cohesion=(2.1, 5.2),  # clayey soil (Thailand) 55 % 2.07, 38 % 4.14; sandy loam
            friction_deg=(10.0, 13.0),  # (Hanamoto) 32 % 5.17 kPa; phi 10-13 deg
            shear_modulus=(0.015, 0.030),  # assumption: Wong gives no K for these soils
            motion_resistance=(0.08, 0.12),
            lateral_resistance=(0.4, 0.6),
        ),
        SoilClass(
            "very-soft",
            "saturated clay or mud (stress scenario; beyond the weakest tabulated soils)",
            cohesion=(1.0, 2.1),  # extrapolated below clayey soil 55 % (2.07 kPa)
            friction_deg=(5.0, 10.0),  # heavy clay 40 % 6 deg, clayey soil 55 % 10 deg
            shear_modulus=(0.025, 0.050),  # Wong: soft terrains (disturbed snow) up to ~5 cm
            motion_resistance=(0.15, 0.25),
            lateral_resistance=(0.3, 0.5),
        ),
    )
}

SOIL_NAMES = tuple(SOIL_CLASSES)


def soil_class(name: str) -> SoilClass:
    """The soil class ``name`` (ValueError naming the known classes otherwise)."""
    try:
        return SOIL_CLASSES[name]
    except KeyError:
        raise UserError(f"unknown soil class '{name}' (known: {', '.join(SOIL_NAMES)})") from None


def draw_soil(cls: SoilClass, uniforms: Array) -> Array:
    """Soil parameters (..., N_SOIL_PARAMS) from uniforms (..., N_SOIL_PARAMS) in [0, 1)."""
    r = cls.ranges()
    return r[:, 0] + (r[:, 1] - r[:, 0]) * uniforms

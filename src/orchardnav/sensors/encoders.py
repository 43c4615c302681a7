"""Sprocket encoders: quantised counts differenced over the control period, plus noise."""

from __future__ import annotations

from typing import Annotated

import numpy as np
from numpy.typing import NDArray
from pydantic import ConfigDict, Field
from pydantic.dataclasses import dataclass

Array = NDArray[np.float64]


@dataclass(config=ConfigDict(extra="forbid", frozen=True))
class EncoderParams:
    """Counts per sprocket revolution (after quadrature) and speed noise std [rad/s]."""

    cpr: Annotated[int, Field(ge=16)] = 4096
    sigma: Annotated[float, Field(ge=0)] = 0.01


N_NORMAL = 2


def encoder_speeds(
    phi: Array, phi_prev: Array, dt: float, normals: Array, p: EncoderParams
) -> Array:
    """Measured sprocket speeds (B, 2) [rad/s] from true sprocket angles phi [rad]."""
    q = 2.0 * np.pi / p.cpr
    counts = np.floor(phi / q) - np.floor(phi_prev / q)
    return counts * q / dt + p.sigma * normals

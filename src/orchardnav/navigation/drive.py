"""The navigator's own model of the drive, for the encoder plausibility check.

A real vehicle's drive is identified or configured, not known; so the navigator does not
share the simulated world's actuator (``world.actuator``: first-order lag + rate limit +
saturation with the world's true parameters). Its model is simpler and has its own
parameters: each sprocket speed ramps towards its command (the pipeline's
``drive_latency`` late) at the drive's configured acceleration limit ``max_accel``,
saturated at ``max_speed``; no lag. The defaults are nominal values of a small BLDC or
hydraulic track drive (docs/estimation.md, "Encoder check"), deliberately not the
world's (lag 0.10 s, 15 rad/s^2); the check's tolerance
(``EstimatorConfig.encoder_tolerance``, 1.5 rad/s) absorbs the difference
(tests/test_faults.py checks it against worlds with other actuators).
"""

from __future__ import annotations

from typing import Annotated, ClassVar

import numpy as np
from numpy.typing import NDArray
from pydantic import ConfigDict, Field
from pydantic.dataclasses import dataclass

from orchardnav._types import Array

Pos = Annotated[float, Field(gt=0)]


@dataclass(config=ConfigDict(extra="forbid", frozen=True))
class DriveModel:
    """Nominal drive of the encoder check: a ramp at ``max_accel`` [rad/s^2] towards the
    command, saturated at ``max_speed`` [rad/s]."""

    max_accel: Pos = 12.0
    max_speed: Pos = 20.0

    #: the step [s] over which the check integrates the model
    STEP: ClassVar[float] = 0.01

    @classmethod
    def substeps(cls, h: Array) -> NDArray[np.intp]:
        """Steps of :attr:`STEP` (at least one) over intervals ``h`` [s]."""
        return np.maximum(1, np.rint(h / cls.STEP).astype(int))

    def response(self, omega0: Array, target: Array, dt: float, n_sub: int) -> Array:
        """Sprocket speeds (B, n_sub, 2) [rad/s] at the end of each of n_sub steps over dt
        [s], from ``omega0`` (B, 2) towards ``target`` (B, 2; non-finite = 0): closed form."""
        w = self.max_speed
        target = np.clip(np.where(np.isfinite(target), target, 0.0), -w, w)
        gap = np.asarray(omega0, dtype=float) - target  # (B, 2)
        left = self.max_accel * (dt / n_sub) * np.arange(1, n_sub + 1)  # (K,)
        mag = np.maximum(np.abs(gap)[:, None, :] - left[None, :, None], 0.0)
        return target[:, None, :] + np.sign(gap)[:, None, :] * mag


__all__ = ["DriveModel"]

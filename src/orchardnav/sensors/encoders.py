"""Sprocket encoders: quantised counts differenced over the control period, plus noise.

Faults (``EncoderParams.faults``, scenario ``[[encoders.faults]]``) act on the reading of
one or both sprockets inside a time window [start, end] [s] (docs/faults.md):

- ``zero``: the reading is exactly 0 rad/s (dead sensor, unplugged cable, a driver that
  publishes 0 when it loses the counter);
- ``stuck``: the reading freezes at the last reading before the window (a stale value
  repeated by a hung driver or bus). The caller passes its previous reading as ``last``;
  without it a stuck encoder reads 0, which is what a frozen counter differenced over the
  period gives;
- ``spike``: every ``period`` seconds from ``start`` one reading is off by ``magnitude``
  [rad/s] with alternating sign (+, -, +, ...): spurious or lost counts from EMI. With
  ``period = 0`` every reading in the window is a spike.

Faults are deterministic functions of the time, so every method and trial of a run sees
the same fault (common random numbers are kept: no extra random draws).

Plausibility check (for the estimator side, :func:`expected_speeds`, :func:`check_speeds`):
a sprocket's speed follows its command through the drive whatever the track slip, so a
reading far from the prediction of the navigator's drive model
(``navigation.drive.DriveModel``: its own nominal lag and saturation, not the simulated
world's actuator) is a sensor fault, not slip. The check replaces such a reading by the
prediction.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Literal

import numpy as np
from numpy.typing import NDArray
from pydantic import ConfigDict, Field, model_validator
from pydantic.dataclasses import dataclass

from orchardnav._types import Array

if TYPE_CHECKING:
    from orchardnav.navigation.drive import DriveModel

STRICT = ConfigDict(extra="forbid", frozen=True)
NonNeg = Annotated[float, Field(ge=0)]

_SIDES = {"left": (0,), "right": (1,), "both": (0, 1)}


@dataclass(config=STRICT)
class EncoderFault:
    """One encoder fault in the window [start, end] [s] (see the module docstring).

    Attributes:
        start, end: window [s], end > start.
        side: ``left``, ``right`` or ``both``.
        kind: ``stuck``, ``zero`` or ``spike``.
        magnitude: spike size [rad/s] (``spike`` only).
        period: time between spikes [s]; 0 = every reading (``spike`` only).
    """

    start: NonNeg
    end: NonNeg
    side: Literal["left", "right", "both"] = "left"
    kind: Literal["stuck", "zero", "spike"] = "stuck"
    magnitude: Annotated[float, Field(ge=0, allow_inf_nan=False)] = 20.0
    period: NonNeg = 0.25

    @model_validator(mode="after")
    def _ordered(self) -> EncoderFault:
        if self.end <= self.start:
            raise ValueError("encoder fault end must be after its start")
        return self

    def active(self, t: float) -> bool:
        return self.start <= t <= self.end

    def spike_sign(self, t: float, dt: float) -> float:
        """+1/-1 for the spike at time t, 0 when t carries no spike."""
        if self.period <= 0.0:
            n = round((t - self.start) / dt)
            return 1.0 if n % 2 == 0 else -1.0
        q = (t - self.start) / self.period
        n = round(q)
        # a reading carries the spike when it is the sample closest to a spike instant
        if abs(q - n) * self.period > 0.5 * dt + 1e-12:
            return 0.0
        return 1.0 if n % 2 == 0 else -1.0


@dataclass(config=STRICT)
class EncoderParams:
    """Counts per sprocket revolution (after quadrature), speed noise std [rad/s], faults."""

    cpr: Annotated[int, Field(ge=16)] = 4096
    sigma: Annotated[float, Field(ge=0)] = 0.01
    faults: tuple[EncoderFault, ...] = ()


N_NORMAL = 2


def apply_faults(
    u: Array, t: float, dt: float, faults: tuple[EncoderFault, ...], last: Array | None = None
) -> Array:
    """Readings u (B, 2) [rad/s] at time t [s] with the faults active at t applied."""
    out = u
    for f in faults:
        if not f.active(t):
            continue
        if out is u:
            out = u.copy()
        cols = list(_SIDES[f.side])
        if f.kind == "zero":
            out[:, cols] = 0.0
        elif f.kind == "stuck":
            out[:, cols] = 0.0 if last is None else np.asarray(last, dtype=float)[:, cols]
        else:
            out[:, cols] += f.spike_sign(t, dt) * f.magnitude
    return out


def encoder_speeds(
    phi: Array,
    phi_prev: Array,
    dt: float,
    normals: Array,
    p: EncoderParams,
    t: float | None = None,
    last: Array | None = None,
) -> Array:
    """Measured sprocket speeds (B, 2) [rad/s] from true sprocket angles phi [rad].

    ``t`` [s] is the time of the reading; faults apply only when it is given. ``last``
    (B, 2) is the previous reading, held by a ``stuck`` fault.
    """
    q = 2.0 * np.pi / p.cpr
    counts = np.floor(phi / q) - np.floor(phi_prev / q)
    u = counts * q / dt + p.sigma * normals
    if t is None or not p.faults:
        return u
    return apply_faults(u, t, dt, p.faults, last)


#: plausibility tolerance |reading - drive model| [rad/s] (cruise at 1 m/s is 6.7 rad/s)
DEFAULT_TOLERANCE = 1.5


def expected_speeds(
    omega: Array, target: Array, dt: float, n_sub: int, drive: DriveModel
) -> tuple[Array, Array]:
    """The navigator's drive model: sprocket speeds (B, 2) [rad/s] from ``omega`` towards
    the command ``target`` over dt [s] in n_sub steps.

    Returns (mean speed over the period, which is what an encoder reads; end speed).
    """
    seq = drive.response(omega, target, dt, n_sub)
    return seq.mean(axis=1), seq[:, -1]


def check_speeds(
    u: Array, expected: Array, tol: float | Array = DEFAULT_TOLERANCE
) -> tuple[Array, NDArray[np.bool_]]:
    """Readings (B, 2) with implausible ones (non-finite or off ``expected`` by more than
    ``tol`` [rad/s], a scalar or one per vehicle (B,)) replaced by ``expected``; returns
    (speeds, implausible mask (B, 2))."""
    u = np.asarray(u, dtype=float)
    tol = np.asarray(tol, dtype=float)
    if tol.ndim == 1:
        tol = tol[:, None]
    bad = ~(np.abs(u - expected) <= tol)  # NaN compares False: non-finite is implausible
    return np.where(bad, expected, u), bad

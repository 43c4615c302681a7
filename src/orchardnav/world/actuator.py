"""The simulated vehicle's drive (the world's truth): each sprocket's speed follows its
command with a first-order lag, a rate limit (motor torque) and saturation; the loop adds
one control period of latency. Parameters in ``TrackedVehicleParams`` (``actuator_tau``,
``max_sprocket_accel``, ``max_sprocket_speed``).

The navigator never calls this: its encoder plausibility check has its own, simpler drive
model with its own parameters (``navigation.drive.DriveModel``), as on a real vehicle,
whose drive would be identified, not known.
"""

from __future__ import annotations

import numpy as np

from orchardnav._types import Array
from orchardnav.vehicle.params import TrackedVehicleParams


def actuator_response(
    omega0: Array, target: Array, dt: float, n_sub: int, vehicle: TrackedVehicleParams
) -> Array:
    """Sprocket speeds (B, n_sub, 2) [rad/s] at the end of each of n_sub steps over dt [s],
    from ``omega0`` (B, 2) towards the command ``target`` (B, 2; non-finite = 0).

    Closed form where the rate limit does not bind; stepped sequentially where it does
    (decided per vehicle, so a trial's result does not depend on its batch).
    """
    h = dt / n_sub
    a_max = vehicle.max_sprocket_accel * h
    lag = 1.0 - np.exp(-h / vehicle.actuator_tau)
    w_max = vehicle.max_sprocket_speed
    omega0 = np.asarray(omega0, dtype=float)
    target = np.clip(np.where(np.isfinite(target), target, 0.0), -w_max, w_max)
    decay = (1.0 - lag) ** np.arange(1, n_sub + 1)  # (K,)
    seq = target[:, None, :] + (omega0 - target)[:, None, :] * decay[None, :, None]
    binds = np.any(lag * np.abs(target - omega0) > a_max, axis=-1)
    if np.any(binds):
        om = omega0[binds]
        tb = target[binds]
        part = np.empty((om.shape[0], n_sub, 2))
        for j in range(n_sub):
            om = np.clip(om + np.clip(lag * (tb - om), -a_max, a_max), -w_max, w_max)
            part[:, j] = om
        seq[binds] = part
    return seq

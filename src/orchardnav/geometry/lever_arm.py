"""Lever arm: the GNSS antenna's offset from the vehicle's reference point (the track centre).

Body frame: ``lever_forward`` [m] ahead, ``lever_left`` [m] to the left; ENU [m], yaw [rad].
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def antenna_to_reference(
    x: ArrayLike, y: ArrayLike, yaw: ArrayLike, lever_forward: float, lever_left: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Reference point (e.g. the track centre) from the antenna position, ENU [m].

    The antenna sits ``lever_forward`` [m] ahead of and ``lever_left`` [m] to the left of
    the reference point in the body frame; ``yaw`` [rad] is the vehicle heading. So
    reference = antenna - R(yaw) [lever_forward, lever_left] (the simulator's GNSS model
    puts the antenna at reference + R(yaw) [f, l]). Arrays broadcast.
    """
    x, y, yaw = (np.asarray(v, dtype=float) for v in (x, y, yaw))
    c, s = np.cos(yaw), np.sin(yaw)
    return x - (lever_forward * c - lever_left * s), y - (lever_forward * s + lever_left * c)


def reference_to_antenna(
    x: ArrayLike, y: ArrayLike, yaw: ArrayLike, lever_forward: float, lever_left: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Inverse of :func:`antenna_to_reference`: antenna position from the reference point."""
    return antenna_to_reference(x, y, yaw, -lever_forward, -lever_left)


__all__ = ["antenna_to_reference", "reference_to_antenna"]

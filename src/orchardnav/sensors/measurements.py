"""Measurement records passed from sensors (simulated or real) to the estimators."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from orchardnav._types import Array


class GnssBatch(NamedTuple):
    """One GNSS epoch for N vehicles (ENU pose from a dual-antenna receiver).

    Attributes:
        z: (N, 3) measured [x, y, theta] in ENU [m, m, rad]; NaN where absent.
        fix: (N,) int FixType codes.
        h_acc: (N,) receiver-reported horizontal 1-sigma per axis [m] (NaN unknown).
        heading_acc: (N,) receiver-reported heading 1-sigma [rad] (NaN unknown).
        arrived: (N,) bool, an epoch arrived for this vehicle at this time.
    """

    z: Array
    fix: NDArray[np.int64]
    h_acc: Array
    heading_acc: Array
    arrived: NDArray[np.bool_]

    def position_present(self) -> NDArray[np.bool_]:
        z = self.z
        return self.arrived & (self.fix > 0) & np.isfinite(z[:, 0]) & np.isfinite(z[:, 1])

    def heading_present(self) -> NDArray[np.bool_]:
        return self.arrived & np.isfinite(self.z[:, 2])

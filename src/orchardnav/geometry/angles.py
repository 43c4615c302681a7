"""The one angle wrapper of the project, and angle-aware averaging.

All angles are radians. ``wrap_angle`` maps to the half-open interval (-pi, pi].
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

TWO_PI = 2.0 * np.pi


def wrap_angle(a: ArrayLike) -> NDArray[np.float64]:
    """Wrap angle(s) [rad] to (-pi, pi]. Works element-wise on any shape."""
    a = np.asarray(a, dtype=float)
    w = a - TWO_PI * np.floor((a + np.pi) / TWO_PI)  # [-pi, pi); floor is ~8x faster than mod
    return np.where(w <= -np.pi, w + TWO_PI, w)


def angle_diff(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """Wrapped difference a - b [rad], in (-pi, pi]."""
    return wrap_angle(np.asarray(a, dtype=float) - np.asarray(b, dtype=float))


def circular_mean(angles: ArrayLike, weights: ArrayLike, axis: int = -1) -> NDArray[np.float64]:
    """Weighted circular mean [rad] of ``angles`` along ``axis`` (weights need not sum to 1)."""
    angles = np.asarray(angles, dtype=float)
    weights = np.asarray(weights, dtype=float)
    s = np.sum(weights * np.sin(angles), axis=axis)
    c = np.sum(weights * np.cos(angles), axis=axis)
    return np.arctan2(s, c)

"""Angles and frames. Radians inside; degrees and geodetic units only at the I/O edge."""

from orchardnav.geometry.angles import angle_diff, circular_mean, wrap_angle

__all__ = ["angle_diff", "circular_mean", "wrap_angle"]

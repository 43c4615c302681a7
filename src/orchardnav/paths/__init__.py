"""Reference paths: B-spline through waypoints, arc-length sampling, pose projection, routes."""

from orchardnav.paths.path import SEGMENT_KINDS, Path, Projection
from orchardnav.paths.routes import circle_route, row_route, row_segments, straight_route

__all__ = [
    "SEGMENT_KINDS",
    "Path",
    "Projection",
    "circle_route",
    "row_route",
    "row_segments",
    "straight_route",
]

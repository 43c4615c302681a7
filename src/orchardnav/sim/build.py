"""Scenario -> reference path."""

from __future__ import annotations

from pathlib import Path as FsPath

import numpy as np

from orchardnav.errors import UserError
from orchardnav.paths.path import Path
from orchardnav.paths.routes import circle_route, row_route, straight_route
from orchardnav.sim.scenario import RouteSpec


def build_path(route: RouteSpec, source_dir: str = ".") -> Path:
    """The reference path a scenario describes."""
    if route.kind == "rows":
        return row_route(
            n_rows=route.n_rows,
            row_length=route.row_length,
            spacing=route.spacing,
            r_min=route.r_min,
            headland=route.headland,
            lead_in=route.lead_in,
            lead_out=route.lead_out,
            first_turn=route.first_turn,
        )
    if route.kind == "straight":
        return straight_route(route.length)
    if route.kind == "circle":
        return circle_route(route.radius, laps=route.laps)
    file = FsPath(source_dir) / str(route.file)
    if not file.is_file():
        raise UserError(f"route.file: {file}: no such file")
    import csv

    with file.open(newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    if not rows or not {"x", "y"} <= set(rows[0]):
        raise UserError(f"{file}: needs columns x,y (ENU metres)")
    try:
        xy = np.array([[float(r["x"]), float(r["y"])] for r in rows])
    except ValueError as exc:
        raise UserError(f"{file}: {exc}") from None
    return Path.from_waypoints(xy)

"""Scenario -> reference path."""

from __future__ import annotations

from pathlib import Path as FsPath

import numpy as np

from orchardnav.errors import UserError
from orchardnav.paths.block import BlockRoute
from orchardnav.paths.path import Path
from orchardnav.paths.routes import circle_route, row_route, straight_route
from orchardnav.sim.scenario import RouteSpec


def build_block(route: RouteSpec, source_dir: str = ".") -> BlockRoute:
    """The block route of a ``rows_file`` route (files relative to ``source_dir``); its
    path carries the boundary as its geofence."""
    from orchardnav.io.rows_io import read_boundary, read_rows
    from orchardnav.paths.block import block_route

    assert route.file is not None
    rows, datum = read_rows(FsPath(source_dir) / route.file)
    poly = None
    if route.boundary:
        poly = read_boundary(FsPath(source_dir) / route.boundary, datum)
    return block_route(
        rows,
        order=route.order,
        turn=route.turn,
        r_min=route.r_min,
        boundary=poly,
        clearance=route.clearance,
        headland=route.extension,
        lead_in=route.lead_in,
        lead_out=route.lead_out,
    )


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
    if route.kind == "rows_file":
        return build_block(route, source_dir).path
    file = FsPath(source_dir) / str(route.file)
    if not file.is_file():
        raise UserError(f"route.file: {file}: no such file")
    import csv

    from orchardnav import limits

    limits.check_file(file, limits.ROUTE_FILE)
    with file.open(newline="", encoding="utf-8") as fh:
        n_lines = sum(1 for _ in fh) - 1  # cheap scan before parsing
        limits.check(n_lines, limits.WAYPOINTS, "waypoints", str(file))
        fh.seek(0)
        reader = csv.reader(fh)
        header = next(reader, [])
        limits.check(len(header), limits.CSV_COLUMNS, "header", str(file))
        cols = [h.strip() for h in header]
        if not {"x", "y"} <= set(cols):
            raise UserError(f"{file}: needs columns x,y (ENU metres)")
        ix, iy = cols.index("x"), cols.index("y")
        try:
            xy = np.array([[float(r[ix]), float(r[iy])] for r in reader if r])
        except (ValueError, IndexError) as exc:
            raise UserError(f"{file}: {exc}") from None
    if xy.shape[0] == 0:
        raise UserError(f"{file}: needs columns x,y (ENU metres)")
    return Path.from_waypoints(xy)

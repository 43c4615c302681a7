"""Scenario -> reference path."""

from __future__ import annotations

from pathlib import Path as FsPath

from orchardnav.errors import UserError
from orchardnav.navigation.setup import NavigatorSetup
from orchardnav.paths.block import BlockRoute
from orchardnav.paths.path import Path
from orchardnav.paths.routes import circle_route, row_route, straight_route
from orchardnav.sim.scenario import RouteSpec, Scenario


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
    from orchardnav.io.route_io import read_waypoints_enu

    # the one waypoint reader: x,y (ENU m) or lat,lon columns (ENU about the first point)
    xy, _ = read_waypoints_enu(file)
    return Path.from_waypoints(xy)


def navigator_setup(scenario: Scenario, path: Path | None = None) -> NavigatorSetup:
    """The navigator of ``scenario`` exactly as ``orchardnav run`` configures its pipeline
    (``path`` built from the scenario's route unless given)."""
    from orchardnav.sim.loop import pipeline_params

    return NavigatorSetup(
        path=build_path(scenario.route, scenario.source_dir) if path is None else path,
        vehicle=scenario.vehicle,
        limits=scenario.limits,
        integrity=scenario.integrity,
        params=pipeline_params(scenario),
        rate_hz=float(scenario.sim.control_hz),
        speed=float(scenario.speed),
    )

"""Scenarios: a TOML file validated by pydantic into typed, frozen parameters.

Built-ins live in ``orchardnav/sim/scenarios/*.toml``; ``orchardnav scenario show NAME``
prints one to copy and edit. An unknown key, a wrong type or an impossible value fails
with one line naming the file and the field.
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path as FsPath
from typing import Annotated, Any, Literal

from pydantic import ConfigDict, Field, TypeAdapter, ValidationError, model_validator
from pydantic.dataclasses import dataclass

from orchardnav.control.tracks import CommandLimits
from orchardnav.errors import UserError
from orchardnav.safety.integrity import IntegrityParams
from orchardnav.sensors.encoders import EncoderParams
from orchardnav.sensors.gnss import GnssParams
from orchardnav.sensors.gyro import GyroParams
from orchardnav.vehicle.params import TrackedVehicleParams
from orchardnav.world.params import CanopyParams, TerrainParams

STRICT = ConfigDict(extra="forbid", frozen=True)
Pos = Annotated[float, Field(gt=0)]
NonNeg = Annotated[float, Field(ge=0)]


@dataclass(config=STRICT)
class RouteSpec:
    """The reference path. ``rows``: the row route generator; ``straight``; ``circle``
    (counter-clockwise, ``laps`` laps); ``waypoints``: a waypoint file (``io.route_io``:
    x,y columns, ENU m, or lat,lon, ENU about the first point), fitted
    with the cubic B-spline (path relative to the scenario file); ``rows_file``: a
    block's ROWS.csv (``file``) driven in ``order`` with ``turn`` headland turns at
    ``r_min`` (``orchardnav route rows``), optionally inside a ``boundary`` GeoJSON
    polygon with ``clearance`` [m] (also the simulated navigator's geofence); ``extension``
    [m] straight beyond the deeper row end before each turn."""

    kind: Literal["rows", "straight", "circle", "waypoints", "rows_file"] = "rows"
    n_rows: Annotated[int, Field(ge=1)] = 4  # upper bound: orchardnav.limits.ROWS
    row_length: Pos = 100.0
    spacing: Pos = 3.75
    r_min: Pos = 2.5
    headland: NonNeg = 5.0
    lead_in: NonNeg = 5.0
    lead_out: NonNeg = 5.0
    first_turn: Literal["left", "right"] = "left"
    length: Pos = 130.0
    radius: Pos = 10.0
    laps: Pos = 2.0
    file: str | None = None
    order: str = "serpentine"
    turn: Literal["auto", "omega", "bulb", "pivot", "three-point"] = "auto"
    boundary: str | None = None
    clearance: NonNeg = 0.5
    extension: NonNeg = 0.0

    @model_validator(mode="after")
    def _file(self) -> RouteSpec:
        if self.kind in ("waypoints", "rows_file") and not self.file:
            raise ValueError(f"kind = {self.kind!r} needs a 'file'")
        return self


@dataclass(config=STRICT)
class InitialSpec:
    """Initial pose relative to the start of the path: fixed offsets plus a per-trial
    Gaussian spread (the paper's field trials: within 0.03 m and 1.5 deg)."""

    lateral_offset: float = 0.0
    heading_offset: float = 0.0
    sigma_lateral: NonNeg = 0.01
    sigma_heading: NonNeg = 0.0087


@dataclass(config=STRICT)
class SimSpec:
    """Rates [Hz] and duration [s] (0: until the end of the path, at most ``max_time``)."""

    world_hz: Annotated[float, Field(gt=0, le=2000)] = 100.0
    control_hz: Annotated[float, Field(gt=0, le=200)] = 20.0
    duration: NonNeg = 0.0
    max_time: Pos = 1200.0

    @model_validator(mode="after")
    def _rates(self) -> SimSpec:
        ratio = self.world_hz / self.control_hz
        if abs(ratio - round(ratio)) > 1e-9 or ratio < 1:
            raise ValueError("world_hz must be a whole multiple of control_hz")
        return self


@dataclass(config=STRICT)
class AntennaSpec:
    """What the navigator believes about the GNSS antenna (``[antenna]``; ``orchardnav
    calibrate`` measures it): lever arm ahead of / left of the reference point [m] and the
    dual-antenna heading mounting offset [rad]. The simulated receiver's true mounting is
    ``[gnss] lever_arm`` and ``heading_offset``."""

    lever_forward: float = 0.0
    lever_left: float = 0.0
    heading_offset: Annotated[float, Field(ge=-3.15, le=3.15)] = 0.0


@dataclass(config=STRICT)
class Scenario:
    """A complete closed-loop experiment definition.

    ``vehicle`` and ``antenna`` are what the navigator is configured with; the simulated
    world drives ``truth_vehicle`` (default: the same as ``vehicle``) with the receiver
    mounted as ``[gnss]`` says — set them apart to test a navigator on a vehicle it does
    not know exactly (``orchardnav run --vehicle FILE``).
    """

    name: str = "custom"
    description: str = ""
    speed: Annotated[float, Field(gt=0, le=5)] = 1.0
    route: RouteSpec = RouteSpec()
    initial: InitialSpec = InitialSpec()
    vehicle: TrackedVehicleParams = TrackedVehicleParams()
    truth_vehicle: TrackedVehicleParams | None = None
    antenna: AntennaSpec = AntennaSpec()
    limits: CommandLimits = CommandLimits()
    terrain: TerrainParams = TerrainParams()
    canopy: CanopyParams = CanopyParams()
    gnss: GnssParams = GnssParams()
    encoders: EncoderParams = EncoderParams()
    #: the yaw-rate gyro, simulated only for methods that fuse one (proposed+imu)
    gyro: GyroParams = GyroParams()
    sim: SimSpec = SimSpec()
    integrity: IntegrityParams = IntegrityParams()
    #: [methods.NAME] tables (navigation/config.py): gains, estimator noise, options
    methods: dict[str, dict[str, Any]] = Field(default_factory=dict)
    source_dir: str = "."

    @model_validator(mode="after")
    def _gnss_rate(self) -> Scenario:
        ratio = self.sim.control_hz / self.gnss.rate_hz
        if abs(ratio - round(ratio)) > 1e-9 or ratio < 1:
            raise ValueError("gnss.rate_hz must divide sim.control_hz")
        return self


def apply_vehicle_file(scenario: Scenario, vf: Any) -> Scenario:
    """``scenario`` with its navigator configured from a vehicle file (``orchardnav
    calibrate``'s ``vehicle.toml``: vehicle parameters, lever arm, heading offset); the
    simulated vehicle keeps the scenario's own parameters (``truth_vehicle``)."""
    import dataclasses

    return dataclasses.replace(
        scenario,
        truth_vehicle=scenario.truth_vehicle or scenario.vehicle,
        vehicle=vf.vehicle,
        antenna=AntennaSpec(
            lever_forward=float(vf.lever_forward),
            lever_left=float(vf.lever_left),
            heading_offset=float(vf.heading_offset),
        ),
    )


_ADAPTER = TypeAdapter(Scenario)
_BUILTIN_PKG = "orchardnav.sim.scenarios"


def builtin_names() -> list[str]:
    """Names of the built-in scenarios."""
    files = resources.files(_BUILTIN_PKG).iterdir()
    return sorted(f.name[:-5] for f in files if f.name.endswith(".toml"))


def builtin_text(name: str) -> str:
    """The TOML text of a built-in scenario."""
    if name not in builtin_names():
        raise UserError(f"unknown scenario '{name}' (built-ins: {', '.join(builtin_names())})")
    return resources.files(_BUILTIN_PKG).joinpath(f"{name}.toml").read_text(encoding="utf-8")


def _format_error(source: str, err: ValidationError) -> str:
    e = err.errors()[0]
    loc = ".".join(str(p) for p in e["loc"])
    msg = e["msg"]
    if e["type"] in ("unexpected_keyword_argument", "extra_forbidden"):
        msg = "unknown key"
    return f"{source}: {loc or '<top>'}: {msg}" + (f" (got {e['input']!r})" if _short(e) else "")


def _short(e: dict[str, Any]) -> bool:
    inp = e.get("input")
    return isinstance(inp, int | float | str | bool) and len(repr(inp)) < 40


def parse_scenario(data: dict[str, Any], source: str, source_dir: str = ".") -> Scenario:
    """Validate a scenario mapping; errors name ``source`` and the field."""
    data = dict(data)
    data.setdefault("source_dir", source_dir)
    try:
        sc = _ADAPTER.validate_python(data)
    except ValidationError as err:
        raise UserError(_format_error(source, err)) from None
    check_scenario_limits(sc, source)
    if sc.methods:
        import dataclasses

        from orchardnav.navigation.config import parse_methods_table
        from orchardnav.navigation.methods import REFERENCE

        sc = dataclasses.replace(sc, methods=parse_methods_table(sc.methods, source, REFERENCE))
    return sc


def check_scenario_limits(sc: Scenario, source: str) -> None:
    """Refuse sizes above :mod:`orchardnav.limits` (route length, rows, trial duration)
    with one line naming ``source`` and the field, before anything is built."""
    import math

    from orchardnav import limits

    r = sc.route
    if r.kind == "rows":
        limits.check(r.n_rows, limits.ROWS, "route.n_rows", source)
        limits.check(r.row_length, limits.ROW_LENGTH, "route.row_length", source)
        total = limits.route_length(
            r.n_rows, r.row_length, r.spacing, r.r_min, r.headland, r.lead_in, r.lead_out
        )
        limits.check_path(total, 0.05, "route (n_rows x row_length, turns, leads)", source)
    elif r.kind == "straight":
        limits.check_path(r.length, 0.05, "route.length", source)
    elif r.kind == "circle":
        limits.check_path(2.0 * math.pi * r.radius * r.laps, 0.05, "route (radius, laps)", source)
    limits.check(sc.sim.duration, limits.SIM_DURATION, "sim.duration", source)
    limits.check(sc.sim.max_time, limits.SIM_DURATION, "sim.max_time", source)


def load_scenario(name_or_path: str) -> Scenario:
    """A built-in by name, or a TOML file by path."""
    if name_or_path in builtin_names():
        text, source, sdir = builtin_text(name_or_path), f"<built-in {name_or_path}>", "."
    else:
        p = FsPath(name_or_path)
        if not p.exists():
            raise UserError(
                f"{name_or_path}: no such scenario file or built-in "
                f"(built-ins: {', '.join(builtin_names())})"
            )
        if p.is_dir():
            raise UserError(f"{name_or_path}: is a directory, not a scenario TOML file")
        try:
            text = p.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise UserError(f"{name_or_path}: cannot read: {exc}") from None
        source, sdir = str(p), str(p.resolve().parent)
    if not text.strip():
        raise UserError(f"{source}: empty scenario file")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"{source}: invalid TOML: {exc}") from None
    sc = parse_scenario(data, source, sdir)
    return sc if source.startswith("<built-in") else titled_after_file(sc, FsPath(source))


def describe(sc: Scenario) -> str:
    """A one-line description made from ``sc``'s values: the route, the speed and a fixed
    duration (e.g. "2 rows × 100 m, 3.75 m spacing, R_min 2.5 m, 1 m/s")."""
    r = sc.route
    if r.kind == "rows":
        turns = "" if r.turn == "auto" else f" {r.turn} turns"
        route = (
            f"{r.n_rows} rows × {r.row_length:g} m, {r.spacing:g} m spacing, "
            f"R_min {r.r_min:g} m{turns}"
        )
    elif r.kind == "straight":
        route = f"straight line of {r.length:g} m"
    elif r.kind == "circle":
        route = f"circle of radius {r.radius:g} m, {r.laps:g} laps"
    elif r.kind == "waypoints":
        route = f"waypoints of {FsPath(r.file or '').name}"
    else:
        route = f"rows of {FsPath(r.file or '').name} ({r.order})"
    duration = f", {sc.sim.duration:g} s" if sc.sim.duration > 0 else ""
    return f"{route}, {sc.speed:g} m/s{duration}"


def titled_after_file(sc: Scenario, path: FsPath) -> Scenario:
    """``sc`` (read from ``path``) named after the file, and after the scenario it was
    copied from when its ``name`` says another one ("my (from vineyard)"), and described
    by its own values (:func:`describe`): an edited copy of a built-in is never titled
    with the built-in's text. A ``description`` the user wrote (not a built-in's) is kept
    after the values."""
    import dataclasses

    stem = path.stem
    if sc.name in ("custom", stem) or sc.name.startswith(f"{stem} (from "):
        name = stem if sc.name == "custom" else sc.name
    else:  # a report's scenario.toml of "my (from vineyard)": "scenario (from my)"
        name = f"{stem} (from {sc.name.split(' (from ')[0]})"
    values = describe(sc)
    own = sc.description.strip()
    if not own or own in _builtin_descriptions():
        text = values
    elif own.startswith(values):  # written by orchardnav (a report's scenario.toml)
        text = own
    else:
        text = f"{values}; {own}"
    return dataclasses.replace(sc, name=name, description=text)


def _builtin_descriptions() -> set[str]:
    """The ``description`` of every built-in scenario."""
    return {tomllib.loads(builtin_text(n)).get("description", "") for n in builtin_names()}

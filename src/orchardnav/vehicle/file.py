"""``vehicle.toml``: a vehicle's parameters, its antenna and how they were calibrated.

Layout (every table optional except that unknown tables or keys are errors)::

    [vehicle]        # the fields of TrackedVehicleParams (SI units)
    sprocket_radius = 0.1545   # effective sprocket radius r [m]; with the nominal slip of
                               # the estimator's firm-ground model: r (1 - slip) = rolling radius
    track_gauge = 0.972        # effective gauge B [m] (skid-steer turning, not the geometric one)
    wheelbase_eq = 1.0
    max_sprocket_speed = 20.0
    max_sprocket_accel = 15.0
    actuator_tau = 0.15        # first-order lag of the drive [s]

    [antenna]
    lever_forward = 0.4        # antenna ahead of the track centre [m]
    lever_left = 0.1           # antenna left of the track centre [m]
    heading_offset = 0.02618   # dual-antenna mounting offset [rad]: yaw = raw + offset
    latency = 0.0              # GNSS latency [s]: a fix stamped t is the position at t - latency

    [calibration]              # written by `orchardnav calibrate` (informational)
    source = "drive.csv"
    nominal_slip = 0.03
    radius_left = 0.1499       # effective rolling radii r_i (1 - i_i) [m]
    radius_right = 0.1499
    actuator_latency = 0.05    # dead time of the drive [s]
    parameters = ["radius_left", ...]          # order of the correlation matrix
    correlation = [[1.0, ...], ...]
    [calibration.value] / [calibration.std] / [calibration.observable] / [calibration.reason]

Load with :func:`load_vehicle_file` (pydantic-validated; a bad file is a
:class:`~orchardnav.errors.UserError` naming the file, table and key), write with
:func:`write_vehicle_file`.
"""

from __future__ import annotations

import math
import os
import tomllib
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from orchardnav.errors import UserError
from orchardnav.toml_text import toml_value
from orchardnav.vehicle.params import TrackedVehicleParams

_ANTENNA_KEYS = ("lever_forward", "lever_left", "heading_offset", "latency")


class CalibrationInfo(BaseModel):
    """The ``[calibration]`` table: provenance and statistics of a calibration.

    ``value``/``std`` [SI units of each parameter], ``observable`` and ``reason`` are keyed
    by parameter name; ``correlation`` is ordered as ``parameters`` (the observable ones).
    """

    model_config = ConfigDict(extra="forbid", frozen=True)

    source: str = ""
    created: str = ""
    nominal_slip: float = Field(0.03, ge=0.0, lt=1.0)
    radius_left: float | None = Field(None, gt=0)
    radius_right: float | None = Field(None, gt=0)
    actuator_latency: float | None = Field(None, ge=0)
    residual_rms_position: float | None = Field(None, ge=0)
    residual_rms_heading: float | None = Field(None, ge=0)
    residual_rms_encoder: float | None = Field(None, ge=0)
    parameters: list[str] = Field(default_factory=list)
    correlation: list[list[float]] = Field(default_factory=list)
    value: dict[str, float] = Field(default_factory=dict)
    std: dict[str, float] = Field(default_factory=dict)
    observable: dict[str, bool] = Field(default_factory=dict)
    reason: dict[str, str] = Field(default_factory=dict)


class VehicleFile(BaseModel):
    """A loaded ``vehicle.toml``.

    Attributes:
        vehicle: the vehicle parameters.
        lever_forward, lever_left: antenna lever arm [m] (body frame, from the track centre).
        heading_offset: dual-antenna heading mounting offset [rad] (yaw = raw + offset).
        latency: GNSS latency [s].
        calibration: how the values were obtained (None for a hand-written file).
    """

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    vehicle: TrackedVehicleParams = Field(default_factory=TrackedVehicleParams)
    lever_forward: float = 0.0
    lever_left: float = 0.0
    heading_offset: float = Field(0.0, ge=-math.pi, le=math.pi)
    latency: float = Field(0.0, ge=0.0, le=2.0)
    calibration: CalibrationInfo | None = None


def _where(loc: tuple[Any, ...]) -> str:
    head = str(loc[0]) if loc else ""
    if head in _ANTENNA_KEYS:
        return f"[antenna] {head}"
    if head in ("vehicle", "calibration"):
        rest = ".".join(str(x) for x in loc[1:])
        return f"[{head}] {rest}" if rest else f"[{head}]"
    return head


def vehicle_file_from_dict(doc: dict[str, Any], name: str = "vehicle file") -> VehicleFile:
    """Validate a parsed TOML document (tables ``vehicle``, ``antenna``, ``calibration``)."""
    unknown = sorted(set(doc) - {"vehicle", "antenna", "calibration"})
    if unknown:
        raise UserError(
            f"{name}: unknown table or key {unknown[0]!r} (tables: vehicle, antenna, calibration)"
        )
    antenna = doc.get("antenna", {})
    for key, table in (("vehicle", doc.get("vehicle", {})), ("antenna", antenna)):
        if not isinstance(table, dict):
            raise UserError(f"{name}: [{key}] must be a table")
    bad = sorted(set(antenna) - set(_ANTENNA_KEYS))
    if bad:
        raise UserError(
            f"{name}: [antenna] {bad[0]}: unknown key (keys: {', '.join(_ANTENNA_KEYS)})"
        )
    data: dict[str, Any] = {"vehicle": doc.get("vehicle", {}), **antenna}
    if "calibration" in doc:
        data["calibration"] = doc["calibration"]
    try:
        return VehicleFile.model_validate(data)
    except ValidationError as exc:
        err = exc.errors()[0]
        raise UserError(f"{name}: {_where(tuple(err['loc']))}: {err['msg']}") from None


def load_vehicle_file(path: str | os.PathLike[str]) -> VehicleFile:
    """Read and validate ``vehicle.toml``; any problem is one :class:`UserError` line naming
    the file and the table/key."""
    path = Path(path)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise UserError(f"{path}: is a directory, not a vehicle file") from None
    except tomllib.TOMLDecodeError as exc:
        raise UserError(f"{path}: not valid TOML ({exc})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"{path}: cannot read ({exc})") from None
    return vehicle_file_from_dict(doc, str(path))


# ---------------------------------------------------------------------------- writing
_toml_value = toml_value


def _key(k: str) -> str:
    ok = k and all(c.isalnum() or c in "_-" for c in k)
    return k if ok else _toml_value(k)


def _table(name: str, items: dict[str, Any], comments: dict[str, str] | None = None) -> list[str]:
    out = [f"[{name}]"]
    sub: list[tuple[str, dict[str, Any]]] = []
    for k, v in items.items():
        if v is None:
            continue
        if isinstance(v, dict):
            sub.append((k, v))
            continue
        c = (comments or {}).get(k)
        out.append(f"{_key(k)} = {_toml_value(v)}" + (f"  # {c}" if c else ""))
    for k, v in sub:
        out.append("")
        out.append(f"[{name}.{_key(k)}]")
        out.extend(f"{_key(kk)} = {_toml_value(vv)}" for kk, vv in v.items())
    return out


_VEHICLE_COMMENTS = {
    "sprocket_radius": "effective sprocket radius r [m]",
    "track_gauge": "effective track gauge B [m]",
    "wheelbase_eq": "equivalent wheelbase [m] (steering -> yaw rate; not calibrated)",
    "max_sprocket_speed": "[rad/s]",
    "max_sprocket_accel": "[rad/s^2]",
    "actuator_tau": "first-order lag of the drive [s]",
}
_ANTENNA_COMMENTS = {
    "lever_forward": "antenna ahead of the track centre [m]",
    "lever_left": "antenna left of the track centre [m]",
    "heading_offset": "heading mounting offset [rad]: yaw = raw + offset",
    "latency": "GNSS latency [s]",
}


def write_vehicle_file(
    vf: VehicleFile, path: str | os.PathLike[str], header: str | None = None
) -> Path:
    """Write ``vf`` as ``vehicle.toml`` (round-trips through :func:`load_vehicle_file`)."""
    from dataclasses import asdict

    path = Path(path)
    lines = [f"# {ln}" for ln in (header or "orchardnav vehicle file").splitlines()]
    lines.append("")
    lines += _table("vehicle", asdict(vf.vehicle), _VEHICLE_COMMENTS)
    lines.append("")
    lines += _table("antenna", {k: getattr(vf, k) for k in _ANTENNA_KEYS}, _ANTENNA_COMMENTS)
    if vf.calibration is not None:
        lines.append("")
        cal = vf.calibration.model_dump()
        lines += _table("calibration", cal)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    except OSError as exc:
        raise UserError(f"{path}: cannot write ({exc.strerror or exc})") from None
    return path


__all__ = [
    "CalibrationInfo",
    "VehicleFile",
    "load_vehicle_file",
    "vehicle_file_from_dict",
    "write_vehicle_file",
]

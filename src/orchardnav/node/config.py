"""``node.toml``: every parameter of ``orchardnav node`` in one file (pydantic-validated).

``orchardnav node --print-config`` writes the defaults with comments; every key is also a
command-line flag (the common ones by name, any key by ``--set table.key=value``); flags
win over the file. Unknown tables or keys, wrong types and out-of-range values are a
:class:`~orchardnav.errors.UserError` naming the file, table and key.
"""

from __future__ import annotations

import math
import os
import tomllib
from pathlib import Path
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from orchardnav.errors import UserError
from orchardnav.toml_text import commented


class _M(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True)


class NodeSection(_M):
    rate_hz: float = Field(20.0, gt=0.0, le=1000.0, description="control rate [Hz]")
    method: str = Field(
        "proposed", description="navigation method (`orchardnav methods` lists them)"
    )
    speed: float = Field(1.0, gt=0.0, le=10.0, description="cruise speed [m/s]")
    estimate_only: bool = Field(False, description="run the filter, never command the tracks")
    path: str = Field(
        "", description="reference: route CSV, waypoint CSV or GeoJSON ('' : plan topic)"
    )
    datum: list[float] = Field(
        default_factory=list,
        description="[lat, lon, h] of the ENU frame ([]: route's, else first fix)",
    )
    vehicle: str = Field("", description="vehicle.toml (orchardnav calibrate): chassis, lever arm")
    resume: bool = Field(
        False,
        description="start from the route point nearest the vehicle whose direction agrees "
        "with its heading (else the route's start)",
    )
    boundary: str = Field(
        "", description="headland boundary GeoJSON polygon: leaving it is a stop ('' : none)"
    )
    crs: str = Field(
        "",
        description="projected CRS of x/y in the path and boundary files, e.g. 'EPSG:32632'"
        " (needs the crs extra; '' : local ENU or geodetic)",
    )
    stamps: Literal["receive", "header"] = Field(
        "receive", description="input time: node clock at arrival, or the message header stamp"
    )
    use_sim_time: bool = Field(False, description="the node clock follows the clock topic")
    duration: float = Field(
        0.0, ge=0.0, description="stop after this long [s] (0: run until signalled)"
    )
    status: Literal["auto", "on", "off"] = Field(
        "auto", description="status line (auto: when stdout is a TTY)"
    )
    scenario: str = Field(
        "",
        description="simulation (SIL): the navigator of `orchardnav run SCENARIO` (path, "
        "vehicle, antenna, limits, integrity, speed, rate; datum default 46, 11, 200)",
    )
    tick_on_clock: bool = Field(
        False, description="sim time: one control tick per new clock message, at its time"
    )
    diagnostics_hz: float = Field(
        1.0, gt=0.0, le=1000.0, description="diagnostics rate [Hz] (SIL: the control rate)"
    )

    @field_validator("datum")
    @classmethod
    def _datum(cls, v: list[float]) -> list[float]:
        if v and (len(v) not in (2, 3) or not all(math.isfinite(x) for x in v)):
            raise ValueError("datum must be [lat, lon] or [lat, lon, h] (finite)")
        if v and not (-90 <= v[0] <= 90 and -180 <= v[1] <= 180):
            raise ValueError("datum lat/lon out of range")
        return v


class GnssSection(_M):
    url: str = Field(
        "",
        description="serial:///dev/ttyUSB0?baud=115200, tcp://H:P, gpsd://H:2947 ('': DDS)",
    )
    epoch_idle: float = Field(
        0.05, gt=0.0, le=1.0, description="a receiver burst is over after this idle time [s]"
    )
    heading_offset: float = Field(
        0.0, description="dual-antenna mounting offset [rad] (vehicle file wins)"
    )


class DdsSection(_M):
    enabled: bool = Field(
        False, description="ROS 2 topics over DDS (--transport dds; extra orchardnav[ros2])"
    )
    ros_distro: Literal["humble", "jazzy", "kilted"] = "humble"
    domain_id: int = Field(0, ge=0, le=232)
    namespace: str = ""
    interfaces: list[str] = Field(
        default_factory=lambda: ["127.0.0.1"],
        description="network interfaces (addresses or names) DDS may use",
    )
    multicast: bool = Field(
        False, description="multicast discovery (ROS 2 default on a robot LAN; off: peers only)"
    )
    peers: list[str] = Field(
        default_factory=lambda: ["127.0.0.1"], description="unicast discovery peers"
    )
    max_participants: int = Field(
        20, ge=1, le=120, description="participant indices probed on each peer"
    )
    use_env_uri: bool = Field(
        False, description="use $CYCLONEDDS_URI as it is instead of the above"
    )
    cmd_vel: Literal["off", "twist", "twist_stamped"] = "off"
    tf: bool = Field(
        False, description="publish map -> base_link on tf (off when robot_localization owns it)"
    )
    heading_type: Literal["imu", "quaternion"] = Field("imu", description="gnss/heading type")


class CanSection(_M):
    bus: str = Field("", description="INTERFACE:CHANNEL, e.g. socketcan:can0 ('': no CAN)")
    dbc: str = ""
    encoder_message: str = ""
    encoder_left_signal: str = "left"
    encoder_right_signal: str = "right"
    encoder_scale: float = Field(1.0, description="signal unit -> rad/s")
    command_message: str = ""
    command_left_signal: str = "left"
    command_right_signal: str = "right"
    command_scale: float = Field(1.0, description="rad/s -> signal unit")
    enable_message: str = ""
    enable_signal: str = "enable"


class EnableSection(_M):
    source: Literal["none", "dds", "can"] = Field(
        "none", description="the one accepted enable/deadman source"
    )
    topic: str = Field("orchardnav/enable", description="std_msgs/Bool enable topic (DDS)")
    writers: list[str] = Field(
        default_factory=list, description="DDS: accept only these writer GUIDs ([]: any writer)"
    )


class WatchdogSection(_M):
    fix_max_age: float = Field(
        0.5, gt=0.0, description="commands zero when the last fix is older [s]"
    )
    encoder_max_age: float = Field(0.25, gt=0.0, description="... or the last encoder reading [s]")
    enable_timeout: float = Field(
        0.5, gt=0.0, description="enable/deadman silent this long = dropped [s]"
    )
    require_enable: bool = Field(
        True, description="false only in simulation: arm without an enable"
    )


class RecordSection(_M):
    file: str = Field("", description="record inputs and outputs to this .mcap ('' : off)")
    max_mb: float = Field(0.0, ge=0.0, description="rotate after this size [MB] (0: never)")
    max_s: float = Field(0.0, ge=0.0, description="rotate after this long [s] (0: never)")
    overwrite: bool = False


class NodeConfig(_M):
    node: NodeSection = Field(default_factory=NodeSection)
    gnss: GnssSection = Field(default_factory=GnssSection)
    dds: DdsSection = Field(default_factory=DdsSection)
    can: CanSection = Field(default_factory=CanSection)
    enable: EnableSection = Field(default_factory=EnableSection)
    watchdog: WatchdogSection = Field(default_factory=WatchdogSection)
    record: RecordSection = Field(default_factory=RecordSection)


def _where(loc: tuple[Any, ...]) -> str:
    parts = [str(p) for p in loc]
    return (
        (f"[{parts[0]}] " + ".".join(parts[1:])) if len(parts) > 1 else (parts[0] if parts else "")
    )


def _validate(doc: dict[str, Any], name: str) -> NodeConfig:
    try:
        return NodeConfig.model_validate(doc)
    except ValidationError as exc:
        e = exc.errors()[0]
        raise UserError(f"{name}: {_where(e['loc'])}: {e['msg']}") from None


def _parse_value(text: str) -> Any:
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text  # a bare string


def load_config(
    path: str | os.PathLike[str] | None, overrides: dict[str, Any] | None = None
) -> NodeConfig:
    """The file (or the defaults) with ``overrides`` ({"table.key": value}) applied."""
    doc: dict[str, Any] = {}
    name = "defaults"
    if path:
        p = Path(path)
        name = str(p)
        if not p.is_file():
            raise UserError(f"{p}: no such parameter file")
        try:
            doc = tomllib.loads(p.read_text(encoding="utf-8"))
        except UnicodeDecodeError:
            raise UserError(f"{p}: not a text TOML file") from None
        except tomllib.TOMLDecodeError as exc:
            raise UserError(f"{p}: TOML syntax: {exc}") from None
    cfg = _validate(doc, name)
    for key, value in (overrides or {}).items():
        if value is None:
            continue
        table, _, k = key.partition(".")
        sec = getattr(cfg, table, None)
        if not isinstance(sec, BaseModel) or k not in type(sec).model_fields:
            raise UserError(f"--set {key}: no such parameter (see orchardnav node --print-config)")
        try:
            setattr(sec, k, value)
        except ValidationError as exc:
            raise UserError(f"--set {key}={value!r}: {exc.errors()[0]['msg']}") from None
    return cfg


def parse_set(items: list[str]) -> dict[str, Any]:
    """``["table.key=value", ...]`` (TOML values; bare words are strings)."""
    out: dict[str, Any] = {}
    for it in items:
        k, eq, v = it.partition("=")
        if not eq or "." not in k:
            raise UserError(f"--set {it!r}: expected table.key=value")
        out[k.strip()] = _parse_value(v.strip())
    return out


def _toml(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(v, list):
        return "[" + ", ".join(_toml(x) for x in v) + "]"
    return repr(v)


def defaults_toml() -> str:
    """The default parameter file, commented; every line fits 80 columns (a description
    too long to follow its key goes above it, wrapped)."""
    cfg = NodeConfig()
    lines = ["# orchardnav node parameters (orchardnav node --config node.toml)", ""]
    for table, sec in cfg:
        lines.append(f"[{table}]")
        for k, f in type(sec).model_fields.items():
            lines += commented(f"{k} = {_toml(getattr(sec, k))}", f.description or "")
        lines.append("")
    return "\n".join(lines)

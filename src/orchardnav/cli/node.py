"""``orchardnav node``: run the navigator on a vehicle (docs/vehicle.md).

    orchardnav node --config node.toml [flags]     # flags win over the file
    orchardnav node --print-config > node.toml     # the defaults, commented

Heavy imports happen inside the command (``orchardnav --help`` stays instant). Bad input
is one line ``error: ...`` on stderr and exit code 2; SIGINT/SIGTERM end the node with a
final zero command and exit code 0.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer


def node(
    config: Annotated[Path | None, typer.Option("--config", help="node.toml")] = None,
    print_config: Annotated[
        bool, typer.Option("--print-config", help="write the default node.toml and exit")
    ] = False,
    transport: Annotated[
        str | None, typer.Option("--transport", help="dds: ROS 2 topics over DDS; none")
    ] = None,
    ros_distro: Annotated[
        str | None, typer.Option("--ros-distro", help="humble|jazzy|kilted")
    ] = None,
    domain_id: Annotated[int | None, typer.Option("--domain-id")] = None,
    namespace: Annotated[str | None, typer.Option("--namespace")] = None,
    interface: Annotated[
        list[str] | None, typer.Option("--interface", help="DDS network interface (repeat)")
    ] = None,
    gnss: Annotated[
        str | None,
        typer.Option(
            "--gnss", help="serial:///dev/ttyUSB0?baud=115200 | tcp://H:P | gpsd://H:2947"
        ),
    ] = None,
    can: Annotated[str | None, typer.Option("--can", help="INTERFACE:CHANNEL")] = None,
    dbc: Annotated[Path | None, typer.Option("--dbc", help="DBC file")] = None,
    path: Annotated[
        Path | None, typer.Option("--path", help="route CSV, waypoints or GeoJSON")
    ] = None,
    vehicle: Annotated[Path | None, typer.Option("--vehicle", help="vehicle.toml")] = None,
    resume: Annotated[
        bool | None,
        typer.Option(
            "--resume/--from-start",
            help="start from the route point nearest the vehicle, facing its way",
        ),
    ] = None,
    boundary: Annotated[
        Path | None, typer.Option("--boundary", help="headland boundary GeoJSON (geofence)")
    ] = None,
    record: Annotated[Path | None, typer.Option("--record", help="FILE.mcap")] = None,
    enable_topic: Annotated[
        str | None, typer.Option("--enable-topic", help="std_msgs/Bool enable topic (DDS)")
    ] = None,
    enable_source: Annotated[
        str | None, typer.Option("--enable-source", help="none|dds|can")
    ] = None,
    estimate_only: Annotated[
        bool | None, typer.Option("--estimate-only/--command", help="localisation only")
    ] = None,
    fix_max_age: Annotated[float | None, typer.Option("--fix-max-age", help="[s]")] = None,
    encoder_max_age: Annotated[float | None, typer.Option("--encoder-max-age", help="[s]")] = None,
    rate: Annotated[float | None, typer.Option("--rate", help="control rate [Hz]")] = None,
    duration: Annotated[
        float | None, typer.Option("--duration", help="stop after [s] (0: never)")
    ] = None,
    status: Annotated[str | None, typer.Option("--status", help="auto|on|off")] = None,
    overwrite: Annotated[
        bool | None, typer.Option("--overwrite", help="overwrite the recording")
    ] = None,
    set_: Annotated[
        list[str] | None,
        typer.Option("--set", help="any parameter: table.key=value (TOML value)"),
    ] = None,
) -> None:
    """Run the navigator on a vehicle: inputs from DDS/receivers/CAN, commands out."""
    from orchardnav.errors import UserError

    if print_config:
        from orchardnav.node.config import defaults_toml

        typer.echo(defaults_toml())
        return
    from orchardnav.node.config import load_config, parse_set

    if transport not in (None, "dds", "none"):
        raise UserError(f"--transport {transport!r}: expected dds or none")
    if dbc is not None and not dbc.is_file():
        raise UserError(f"--dbc {dbc}: no such file")
    ov: dict[str, Any] = {
        "dds.enabled": None if transport is None else transport == "dds",
        "dds.ros_distro": ros_distro,
        "dds.domain_id": domain_id,
        "dds.namespace": namespace,
        "dds.interfaces": list(interface) if interface else None,
        "gnss.url": gnss,
        "can.bus": can,
        "can.dbc": str(dbc) if dbc else None,
        "node.path": str(path) if path else None,
        "node.vehicle": str(vehicle) if vehicle else None,
        "node.resume": resume,
        "node.boundary": str(boundary) if boundary else None,
        "record.file": str(record) if record else None,
        "record.overwrite": overwrite,
        "enable.topic": enable_topic,
        "enable.source": enable_source,
        "node.estimate_only": estimate_only,
        "watchdog.fix_max_age": fix_max_age,
        "watchdog.encoder_max_age": encoder_max_age,
        "node.rate_hz": rate,
        "node.duration": duration,
        "node.status": status,
    }
    if enable_topic and enable_source is None:
        ov["enable.source"] = "dds"
    ov.update(parse_set(list(set_ or [])))
    cfg = load_config(config, ov)
    from orchardnav.node.app import Node

    n = Node(cfg)
    rc = n.run()
    raise typer.Exit(code=rc)


__all__ = ["node"]

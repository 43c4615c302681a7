"""``orchardnav sim-vehicle`` and ``orchardnav sil``: software in the loop (docs/vehicle.md).

    orchardnav sim-vehicle straight --lockstep --domain-id 5 --out sil/   # the vehicle
    orchardnav sil straight --seed 0 --json                               # vehicle + node

Heavy imports happen inside the commands (``orchardnav --help`` stays instant).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated

import typer

from orchardnav.cli import _options as opt


def _fail(msg: str, code: int = 2) -> None:
    typer.echo(f"error: {' '.join(str(msg).split())}", err=True)
    raise typer.Exit(code=code)


def sim_vehicle(
    scenario: Annotated[str, typer.Argument(help="built-in name or a scenario TOML")],
    seed: opt.TrialSeed = 0,
    transport: Annotated[str, typer.Option("--transport", help="dds")] = "dds",
    domain_id: opt.DomainId = 0,
    lockstep: Annotated[
        bool,
        typer.Option("--lockstep", help="sim time advances when the node has answered"),
    ] = False,
    nmea_port: Annotated[
        int | None,
        typer.Option("--nmea-port", min=0, max=65535, help="GNSS as NMEA on 127.0.0.1:P"),
    ] = None,
    out: Annotated[Path, typer.Option("--out", "-o", help="summary.json goes here")] = Path(
        "orchardnav-sil"
    ),
    method: Annotated[str, typer.Option("--method", help="the node's method (summary)")] = (
        "proposed"
    ),
) -> None:
    """The world and sensors of `orchardnav run` for one trial, as a vehicle on DDS."""
    from orchardnav.errors import UserError

    try:
        if transport != "dds":
            raise UserError(f"--transport {transport!r}: the vehicle speaks dds")
        from orchardnav.node.sim_vehicle import run_sim_vehicle

        s = run_sim_vehicle(
            scenario, seed, domain_id, lockstep, nmea_port, out, method,
            progress=lambda m: typer.echo(m, err=True),
        )  # fmt: skip
    except UserError as exc:
        _fail(str(exc))
        return
    except KeyboardInterrupt:
        _fail("sim-vehicle: interrupted before the end of the trial", 130)
        return
    from orchardnav.report.console import echo_wrapped

    t = s["methods"][method]["trials"][0]
    echo_wrapped(
        f"sim-vehicle: lateral RMSE {t['lateral']['rmse']:.4f} m, "
        f"{'finished' if t['finished'] else 'not finished'} at {t['time_s']:.2f} s; "
        f"wrote {out}/summary.json"
    )


def sil(
    scenario: Annotated[str, typer.Argument(help="built-in name or a scenario TOML")],
    seed: opt.TrialSeed = 0,
    transport: Annotated[
        str, typer.Option("--transport", help="dds | nmea (GNSS as NMEA over TCP)")
    ] = "dds",
    domain_id: opt.DomainId = 0,
    realtime: Annotated[
        bool, typer.Option("--realtime", help="wall-clock time instead of lockstep")
    ] = False,
    json_out: opt.SummaryJson = False,
    out: Annotated[
        Path | None, typer.Option("--out", "-o", help="summary.json and logs (default: tmp)")
    ] = None,
    method: Annotated[str, typer.Option("--method", help="the node's method")] = "proposed",
) -> None:
    """sim-vehicle and node as two processes on loopback DDS; prints the trial summary."""
    from orchardnav.errors import UserError
    from orchardnav.node.sil import ProcessDied, plan, run_sil

    try:
        pl = plan(scenario, seed, transport, domain_id, realtime, out, method)
        s = run_sil(pl, announce=lambda m: typer.echo(m, err=True))
    except ProcessDied as exc:
        _fail(str(exc), 1)
        return
    except UserError as exc:
        _fail(str(exc), 1 if str(exc).startswith("sil:") else 2)
        return
    if json_out:
        typer.echo(json.dumps(s, indent=2))
        return
    t = s["methods"][method]["trials"][0]
    si = s["sil"]
    lat = si["node_input_to_command_ms"]
    line = (
        f"{s['scenario']} seed {seed} ({si['mode']}, GNSS on {si['gnss']}): lateral RMSE "
        f"{t['lateral']['rmse']:.4f} m, max {t['lateral']['max']:.4f} m, "
        f"{'finished' if t['finished'] else 'not finished'} at {t['time_s']:.2f} s; "
        f"node input-to-command {lat['median']:.2f} ms median, {lat['p99']:.2f} ms p99"
    )
    if "overhead_ms" in si:
        o = si["overhead_ms"]
        line += f"; transport overhead {o['median']:.2f} ms median, {o['p99']:.2f} ms p99"
    from orchardnav.report.console import echo_wrapped

    echo_wrapped(line)


__all__ = ["sil", "sim_vehicle"]

"""``orchardnav calibrate`` (docs/calibration.md); the drive to calibrate on is
``orchardnav route calibration`` (:mod:`orchardnav.cli.routes`).

    orchardnav calibrate LOG [--encoders CSV] [--commands CSV] [--out vehicle.toml] [--json]
    orchardnav calibrate --check vehicle.toml LOG [--encoders CSV] ...

Heavy imports happen inside the commands (``orchardnav --help`` stays instant). Bad input
is one line ``error: ...`` on stderr and exit code 2.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated, Any

import typer

from orchardnav.cli import _options as opt


def _num(v: float | None, unit: str, name: str) -> str:
    """A value without its unit (the table has a unit column); "-" for None."""
    if v is None:
        return "-"
    if unit == "rad" or name.startswith(("radius", "sprocket", "gauge")):
        return f"{v:.5f}"
    return f"{v:.4f}"


def _unit_rows(t: Any, name: str, unit: str, values: list[float | None], tail: list[str]) -> None:
    """One table row per parameter (numbers, then the unit, then ``tail``); an angle
    [rad] gets a second row in degrees, so that no column has to hold both."""
    t.add_row(name, *(_num(v, unit, name) for v in values), unit if unit != "-" else "", *tail)
    if unit == "rad":
        deg = ["-" if v is None else f"{math.degrees(v):.3f}" for v in values]
        t.add_row("  in degrees", *deg, "°", *[""] * len(tail), style="dim")


def _table(columns: tuple[str, ...], last: str) -> Any:
    """A compact table: ``parameter``, the numeric ``columns``, ``unit`` and ``last``."""
    from orchardnav.report.console import compact_table

    t = compact_table("")
    t.add_column("parameter", no_wrap=True)
    for col in columns:
        t.add_column(col, justify="right", overflow="fold")
    t.add_column("unit")
    t.add_column(last, justify="right" if last == "in σ" else "left", overflow="fold")
    return t


def _print_result(res: Any) -> None:
    from orchardnav.report.console import console, print_titled

    d = res.to_dict()
    t = _table(("value", "std error", "3σ"), "status")
    for e in res.estimates():
        three = None if e.std is None else 3 * e.std
        _unit_rows(t, e.name, e.unit, [e.value, e.std, three], [e.status])
    con = console()
    print_titled(con, f"calibration of {res.source}", t)
    for e in res.estimates():
        if e.reason and e.status in ("unobservable", "held", "assumed"):
            con.print(f"{e.name}: {e.status}, {e.reason}", markup=False, highlight=False)
    rms = d["residual_rms"]
    line = (
        f"residual RMS: position {1000 * rms['position_m']:.1f} mm, heading "
        f"{math.degrees(rms['heading_rad']):.3f}°"
        if rms["heading_rad"] == rms["heading_rad"]
        else f"residual RMS: position {1000 * rms['position_m']:.1f} mm"
    )
    if rms["encoder_rad_s"] is not None:
        line += f", encoders {rms['encoder_rad_s']:.4f} rad/s"
    con.print(
        f"{line}; {d['fixes']} fixes, {d['headings']} headings, {d['windows']} windows",
        highlight=False,
    )
    names, corr = res.correlation()
    big = [
        (names[i], names[j], corr[i, j])
        for i in range(len(names))
        for j in range(i + 1, len(names))
        if abs(corr[i, j]) > 0.5
    ]
    for a, b, c in big:
        con.print(f"correlation {a} / {b}: {c:+.2f}", highlight=False)


def _print_check(rep: dict[str, Any], vehicle: Path) -> None:
    from orchardnav.report.console import console, print_titled

    t = _table(("file", "this drive", "difference"), "in σ")
    for r in rep["parameters"]:
        sig = "-" if r["sigmas"] is None else f"{r['sigmas']:.1f}"
        _unit_rows(t, r["name"], r["unit"], [r["file"], r["drive"], r["diff"]], [sig])
    con = console()
    print_titled(con, f"second drive against {vehicle}", t)
    u, o = rep["residual_rms_under_file"], rep["residual_rms_own_fit"]
    con.print(
        f"position residual RMS of this drive: {1000 * u['position_m']:.1f} mm under the "
        f"file's calibration, {1000 * o['position_m']:.1f} mm under its own",
        highlight=False,
    )


def calibrate_files(
    log: Path,
    encoders: Path | None = None,
    commands: Path | None = None,
    base: Path | None = None,
    partial: bool = False,
    nominal_slip: float = 0.03,
    window: float = 5.0,
    gnss_latency: bool = False,
    encoder_model: str = "mean",
    fmt: str | None = None,
    topics: dict[str, str] | None = None,
) -> Any:
    """Read, check and calibrate one drive; returns the :class:`CalibrationResult`."""
    from orchardnav.calibration.calibrate import calibrate
    from orchardnav.calibration.inputs import BagTopics, check_drive, load_drive
    from orchardnav.calibration.model import FitOptions
    from orchardnav.errors import UserError
    from orchardnav.vehicle.file import VehicleFile, load_vehicle_file

    if not (0.0 <= nominal_slip < 1.0):
        raise UserError(f"--nominal-slip must be in [0, 1), got {nominal_slip}")
    if not (window > 0.5):
        raise UserError(f"--window must be more than 0.5 s, got {window}")
    if encoder_model not in ("mean", "instant"):
        raise UserError(f"--encoder-model must be 'mean' or 'instant', not {encoder_model!r}")
    vf = load_vehicle_file(base) if base is not None else VehicleFile()
    tp = BagTopics(**{k: v for k, v in (topics or {}).items() if v is not None})
    data = load_drive(log, encoders, commands, fmt=fmt, topics=tp)
    checks = check_drive(
        data, partial=partial, radius=vf.vehicle.sprocket_radius, gauge=vf.vehicle.track_gauge
    )
    opts = FitOptions(window=window, fit_gnss_latency=gnss_latency)
    try:
        return calibrate(
            data,
            base=vf,
            nominal_slip=nominal_slip,
            options=opts,
            encoder_model=encoder_model,
            checks=checks,
        )
    except UserError as exc:  # the data cannot be fitted: name the log (a bug propagates)
        raise UserError(f"{log}: {exc}") from None


def calibrate_cmd(
    log: Annotated[
        Path,
        typer.Argument(
            help="GNSS log (NMEA, UBX, CSV) or a ROS 2 bag with GNSS, joint states and commands.",
            show_default=False,
        ),
    ],
    encoders: Annotated[
        Path | None,
        typer.Option(
            "--encoders", help="Encoder CSV: t, omega_left, omega_right [s, rad/s] (or a bag)."
        ),
    ] = None,
    commands: Annotated[
        Path | None,
        typer.Option("--commands", help="Command CSV: t, left, right [s, rad/s] (actuator lag)."),
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option("--out", help="Write the calibrated vehicle file (vehicle.toml)."),
    ] = None,
    as_json: opt.ResultJson = False,
    check: Annotated[
        Path | None,
        typer.Option("--check", help="A vehicle.toml to compare this (second) drive with."),
    ] = None,
    base: Annotated[
        Path | None,
        typer.Option(
            "--base", help="Vehicle file with the prior values (default: built-in vehicle)."
        ),
    ] = None,
    partial: Annotated[
        bool,
        typer.Option(
            "--partial",
            help="Accept a drive without turns; report what it cannot excite as unobservable.",
        ),
    ] = False,
    nominal_slip: Annotated[
        float,
        typer.Option(
            "--nominal-slip",
            help="Assumed firm-ground slip (radius = rolling radius / (1 - slip)).",
        ),
    ] = 0.03,
    window: Annotated[float, typer.Option("--window", help="Multiple-shooting window [s].")] = 5.0,
    gnss_latency: Annotated[
        bool, typer.Option("--gnss-latency", help="Also estimate the GNSS latency.")
    ] = False,
    encoder_model: Annotated[
        str,
        typer.Option("--encoder-model", help="mean (count difference over the period) or instant."),
    ] = "mean",
    fmt: opt.DetectedFormat = None,
    fix_topic: Annotated[str | None, typer.Option("--fix-topic")] = None,
    heading_topic: Annotated[str | None, typer.Option("--heading-topic")] = None,
    joint_topic: Annotated[str | None, typer.Option("--joint-topic")] = None,
    command_topic: Annotated[str | None, typer.Option("--command-topic")] = None,
    left_joint: Annotated[str | None, typer.Option("--left-joint")] = None,
    right_joint: Annotated[str | None, typer.Option("--right-joint")] = None,
) -> None:
    """Estimate radius, gauge, lever arm, heading offset and actuator lag from one drive."""
    from orchardnav.calibration.calibrate import check_against
    from orchardnav.vehicle.file import load_vehicle_file, write_vehicle_file

    vf = load_vehicle_file(check) if check is not None else None
    res = calibrate_files(
        log,
        encoders,
        commands,
        base if base is not None else check,
        partial,
        nominal_slip,
        window,
        gnss_latency,
        encoder_model,
        fmt,
        {
            "fix": fix_topic,
            "heading": heading_topic,
            "joints": joint_topic,
            "commands": command_topic,
            "left_joint": left_joint,
            "right_joint": right_joint,
        },
    )
    rep = None
    if vf is not None:
        from orchardnav.calibration.inputs import load_drive

        data = load_drive(log, encoders, commands, fmt=fmt)
        rep = check_against(vf, res, data)
    if out is not None:
        write_vehicle_file(
            res.vehicle_file(),
            out,
            header=f"orchardnav calibrate {log}\n(docs/calibration.md)",
        )
    if as_json:
        doc = res.to_dict()
        if rep is not None:
            doc["check"] = rep
        typer.echo(json.dumps(doc, indent=2, default=float))
        return
    _print_result(res)
    if rep is not None:
        _print_check(rep, check)  # type: ignore[arg-type]
    if out is not None:
        typer.echo(f"wrote {out}")


__all__ = ["calibrate_cmd", "calibrate_files"]

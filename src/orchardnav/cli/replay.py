"""``orchardnav replay``: the on-vehicle pipeline over a GNSS log or a navigation record
(docs/field-tools.md).

    orchardnav replay LOG [--encoders CSV] [--reference REF] [--out DIR]

Heavy imports (numpy, rosbags, mcap, rich) happen inside the command so that
``orchardnav --help`` stays instant.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Annotated, Any

import typer

from orchardnav.cli import _options as opt
from orchardnav.cli.common import print_notes, require_directory, write_json
from orchardnav.errors import UserError


def _load_encoders(enc: Path | None, log_path: Path) -> tuple[Any, str]:
    """Encoders from --encoders (CSV or bag), else from the log itself when it is a bag."""
    from orchardnav.io.detect import detect_format
    from orchardnav.io.rosbag import read_bag

    if enc is not None:
        if enc.exists() and detect_format(enc) == "rosbag":
            got = read_bag(enc, gnss=False).encoders
            if got is None or len(got) == 0:
                raise UserError(f"{enc}: no JointState wheel speeds in the bag")
            return got, str(enc)
        from orchardnav.io.wheel_csv import read_encoder_csv

        return read_encoder_csv(enc), str(enc)
    try:
        if detect_format(log_path) == "rosbag":
            got = read_bag(log_path, gnss=False).encoders
            if got is not None and len(got):
                return got, f"{log_path} (JointState)"
    except UserError:
        pass
    return None, "none (GNSS only)"


def replay_files(
    log_path: Path,
    out: Path,
    encoders: Path | None = None,
    reference: Path | None = None,
    datum_lat: float | None = None,
    datum_lon: float | None = None,
    fmt: str | None = None,
    method: str | None = None,
    vehicle: Path | None = None,
    opts: Any = None,
) -> dict[str, Any]:
    """Replay a log file; writes DIR/estimate.csv, DIR/replay.mcap, DIR/summary.json.
    ``vehicle``: a vehicle.toml whose parameters, lever arm and heading offset the
    navigator uses (for a navigation record: instead of the recorded ones). ``opts``:
    the log options (:class:`orchardnav.io.log_options.LogOptions`)."""
    from orchardnav.io.log_options import LogOptions, read_track

    opts = opts or LogOptions()
    vf = None
    if vehicle is not None:
        from orchardnav.vehicle.file import load_vehicle_file

        vf = load_vehicle_file(vehicle)
    from orchardnav.evaluation.replay import replay_log
    from orchardnav.geometry.datum import check_datum
    from orchardnav.io.bagwriter import write_replay_bag
    from orchardnav.io.detect import detect_format
    from orchardnav.io.route_io import read_route

    datum = check_datum(datum_lat, datum_lon)
    require_directory(out)  # before the replay, which can take a while
    if encoders is None and log_path.exists() and detect_format(log_path) == "rosbag":
        from orchardnav.io.navrecord import is_nav_record

        if is_nav_record(log_path):
            return _replay_record_files(log_path, out, reference, datum, method, vf)
    method = method or "proposed"
    path = None
    if reference is not None:
        path, datum = read_route(reference, datum, crs=opts.crs)
    log = read_track(log_path, fmt, opts)
    if path is not None and datum is None and log.has_geodetic:
        raise UserError(
            f"{reference}: the reference is in local x,y and the log in lat/lon; give "
            "--datum-lat/--datum-lon (the origin of the reference's x,y)"
        )
    enc, enc_label = _load_encoders(encoders, log_path)
    res = replay_log(log, encoders=enc, reference=path, datum=datum, method=method, vehicle=vf)
    out.mkdir(parents=True, exist_ok=True)
    files = [res.to_csv(out / "estimate.csv")]
    files.append(write_replay_bag(res, out / "replay.mcap", reference=path, overwrite=True))
    summary = res.summary()
    summary.update(
        notes=list(log.notes),
        encoders=enc_label,
        reference=str(reference) if reference is not None else None,
        method=method if enc is not None else f"{method}/gnss-only",
    )
    summary["files"] = [str(f) for f in [*files, out / "summary.json"]]
    write_json(summary, out / "summary.json")
    return summary


def _replay_record_files(
    log_path: Path,
    out: Path,
    reference: Path | None,
    datum: Any,
    method: str | None,
    vehicle: Any = None,
) -> dict[str, Any]:
    """Replay a navigation record (``run --bag``, the node's ``--record``) as the vehicle."""
    import math

    from orchardnav.evaluation.replay import replay_record
    from orchardnav.io.bagwriter import write_record_bag
    from orchardnav.io.navrecord import read_nav_record
    from orchardnav.io.route_io import read_route

    rec = read_nav_record(log_path)
    path = None
    if reference is not None:
        path, _ = read_route(reference, datum or rec.datum)
    res = replay_record(rec, reference=path, method=method, vehicle=vehicle)
    require_directory(out)
    out.mkdir(parents=True, exist_ok=True)
    est = out / "estimate.csv"
    with est.open("w") as fh:
        cols = ["t", "x", "y", "theta", "cov_xx", "cov_xy", "cov_yy", "cov_thth",
                "cmd_left", "cmd_right", *(f"mu_{n}" for n in res.mode_names)]  # fmt: skip
        fh.write(",".join(cols) + "\n")
        for k in range(res.t.size):
            P = res.cov[k]
            vals = [res.t[k], *res.pose[k], P[0, 0], P[0, 1], P[1, 1], P[2, 2],
                    *res.commands[k], *res.mode_probs[k]]  # fmt: skip
            fh.write(",".join("" if not math.isfinite(v) else repr(float(v)) for v in vals))
            fh.write("\n")
    meta = dict(rec.meta, source="orchardnav replay", replayed=str(log_path), method=res.method)
    bag = write_record_bag(
        out / "replay.mcap",
        gnss=rec.gnss,
        encoders=rec.encoders,
        t=res.t,
        commands=res.commands,
        pose=res.pose,
        cov=res.cov,
        datum=rec.datum,
        reference=path,
        meta=meta,
        overwrite=True,
    )
    summary = res.summary()
    summary["files"] = [str(f) for f in (est, bag, out / "summary.json")]
    write_json(summary, out / "summary.json")
    return summary


#: The navigation record's comparison rows of ``replay``: summary key -> label with unit.
_RECORD_DIFFS = {
    "max_command_diff": "max command diff [rad/s]",
    "max_pose_diff": "max pose diff [m, rad]",
}


def _print_replay(s: dict[str, Any]) -> None:
    from rich.markup import escape
    from rich.table import Table

    from orchardnav.report.console import console, print_titled, wrote

    t = Table(show_header=False)
    t.add_column("item", no_wrap=True)
    t.add_column("value", justify="right")
    t.add_row("method", s["method"])
    title = f"replay of {s['source']}"
    if s.get("kind") == "navigation record":
        t.add_row("path", s["path"])
        for k in ("gnss_epochs", "encoder_samples", "commands", "compared"):
            t.add_row(k.replace("_", " "), str(s[k]))
        for k, label in _RECORD_DIFFS.items():
            v = s[k]
            t.add_row(escape(label), "-" if v is None else f"{v:.3g}")
        print_titled(console(), title, t)
        wrote(s["files"])
        return
    enc = s["encoders"]
    if s["encoder_samples"]:
        enc = f"{enc} ({s['encoder_samples']} samples used)"
    t.add_row("encoders", escape(enc))
    t.add_row("reference", escape(s["reference"] or "-"))
    t.add_row("GNSS epochs", str(s["gnss_epochs"]))
    t.add_row("estimates", str(s["estimates"]))
    t.add_row("positions used", str(s["accepted"]))
    for k, v in s["rejected"].items():
        if v:
            t.add_row(f"rejected: {k}", str(v))
    if s["final"]:
        f = s["final"]
        t.add_row(
            "final pose",
            f"x {f['x']:.3f} m, y {f['y']:.3f} m, θ {f['theta']:.4f} rad",
        )
        t.add_row(
            "final 1σ",
            f"{f['sigma_x']:.4f} m, {f['sigma_y']:.4f} m, {f['sigma_theta']:.4f} rad",
        )
    if s["datum"]:
        t.add_row("datum", f"lat {s['datum']['lat']:.9f}, lon {s['datum']['lon']:.9f}")
    print_titled(console(), title, t)
    print_notes(s)
    wrote(s["files"])


@opt.with_log_options
def replay_cmd(
    log: Annotated[
        Path,
        typer.Argument(help="GNSS log (NMEA, UBX, bag, CSV).", show_default=False),
    ],
    encoders: Annotated[
        Path | None,
        typer.Option(
            "--encoders",
            help="Sprocket speeds: CSV t,omega_left,omega_right [s, rad/s] or a bag with "
            "JointState (default: the log's own JointState when it is a bag).",
        ),
    ] = None,
    reference: Annotated[
        Path | None,
        typer.Option("--reference", help="Reference route (route CSV, waypoints, GeoJSON)."),
    ] = None,
    out: Annotated[
        Path | None,
        typer.Option(
            "--out", help="Output directory (default: ./<log name>_replay).", show_default=False
        ),
    ] = None,
    datum_lat: Annotated[
        float | None, typer.Option("--datum-lat", help="Datum latitude [deg].")
    ] = None,
    datum_lon: opt.DatumLon = None,
    fmt: opt.LogFormat = None,
    method: Annotated[
        str | None,
        typer.Option(
            "--method",
            help="Method to run (default: the record's own for a navigation record, "
            "else proposed).",
            show_default=False,
        ),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print the summary as JSON.")] = False,
    vehicle: Annotated[
        Path | None,
        typer.Option(
            "--vehicle",
            help="vehicle.toml (orchardnav calibrate): vehicle parameters, lever arm, "
            "heading offset.",
            show_default=False,
        ),
    ] = None,
    *,
    opts: Any,
) -> None:
    """Run the on-vehicle pipeline over a log or a navigation record (run --bag): the
    estimate, commands where a path is known, estimate.csv and a ROS 2 bag (MCAP)."""
    target = out if out is not None else Path.cwd() / f"{log.stem or 'log'}_replay"
    summary = replay_files(
        log, target, encoders, reference, datum_lat, datum_lon, fmt, method, vehicle, opts
    )
    if as_json:
        typer.echo(json.dumps(summary, indent=2, allow_nan=False))
    else:
        _print_replay(summary)


__all__ = ["replay_cmd", "replay_files"]

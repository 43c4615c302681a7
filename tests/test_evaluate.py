"""Drive evaluation: synthesised drives with known errors, segments, trim, exclusions, CLI."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path as FsPath

import numpy as np
import pytest

from orchardnav.errors import UserError
from orchardnav.evaluation.drive import drive_errors, evaluate_drive, segment_bounds
from orchardnav.geometry.datum import to_geodetic
from orchardnav.io.record import GnssLog
from orchardnav.io.route_io import write_route_csv
from orchardnav.paths import Path, row_route, row_segments, straight_route

DATUM = (46.0664, 11.1211, 0.0)


@pytest.fixture(scope="module")
def route() -> Path:
    return row_route(n_rows=4, row_length=100.0, spacing=3.75, r_min=2.5)


def drive(
    path: Path,
    offset=0.0,
    noise: float = 0.0,
    heading_noise: float = 0.0,
    step: float = 0.1,
    seed: int = 0,
    geodetic: bool = False,
    fix: np.ndarray | None = None,
    s: np.ndarray | None = None,
) -> GnssLog:
    """A drive along ``path`` at 1 m/s, 10 Hz: ``offset`` [m] left of it (scalar or per
    epoch), isotropic position noise and heading noise (seeded), RTK fixed by default."""
    rng = np.random.default_rng(seed)
    s = np.arange(0.0, path.length, step) if s is None else s
    x, y, h, _ = path.sample(s)
    off = np.broadcast_to(np.asarray(offset, dtype=float), s.shape)
    x = x - off * np.sin(h) + rng.normal(0.0, noise, s.size)
    y = y + off * np.cos(h) + rng.normal(0.0, noise, s.size)
    head = h + rng.normal(0.0, heading_noise, s.size)
    fix = np.full(s.size, 4) if fix is None else fix
    t = 1.7e9 + s  # 1 m/s
    if geodetic:
        lat, lon = to_geodetic(x, y, DATUM)
        return GnssLog.from_columns(
            t, lat=lat, lon=lon, height=np.full(s.size, 280.0), fix=fix, heading=head
        )
    return GnssLog.from_columns(t, x=x, y=y, fix=fix, heading=head)


def _invariants(stats: dict) -> None:
    la = stats["lateral"]
    assert la["min"] <= la["mean"] <= la["rmse"] <= la["max"]


def test_offset_left_gives_signed_mean_and_rmse(route):
    res = evaluate_drive(route, drive(route, offset=0.30, noise=0.005, seed=1))
    assert res["lateral"]["signed_mean"] == pytest.approx(0.30, abs=0.005)
    assert res["lateral"]["rmse"] == pytest.approx(0.30, abs=0.005)
    assert res["lateral"]["mean"] == pytest.approx(0.30, abs=0.005)
    assert res["lateral"]["std"] < 0.01
    _invariants(res)
    # the heading is unaffected by a parallel offset
    assert res["heading"]["mean"] < 1e-3
    # right of the path: negative signed mean, same RMSE
    right = evaluate_drive(route, drive(route, offset=-0.30, noise=0.005, seed=1))
    assert right["lateral"]["signed_mean"] == pytest.approx(-0.30, abs=0.005)
    assert right["lateral"]["rmse"] == pytest.approx(0.30, abs=0.005)
    for seg in res["segments"]:  # also in the omega turns
        assert seg["lateral"]["signed_mean"] == pytest.approx(0.30, abs=0.005)


def test_offset_left_in_lat_lon_about_a_datum(route):
    res = evaluate_drive(route, drive(route, offset=0.30, geodetic=True), datum=DATUM)
    assert res["lateral"]["signed_mean"] == pytest.approx(0.30, abs=0.002)
    assert res["lateral"]["rmse"] == pytest.approx(0.30, abs=0.002)
    assert res["datum"] == {"lat": DATUM[0], "lon": DATUM[1], "h": 0.0}
    with pytest.raises(UserError, match="datum"):
        evaluate_drive(route, drive(route, geodetic=True), datum=None)


def test_drive_on_the_reference_gives_errors_at_the_noise_level(route):
    sigma, sigma_h = 0.02, 0.004
    res = evaluate_drive(route, drive(route, noise=sigma, heading_noise=sigma_h, seed=42))
    la, he = res["lateral"], res["heading"]
    n = res["epochs_used"]
    assert n == res["epochs_total"] > 4000
    # the lateral component of isotropic noise has the per-axis sigma
    assert la["rmse"] == pytest.approx(sigma, rel=0.05)
    assert la["mean"] == pytest.approx(sigma * np.sqrt(2 / np.pi), rel=0.05)
    assert abs(la["signed_mean"]) < 3 * sigma / np.sqrt(n)
    # in the rows; in the turns along-track noise moves the foot point, and with it the
    # path heading, by kappa * ds (0.4 1/m x 0.02 m = 8 mrad), as it should
    rows = res["rows"]["heading"]
    assert rows["mean"] == pytest.approx(sigma_h * np.sqrt(2 / np.pi), rel=0.05)
    assert rows["max"] < 6 * sigma_h
    assert he["mean"] > rows["mean"]
    # no noise, no error
    exact = evaluate_drive(route, drive(route))
    assert exact["lateral"]["max"] < 1e-6 and exact["heading"]["max"] < 1e-6


def test_per_segment_statistics_on_a_row_route(route):
    bounds = segment_bounds(route)
    s = np.arange(0.0, route.length, 0.1)
    seg = route.segment[np.round(s / route.ds).astype(int)]
    rows = row_segments(route)
    offset = np.zeros(s.size)
    for k, sid in enumerate(rows):  # row k: 0.1 (k + 1) m to the left; turns and leads 0
        offset[seg == sid] = 0.1 * (k + 1)
    res = evaluate_drive(route, drive(route, offset=offset, s=s))
    kinds = [sg["kind"] for sg in res["segments"]]
    assert kinds == ["lead", "row", "turn", "row", "turn", "row", "turn", "row", "lead"]
    for k, sid in enumerate(rows):
        sg = res["segments"][sid]
        assert sg["id"] == sid
        assert sg["lateral"]["signed_mean"] == pytest.approx(0.1 * (k + 1), abs=1e-6)
        assert sg["lateral"]["std"] < 1e-6
        assert sg["length_m"] == pytest.approx(100.0, abs=route.ds)
        assert (sg["s_start"], sg["s_end"]) == pytest.approx(bounds[sid])
        assert sg["epochs"] == pytest.approx(1000, abs=2)
        _invariants(sg)
    for sid in (2, 4, 6):
        assert res["segments"][sid]["lateral"]["max"] < 1e-6
    assert sum(sg["epochs"] for sg in res["segments"]) == res["epochs_used"]
    # the rows together: offsets 0.1 .. 0.4 m
    assert res["rows"]["lateral"]["mean"] == pytest.approx(0.25, abs=1e-3)
    assert res["rows"]["lateral"]["max"] == pytest.approx(0.4, abs=1e-6)
    assert res["rows"]["epochs"] == sum(res["segments"][i]["epochs"] for i in rows)


def test_trim_removes_the_segment_ends(route):
    s = np.arange(0.0, route.length, 0.1)
    bounds = segment_bounds(route)
    seg = route.segment[np.round(s / route.ds).astype(int)]
    lo = np.array([b[0] for b in bounds])[seg]
    hi = np.array([b[1] for b in bounds])[seg]
    near_end = (s < lo + 2.0) | (s > hi - 2.0)
    offset = np.where(near_end, 0.5, 0.05)  # large errors within 2 m of every segment end
    log = drive(route, offset=offset, s=s)
    plain = evaluate_drive(route, log)
    assert plain["lateral"]["max"] == pytest.approx(0.5)
    trimmed = evaluate_drive(route, log, trim=2.5)
    assert trimmed["lateral"]["max"] == pytest.approx(0.05)
    assert trimmed["lateral"]["min"] == pytest.approx(0.05)
    expect = int(np.sum((s < lo + 2.5) | (s > hi - 2.5)))
    assert trimmed["excluded"]["trimmed"] == pytest.approx(expect, abs=4)
    assert trimmed["epochs_used"] + trimmed["epochs_excluded"] == trimmed["epochs_total"]
    err = drive_errors(route, log, trim=2.5)
    u = err.used
    assert np.all(err.s[u] >= lo[u] + 2.5 - 1e-9) and np.all(err.s[u] <= hi[u] - 2.5 + 1e-9)
    with pytest.raises(UserError, match="trim"):
        evaluate_drive(route, log, trim=-1.0)


def test_epochs_without_fix_are_excluded_and_counted(route):
    s = np.arange(0.0, route.length, 0.1)
    fix = np.full(s.size, 4)
    fix[100:137] = 0  # 37 epochs with fix NONE (coordinates kept, as readers do)
    fix[500:520] = 3  # 20 RTK float
    log = drive(route, offset=0.1, s=s, fix=fix)
    cols = log.columns()
    x = np.array(cols["x"])
    x[2000:2013] = np.nan  # 13 epochs that claim a fix but have no position
    cols["x"] = x
    cols["x"][100:137] = 50.0  # a fix-NONE position far off must not count
    log = GnssLog.from_columns(cols.pop("t"), **cols)
    res = evaluate_drive(route, log)
    n = s.size
    assert res["excluded"]["no_fix"] == 50
    assert res["epochs_used"] == n - 50
    assert res["epochs_excluded"] == 50
    assert res["lateral"]["max"] == pytest.approx(0.1, abs=1e-9)
    assert res["fix_counts"] == {
        "rtk_fixed": n - 57,
        "rtk_float": 20,
        "dgps": 0,
        "single": 0,
        "none": 37,
    }
    assert res["fix_share"]["none"] == pytest.approx(37 / n)
    assert res["fix_share_used"]["rtk_float"] == pytest.approx(20 / (n - 50))
    assert sum(res["fix_share"].values()) == pytest.approx(1.0)


def test_epochs_beyond_the_ends_and_time_order():
    line = straight_route(50.0)
    s = np.arange(-5.0, 55.0, 0.1)  # 5 m before the start and after the end
    t = s + 10.0
    y = np.full(s.size, -0.2)  # right of the line
    order = np.random.default_rng(0).permutation(s.size)  # log rows out of time order
    log = GnssLog.from_columns(t[order], x=s[order], y=y[order], fix=np.full(s.size, 4))
    res = evaluate_drive(line, log)
    inside = np.sum((s >= -1e-6) & (s <= 50.0 + 1e-6))
    assert res["excluded"]["beyond_ends"] == s.size - inside
    assert res["epochs_used"] == inside
    assert res["lateral"]["signed_mean"] == pytest.approx(-0.2)
    assert res["heading"]["epochs"] == 0 and res["heading"]["mean"] is None
    assert res["distance_m"] == pytest.approx(50.0, abs=0.1)
    assert "rows" not in res and len(res["segments"]) == 1


def test_lever_arm_correction(route):
    # antenna 0.3 m left of and 0.6 m ahead of the track centre that follows the path
    s = np.arange(0.0, route.length, 0.1)
    x, y, h, _ = route.sample(s)
    ax = x + 0.6 * np.cos(h) - 0.3 * np.sin(h)
    ay = y + 0.6 * np.sin(h) + 0.3 * np.cos(h)
    log = GnssLog.from_columns(s, x=ax, y=ay, fix=np.full(s.size, 4), heading=h)
    raw = evaluate_drive(route, log)
    assert raw["lateral"]["mean"] > 0.25
    fixed = evaluate_drive(route, log, lever_forward=0.6, lever_left=0.3)
    assert fixed["lateral"]["max"] < 1e-6
    # without a receiver heading the path heading is used
    log_nh = GnssLog.from_columns(s, x=ax, y=ay, fix=np.full(s.size, 4))
    rows = evaluate_drive(route, log_nh, lever_forward=0.6, lever_left=0.3)["rows"]
    assert rows["lateral"]["max"] < 1e-3


def test_static_real_log_against_a_line_through_it(gnss_file):
    """The 'static' RTK log creeps ~0.34 m in 60 s (docs/field-logs.md): against the
    straight line from its first to its last fix the lateral error stays centimetric
    (measured: mean 0.027 m, max 0.054 m; 3 epochs wander off the line's ends)."""
    from orchardnav.io import read_log

    log = read_log(gnss_file("nmea_navsat_driver-static-rtk.nmea"))
    datum = log.datum()
    from orchardnav.geometry.datum import to_enu

    x, y = to_enu(log.lat, log.lon, datum)
    line = Path.from_waypoints([[x[0], y[0]], [x[-1], y[-1]]], ds=0.005)
    res = evaluate_drive(line, log, datum=datum)
    assert res["epochs_total"] == 120 and res["fix_counts"]["rtk_fixed"] == 120
    assert res["epochs_used"] + res["excluded"]["beyond_ends"] == 120
    assert res["lateral"]["max"] < 0.08
    assert res["lateral"]["mean"] < 0.04
    assert res["excluded"]["beyond_ends"] < 10
    _invariants(res)


# ------------------------------------------------------------------------------ CLI
def cli(*args: str, cwd: FsPath | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "orchardnav", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=300,
    )


def assert_one_line_error(proc: subprocess.CompletedProcess, *fragments: str) -> None:
    assert proc.returncode == 2, proc.stdout + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("error: ")
    assert "Traceback" not in proc.stderr + proc.stdout
    for f in fragments:
        assert f in lines[0], lines[0]


def test_cli_evaluate_json_and_outputs(tmp_path, route):
    ref = write_route_csv(route, tmp_path / "route.csv", DATUM)
    log = drive(route, offset=0.30, noise=0.002, heading_noise=0.002, geodetic=True, seed=5)
    track = log.to_csv(tmp_path / "drive.csv")
    out = tmp_path / "ev"
    proc = cli(
        "evaluate", "--reference", str(ref), "--track", str(track), "--json", "--trim", "1",
        "--out", str(out),
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    res = json.loads(proc.stdout)
    for key in ("max", "min", "mean", "std", "rmse", "signed_mean"):
        assert isinstance(res["lateral"][key], float)
    for key in ("mean", "std", "max"):
        assert isinstance(res["heading"][key], float)
    for key in ("epochs_used", "epochs_excluded", "fix_share", "segments"):
        assert key in res
    assert res["lateral"]["signed_mean"] == pytest.approx(0.30, abs=0.005)
    assert res["lateral"]["rmse"] == pytest.approx(0.30, abs=0.005)
    assert len(res["segments"]) == 9 and res["excluded"]["trimmed"] > 0
    # the datum was recovered from the route CSV's own lat/lon + x/y columns
    assert res["datum"]["lat"] == pytest.approx(DATUM[0], abs=1e-9)
    assert res["datum"]["lon"] == pytest.approx(DATUM[1], abs=1e-9)
    for name in ("evaluation.json", "errors.csv", "path.png", "lateral_error.png"):
        assert (out / name).stat().st_size > 0, name
    assert json.loads((out / "evaluation.json").read_text())["epochs_used"] == res["epochs_used"]
    header = (out / "errors.csv").read_text().splitlines()[0]
    assert header == "t,x,y,fix,s,segment,e_y,e_theta,used,reason"

    # the table (no --json): Table-1 columns in mm / mrad
    proc = cli("evaluate", "--reference", str(ref), "--track", str(track))
    assert proc.returncode == 0, proc.stderr
    for text in ("RMSE", "signed", "θmean", "rows", "all", "[mm]", "excluded"):
        assert text in proc.stdout


@pytest.mark.slow
def test_cli_evaluate_errors(tmp_path, route):
    ref = write_route_csv(route, tmp_path / "route.csv", DATUM)
    ref_xy = write_route_csv(route, tmp_path / "route_xy.csv", None)
    track = drive(route, geodetic=True).to_csv(tmp_path / "drive.csv")
    assert_one_line_error(
        cli("evaluate", "--reference", str(ref), "--track", str(tmp_path / "missing.log")),
        "missing.log",
    )
    (tmp_path / "empty.csv").write_text("")
    assert_one_line_error(
        cli("evaluate", "--reference", str(tmp_path / "empty.csv"), "--track", str(track)),
        "empty",
    )
    # local x,y reference with a lat/lon log needs the datum ...
    assert_one_line_error(
        cli("evaluate", "--reference", str(ref_xy), "--track", str(track)), "--datum-lat"
    )
    # ... and works with it
    proc = cli(
        "evaluate", "--reference", str(ref_xy), "--track", str(track), "--json",
        "--datum-lat", str(DATUM[0]), "--datum-lon", str(DATUM[1]),
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["lateral"]["max"] < 1e-3
    # a drive that never reaches the reference (all before its start): nothing to evaluate
    (tmp_path / "line.csv").write_text("x,y\n0,0\n50,0\n")
    before = GnssLog.from_columns(
        np.arange(10.0), x=np.arange(-20.0, -10.0), y=np.zeros(10), fix=np.full(10, 4)
    ).to_csv(tmp_path / "before.csv")
    assert_one_line_error(
        cli("evaluate", "--reference", str(tmp_path / "line.csv"), "--track", str(before)),
        "no epoch",
        "beyond the ends 10",
    )


def test_windowed_projection_keeps_the_lap_on_an_overlapping_path():
    """Two laps of the same circle: a global nearest-point search cannot tell the laps
    apart; the projection along the drive must progress into the second lap."""
    from orchardnav.paths import circle_route

    circle = circle_route(radius=6.0, laps=2.0)
    s = np.arange(0.0, circle.length, 0.1)
    log = drive(circle, offset=0.05, noise=0.003, s=s, seed=9)
    err = drive_errors(circle, log)
    lap = 2 * np.pi * 6.0
    assert np.all(np.diff(err.s) > -0.05)  # progress, never a jump back one lap
    assert np.max(np.abs(err.s - s)) < 0.05
    assert np.sum(err.s > lap + 1.0) == np.sum(s > lap + 1.0)
    res = evaluate_drive(circle, log)
    assert res["lateral"]["signed_mean"] == pytest.approx(0.05, abs=0.002)


def test_cli_evaluate_takes_the_lever_arm_from_a_vehicle_file(tmp_path, route):
    """`evaluate --vehicle vehicle.toml` (orchardnav calibrate's file) applies its lever arm
    exactly as --lever-forward/--lever-left do; giving both is one error line."""
    from orchardnav.vehicle.file import VehicleFile, write_vehicle_file

    s = np.arange(0.0, route.length, 0.1)
    x, y, h, _ = route.sample(s)
    ax = x + 0.6 * np.cos(h) - 0.3 * np.sin(h)
    ay = y + 0.6 * np.sin(h) + 0.3 * np.cos(h)
    lat, lon = to_geodetic(ax, ay, DATUM)
    log = GnssLog.from_columns(s, lat=lat, lon=lon, fix=np.full(s.size, 4), heading=h)
    track = log.to_csv(tmp_path / "drive.csv")
    ref = write_route_csv(route, tmp_path / "route.csv", DATUM)
    vt = tmp_path / "vehicle.toml"
    write_vehicle_file(VehicleFile(lever_forward=0.6, lever_left=0.3), vt)
    base = ("evaluate", "--reference", str(ref), "--track", str(track), "--json")
    by_file = cli(*base, "--vehicle", str(vt))
    by_flags = cli(*base, "--lever-forward", "0.6", "--lever-left", "0.3")
    assert by_file.returncode == 0 and by_flags.returncode == 0, by_file.stderr
    a, b = json.loads(by_file.stdout), json.loads(by_flags.stdout)
    assert a["lateral"] == b["lateral"] and a["lateral"]["max"] < 1e-3
    assert_one_line_error(cli(*base, "--vehicle", str(vt), "--lever-left", "0.3"), "--vehicle")

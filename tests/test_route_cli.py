"""``orchardnav route generate`` / ``route fit``, the route files and their readers."""

from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path as FsPath

import numpy as np
import pytest
from typer.testing import CliRunner

from orchardnav.cli import app
from orchardnav.errors import UserError
from orchardnav.geometry.frames import azimuth_deg_to_yaw
from orchardnav.io.route_io import (
    ROUTE_COLUMNS,
    read_route,
    read_waypoints_enu,
    to_enu,
    to_geodetic,
    write_route_csv,
    write_route_geojson,
)
from orchardnav.paths import Path, row_route

LAT0, LON0 = 46.0664, 11.1211
runner = CliRunner()


def cli(*args: str, cwd: FsPath | None = None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "orchardnav", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=300,
    )


def assert_one_line_error(proc, *fragments: str) -> None:
    """Works for a CompletedProcess (subprocess) and a CliRunner result."""
    code = getattr(proc, "returncode", getattr(proc, "exit_code", None))
    out = proc.stdout
    assert code == 2, out + proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("error: ")
    assert "Traceback" not in out + proc.stderr
    for f in fragments:
        assert f in lines[0], lines[0]


def read_rows(path: FsPath) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def test_generate_writes_csv_geojson_png(tmp_path):
    prefix = tmp_path / "out" / "vineyard"
    proc = cli(
        "route", "generate", "--rows", "4", "--length", "100", "--spacing", "3.75",
        "--r-min", "2.5", "--azimuth", "30", "--origin-lat", str(LAT0),
        "--origin-lon", str(LON0), "--out", str(prefix),
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert "minimum radius 2.5 m respected" in proc.stdout
    for ext in (".csv", ".geojson", ".png"):
        assert prefix.with_suffix(ext).stat().st_size > 0, ext
    assert prefix.with_suffix(".png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    rows = read_rows(prefix.with_suffix(".csv"))
    assert tuple(rows[0]) == ROUTE_COLUMNS
    # the paper's vineyard: four 100 m rows with omega turns come to about 480 m
    path, datum = read_route(prefix.with_suffix(".csv"))
    assert 470.0 < path.length < 490.0
    kinds = ("lead", "row", "turn", "row", "turn", "row", "turn", "row", "lead")
    assert path.segment_kinds == kinds
    assert datum[:2] == pytest.approx((LAT0, LON0), abs=1e-9)  # recovered from the file
    assert np.max(np.abs(path.curvature)) <= 1 / 2.5 + 1e-9
    assert path.radius_violations(2.5) == []
    # the azimuth rotates the route: rows run 30 deg east of north, row 1 starts at the origin
    yaw = float(azimuth_deg_to_yaw(30.0))
    row1 = path.segment == 1
    assert np.allclose(path.heading[row1], yaw)
    start = np.flatnonzero(row1)[0]
    assert math.hypot(path.x[start], path.y[start]) < path.ds
    # the first turn is to the left: row 2 lies left of row 1 (seen along the rows)
    row2 = np.flatnonzero(path.segment == 3)
    left = -math.sin(yaw) * path.x[row2[0]] + math.cos(yaw) * path.y[row2[0]]
    assert left == pytest.approx(3.75, abs=1e-6)
    # lat/lon columns are the x/y columns about the origin
    lat = np.array([float(r["lat"]) for r in rows])
    lon = np.array([float(r["lon"]) for r in rows])
    x, y = to_enu(lat, lon, (LAT0, LON0, 0.0))
    assert np.max(np.hypot(x - path.x, y - path.y)) < 1e-6
    assert {r["kind"] for r in rows} == {"lead", "row", "turn"}
    # GeoJSON: one WGS-84 LineString, [lon, lat]
    gj = json.loads(prefix.with_suffix(".geojson").read_text())
    assert gj["type"] == "Feature" and gj["geometry"]["type"] == "LineString"
    coords = np.array(gj["geometry"]["coordinates"])
    assert coords.shape == (len(path), 2)
    assert coords[0] == pytest.approx([lon[0], lat[0]], abs=1e-12)
    back, _ = read_route(prefix.with_suffix(".geojson"), datum=datum)
    assert back.length == pytest.approx(path.length, abs=0.01)


def test_generate_without_origin_and_right_turns(tmp_path):
    prefix = tmp_path / "local"
    result = runner.invoke(
        app,
        ["route", "generate", "--rows", "3", "--length", "50", "--spacing", "6",
         "--r-min", "2.5", "--first-turn", "right", "--out", str(prefix)],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    assert prefix.with_suffix(".csv").is_file() and prefix.with_suffix(".png").is_file()
    assert not prefix.with_suffix(".geojson").exists()  # no datum, no GeoJSON
    rows = read_rows(prefix.with_suffix(".csv"))
    assert rows[0]["lat"] == "" and rows[0]["lon"] == ""
    path, datum = read_route(prefix.with_suffix(".csv"))
    assert datum is None
    # spacing 6 >= 2 r_min: U-turns; the second row is on the right (y < 0)
    assert path.y[np.flatnonzero(path.segment == 3)[0]] == pytest.approx(-6.0, abs=1e-6)


def test_route_csv_round_trip_is_exact(tmp_path):
    route = row_route(n_rows=2, row_length=20.0, spacing=3.5, r_min=2.5)
    f = write_route_csv(route, tmp_path / "r.csv", (LAT0, LON0, 0.0))
    back, datum = read_route(f)
    assert datum[:2] == pytest.approx((LAT0, LON0), abs=1e-9)
    for name in ("s", "x", "y", "heading", "curvature", "segment"):
        assert np.array_equal(getattr(back, name), getattr(route, name)), name
    assert back.segment_kinds == route.segment_kinds
    # another datum re-expresses the same route (shifted frame, same geometry)
    other, d2 = read_route(f, datum=(LAT0 + 0.001, LON0, 0.0))
    assert d2[0] == LAT0 + 0.001
    assert other.length == pytest.approx(route.length, abs=1e-6)
    assert other.y[0] == pytest.approx(route.y[0] - 111.1, abs=0.5)
    # edited x,y that no longer match lat,lon are refused
    text = f.read_text().splitlines()
    cells = text[5].split(",")
    cells[2] = str(float(cells[2]) + 1.0)
    text[5] = ",".join(cells)
    (tmp_path / "edited.csv").write_text("\n".join(text) + "\n")
    with pytest.raises(UserError, match="disagree"):
        read_route(tmp_path / "edited.csv")


def test_fit_waypoints_xy_and_latlon(tmp_path):
    xy = np.array([[0, 0], [20, 0], [40, 1], [60, 0], [80, 0]], dtype=float)
    (tmp_path / "wp.csv").write_text("x,y\n" + "\n".join(f"{a},{b}" for a, b in xy) + "\n")
    proc = cli("route", "fit", str(tmp_path / "wp.csv"), "--out", str(tmp_path / "fit"))
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "fit.csv").is_file() and (tmp_path / "fit.png").is_file()
    assert not (tmp_path / "fit.geojson").exists()
    path, _ = read_route(tmp_path / "fit.csv")
    ref = Path.from_waypoints(xy)
    assert path.length == pytest.approx(ref.length)
    pr = path.project(xy[:, 0], xy[:, 1], 0.0)  # the spline passes through the waypoints
    assert np.max(np.abs(pr.distance)) < 1e-3
    # lat,lon waypoints (semicolons, other column names) -> datum = first point
    lat, lon = to_geodetic(xy[:, 0], xy[:, 1], (LAT0, LON0, 0.0))
    body = "\n".join(f"{float(a)!r};{float(b)!r}" for a, b in zip(lat, lon, strict=True))
    (tmp_path / "wp_ll.csv").write_text(f"# survey\nLatitude;Longitude\n{body}\n")
    result = runner.invoke(
        app, ["route", "fit", str(tmp_path / "wp_ll.csv"), "--out", str(tmp_path / "ll")]
    )
    assert result.exit_code == 0, result.output
    gj = json.loads((tmp_path / "ll.geojson").read_text())
    assert gj["properties"]["datum"]["lat"] == pytest.approx(LAT0)
    p2, d2 = read_route(tmp_path / "ll.csv")
    assert d2[:2] == pytest.approx((LAT0, LON0), abs=1e-9)
    assert p2.length == pytest.approx(ref.length, abs=1e-3)
    # GeoJSON Point features, in order, are waypoints too
    feats = [
        {"type": "Feature", "geometry": {"type": "Point", "coordinates": [float(b), float(a)]}}
        for a, b in zip(lat, lon, strict=True)
    ]
    (tmp_path / "pts.geojson").write_text(
        json.dumps({"type": "FeatureCollection", "features": feats})
    )
    p3, d3 = read_route(tmp_path / "pts.geojson")
    assert d3[:2] == pytest.approx((LAT0, LON0)) and p3.length == pytest.approx(ref.length, 1e-6)
    wp, _ = read_waypoints_enu(tmp_path / "pts.geojson")
    assert np.allclose(wp, xy, atol=1e-6)


def test_fit_reports_radius_violations_and_strict_fails(tmp_path):
    # a 5 m x 3 m U: the corners need a radius well below 2.5 m
    (tmp_path / "tight.csv").write_text("x,y\n0,0\n5,0\n5,3\n0,3\n")
    proc = cli("route", "fit", str(tmp_path / "tight.csv"), "--out", str(tmp_path / "t"))
    assert proc.returncode == 0, proc.stderr
    assert "radius violation: s = " in proc.stdout
    assert "< r_min 2.5 m" in proc.stdout
    assert "warning:" in proc.stderr
    assert (tmp_path / "t.csv").is_file()
    proc = cli(
        "route", "fit", str(tmp_path / "tight.csv"), "--out", str(tmp_path / "s"), "--strict"
    )
    assert_one_line_error(proc, "minimum turning radius 2.5 m", "tightest radius")
    assert proc.stdout == ""
    assert not (tmp_path / "s.csv").exists() and not (tmp_path / "s.png").exists()
    # a smaller r_min accepts the same corners
    result = runner.invoke(
        app,
        ["route", "fit", str(tmp_path / "tight.csv"), "--out", str(tmp_path / "ok"),
         "--r-min", "1.0", "--strict"],
    )  # fmt: skip
    assert result.exit_code == 0, result.output
    # generate: a route always respects its own r_min, so --strict passes
    result = runner.invoke(
        app,
        ["route", "generate", "--rows", "2", "--length", "10", "--spacing", "2",
         "--r-min", "2.5", "--out", str(tmp_path / "g"), "--strict"],
    )  # fmt: skip
    assert result.exit_code == 0, result.output


@pytest.mark.parametrize(
    ("name", "content", "fragment"),
    [
        ("missing.csv", None, "no such file"),
        ("empty.csv", b"", "empty file"),
        ("comments.csv", b"# nothing\n\n", "empty file"),
        ("image.csv", b"\x89PNG\r\n\x1a\n\x00\x00\xff\xfe", "not a text file"),
        ("numbers.csv", b"1 2\n3 4\n", "header"),
        ("cols.csv", b"a,b\n1,2\n3,4\n", "no lat,lon or x,y columns"),
        ("text.csv", b"x,y\n0,0\n1,abc\n", "line 3"),
        ("ragged.csv", b"x,y\n0,0\n1\n", "line 3"),
        ("header_only.csv", b"x,y\n", "no waypoints"),
        ("one.csv", b"x,y\n1,2\n", "at least 2 distinct"),
        ("same.csv", b"lat,lon\n46.1,11.2\n46.1,11.2\n46.1,11.2\n", "at least 2 distinct"),
        ("dup.csv", b"x,y\n0,0\n5,0\n5,0\n10,1\n", "waypoints 2 and 3 are duplicates"),
        ("nan.csv", b"x,y\n0,0\n,1\n2,2\n", "waypoint 2"),
        ("range.csv", b"lat,lon\n146,11\n46,11\n", "out of range"),
        ("poly.geojson", b'{"type": "Polygon", "coordinates": []}', "Polygon"),
        ("broken.geojson", b'{"type": "LineString", "coord', "not valid JSON"),
        ("onept.geojson", b'{"type": "LineString", "coordinates": [[11.2, 46.1]]}', "2 distinct"),
    ],
)
def test_malformed_waypoints_are_one_line_errors(tmp_path, name, content, fragment):
    f = tmp_path / name
    if content is not None:
        f.write_bytes(content)
    result = runner.invoke(app, ["route", "fit", str(f), "--out", str(tmp_path / "o")])
    assert_one_line_error(result, fragment)
    assert result.stdout == ""
    assert not (tmp_path / "o.csv").exists()


def test_malformed_input_through_the_real_entry_point(tmp_path):
    """The same errors via ``python -m orchardnav`` (cli.main): one line, exit code 2."""
    assert_one_line_error(
        cli("route", "fit", str(tmp_path / "nope.csv"), "--out", str(tmp_path / "x")),
        "no such file",
    )
    (tmp_path / "dup.geojson").write_text(
        '{"type": "LineString", "coordinates": [[11.2, 46.1], [11.2, 46.1], [11.21, 46.1]]}'
    )
    assert_one_line_error(
        cli("route", "fit", str(tmp_path / "dup.geojson"), "--out", str(tmp_path / "x")),
        "duplicates",
    )
    assert_one_line_error(
        cli("route", "generate", "--rows", "0", "--length", "100", "--spacing", "3",
            "--r-min", "2.5", "--out", str(tmp_path / "x")),
        "n_rows",
    )  # fmt: skip
    assert_one_line_error(cli("route", "generate", "--rows", "2"), "--length")


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--first-turn", "up"], "--first-turn"),
        (["--origin-lat", "46.1"], "both the datum latitude and longitude"),
        (["--origin-lat", "95", "--origin-lon", "11"], "latitude"),
        (["--spacing", "-1"], "spacing"),
        (["--r-min", "0"], "r_min"),
    ],
)
def test_generate_bad_arguments(tmp_path, args, fragment):
    base = {"--rows": "2", "--length": "20", "--spacing": "3", "--r-min": "2.5"}
    for i in range(0, len(args), 2):
        base[args[i]] = args[i + 1]
    argv = ["route", "generate", *[v for kv in base.items() for v in kv]]
    result = runner.invoke(app, [*argv, "--out", str(tmp_path / "g")])
    assert_one_line_error(result, fragment)


def test_out_prefix_that_is_a_directory(tmp_path):
    (tmp_path / "wp.csv").write_text("x,y\n0,0\n10,0\n")
    result = runner.invoke(app, ["route", "fit", str(tmp_path / "wp.csv"), "--out", str(tmp_path)])
    assert_one_line_error(result, "is a directory")


def test_geojson_written_by_us_reads_back_as_samples(tmp_path):
    route = row_route(n_rows=2, row_length=20.0, spacing=3.5, r_min=2.5)
    datum = (LAT0, LON0, 0.0)
    f = write_route_geojson(route, tmp_path / "r.geojson", datum)
    back, d = read_route(f)
    first = [float(v) for v in to_geodetic(route.x[0], route.y[0], datum)]
    assert d[:2] == pytest.approx(tuple(first), abs=1e-12)
    assert back.length == pytest.approx(route.length, abs=1e-3)
    # resampled as a polyline (no spline ringing at the line/arc joins)
    assert np.max(np.abs(back.curvature)) < 1 / 2.5 * 1.01

"""Field logs as real vehicles write them (issue 17): CSV layouts, ISO times, fix names,
heading units, time windows, coverage plans evaluated per strip, projected coordinates."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from field_fixture import OFFSETS, write
from orchardnav.cli import app
from orchardnav.errors import UserError
from orchardnav.io.csvlog import fix_name, iso_to_unix, read_csv
from orchardnav.io.log_options import parse_columns, time_window
from orchardnav.io.plan_io import plan_spacing, read_plan
from orchardnav.sensors.fix import FixType

runner = CliRunner()


@pytest.fixture(scope="module")
def field(tmp_path_factory):
    """(tractor_log.csv, coverage_plan.csv) of the seeded fixture."""
    return write(tmp_path_factory.mktemp("field"))


def evaluate(*args: str):
    r = runner.invoke(app, ["evaluate", *args])
    assert r.exit_code == 0, r.output
    return r


# ---------------------------------------------------------------------- acceptance
def test_tractor_log_against_its_strip_plan_gives_each_offset_back(field, tmp_path):
    log, plan = field
    r = evaluate("--reference", str(plan), "--track", str(log), "--heading-unit",
                 "azimuth_deg", "--json", "--out", str(tmp_path / "ev"))  # fmt: skip
    res = json.loads(r.stdout)
    strips = {s["id"]: s for s in res["strips"]}
    assert list(strips) == ["101", "102", "103", "104", "105", "106"]
    for sid, offset in OFFSETS.items():
        assert strips[sid]["lateral"]["signed_mean"] == pytest.approx(offset, abs=1e-3), sid
        assert strips[sid]["passes"] == 1
        assert strips[sid]["heading"]["epochs"] == strips[sid]["epochs"] > 200
        assert strips[sid]["heading"]["mean"] < 0.005  # 0.1 deg noise: ~1.4 mrad
    assert strips["106"]["epochs"] == 0 and not strips["106"]["include"]
    ex = res["excluded"]
    assert ex["no_fix"] == 6  # the Invalid rows
    assert ex["headland"] > 300  # turns, lead-in and run-outs
    assert res["epochs_used"] + sum(ex.values()) == res["epochs_total"]
    assert res["plan"]["spacing_m"] == pytest.approx(3.0, abs=1e-4)
    assert res["plan"]["direction_from"] == "heading"
    assert (
        "columns used: t=time, lat=lat, lon=lon, fix=fix_quality, heading=heading_deg"
        in (res["notes"][0])
    )
    assert (tmp_path / "ev" / "path.png").stat().st_size > 10_000
    errors = (tmp_path / "ev" / "errors.csv").read_text().splitlines()
    assert len(errors) == res["epochs_total"] + 1 and "headland" in errors[1]


def test_table_per_strip_fits_80_columns_and_says_which_column(field):
    log, plan = field
    r = evaluate("--reference", str(plan), "--track", str(log), "--heading-unit", "azimuth_deg")
    lines = r.stdout.splitlines()
    assert max(len(ln) for ln in lines) <= 80 and "…" not in r.stdout
    row = next(ln for ln in lines if ln.startswith(" 103 "))
    assert row.split()[1] == "3"  # the third pass of the drive
    assert row.split()[8] == "49.8"  # signed mean [mm] of strip 103 (offset 50 mm)
    assert "[mm]" in r.stdout and "[mrad]" in r.stdout
    assert "note: columns used: t=time" in r.stdout and r.stderr == ""


def test_heading_column_of_another_layout_is_not_guessed(field):
    log, plan = field
    r = evaluate("--reference", str(plan), "--track", str(log), "--json")
    res = json.loads(r.stdout)
    assert any("ignored 'heading_deg'" in n and "--heading-unit" in n for n in res["notes"])
    # without a heading the strips are found from the track direction; offsets still there
    assert res["plan"]["direction_from"] == "track"
    assert res["heading"]["epochs"] == 0
    for s in res["strips"][:5]:
        assert s["lateral"]["signed_mean"] == pytest.approx(OFFSETS[s["id"]], abs=1e-3)


def test_time_window_and_trim(field):
    log, plan = field
    full = read_csv(log, heading_unit="azimuth_deg")
    t0 = full.t[0]
    iso = "2026-08-03T17:53:41.391+00:00"  # 30 s after the first epoch (19:53:11 +02:00)
    assert iso_to_unix(iso) == pytest.approx(t0 + 30.0, abs=1e-6)
    res = json.loads(
        evaluate(
            "--reference",
            str(plan),
            "--track",
            str(log),
            "--heading-unit",
            "azimuth_deg",
            "--from",
            iso,
            "--until",
            str(t0 + 60.0),
            "--trim",
            "2",
            "--json",
        ).stdout
    )
    assert res["epochs_total"] == int(np.sum((full.t >= t0 + 30 - 1e-6) & (full.t <= t0 + 60)))
    assert res["excluded"]["trimmed"] > 0
    used = [s for s in res["strips"] if s["epochs"]]
    assert used and all(abs(s["lateral"]["signed_mean"] - OFFSETS[s["id"]]) < 1e-3 for s in used)


# ---------------------------------------------------------------------- CSV reading
@pytest.mark.parametrize(
    ("text", "fix"),
    [
        ("RTK Fixed", FixType.RTK_FIXED), ("fixed_rtk", FixType.RTK_FIXED),
        ("RTK-FIXED", FixType.RTK_FIXED), ("Fixed", FixType.RTK_FIXED),
        ("rtk float", FixType.RTK_FLOAT), ("Float", FixType.RTK_FLOAT),
        ("DGPS", FixType.DGPS), ("GPS", FixType.SINGLE), ("Single", FixType.SINGLE),
        ("SPS", FixType.SINGLE), ("Invalid", FixType.NONE), ("No Fix", FixType.NONE),
        ("NONE", FixType.NONE), ("rtk_fixed", FixType.RTK_FIXED),
    ],
)  # fmt: skip
def test_fix_names(text, fix):
    assert fix_name(text) == fix


def test_unknown_fix_name_is_one_line_naming_file_line_value(tmp_path):
    p = tmp_path / "log.csv"
    p.write_text("# a comment\ntime,lat,lon,fix_quality\n0,48,8,RTK Fixed\n1,48,8,Gazelle\n")
    with pytest.raises(UserError, match=r"log\.csv: line 4: column 'fix_quality': unknown fix "
                                        r"'Gazelle'"):  # fmt: skip
        read_csv(p)
    q = tmp_path / "codes.csv"
    q.write_text("t,lat,lon,fix\n0,48,8,4\n")
    with pytest.raises(UserError, match=r"line 2: column 'fix': unknown fix '4'"):
        read_csv(q, fix_codes="names")


def test_iso_times_and_spellings(tmp_path):
    p = tmp_path / "iso.csv"
    p.write_text(
        "Timestamp;Latitude;Lng;Status;Azimuth\n"
        "2026-08-03T17:53:11.391+00:00;48.1;8.1;RTK Fixed;0\n"
        "2026-08-03 19:53:11.491+02:00;48.1;8.1;rtk float;90\n"
        "2026-08-03T17:53:11.591Z;48.1;8.1;DGPS;180\n"
        "2026-08-03T17:53:11.691;48.1;8.1;GPS;270\n"
        "1785779591.8;48.1;8.1;GPS;270\n"  # a number among ISO times: a bad row
    )
    log = read_csv(p, heading_unit="azimuth_deg")
    t0 = 1785779591.391
    assert iso_to_unix("2026-08-03T17:53:11.391+00:00") == pytest.approx(t0, abs=1e-6)
    np.testing.assert_allclose(log.t - t0, [0.0, 0.1, 0.2, 0.3], atol=1e-6)
    assert log.time_base == "unix" and log.bad_lines == 1
    assert log.fix.tolist() == [4, 3, 2, 1]
    np.testing.assert_allclose(log.heading, [math.pi / 2, 0.0, -math.pi / 2, math.pi], atol=1e-12)
    assert log.notes[0].startswith("columns used: t=Timestamp, lat=Latitude, lon=Lng, fix=Status")
    deg = read_csv(p, heading_unit="deg")
    np.testing.assert_allclose(deg.heading, np.radians([0, 90, 180, 270]))


def test_own_layout_heading_in_radians_is_kept(tmp_path):
    p = tmp_path / "own.csv"
    p.write_text("t,lat,lon,fix,heading\n0,48,8,4,1.25\n")
    assert read_csv(p).heading[0] == 1.25
    q = tmp_path / "other.csv"
    q.write_text("t,lat,lon,fix,heading,engine_rpm\n0,48,8,4,1.25,900\n")
    other = read_csv(q)
    assert np.isnan(other.heading[0]) and other.notes[0].startswith("ignored 'heading'")
    assert read_csv(p).notes == ()  # nothing found under another name: nothing to say


def test_columns_option_and_time_window_errors(tmp_path):
    assert parse_columns("t=time, fix=fix_quality") == {"t": "time", "fix": "fix_quality"}
    with pytest.raises(UserError, match="'fix' is not FIELD=COLUMN"):
        parse_columns("t=time,fix")
    p = tmp_path / "rel.csv"
    p.write_text("t,lat,lon\n0,48,8\n1,48,8\n2,48,8\n")
    log = read_csv(p)
    assert len(time_window(log, "0.5", "2")) == 2
    with pytest.raises(UserError, match="ISO time needs a log in UTC"):
        time_window(log, "2026-08-03T17:53:11Z")
    with pytest.raises(UserError, match="no epoch between"):
        time_window(log, "5")
    r = runner.invoke(app, ["inspect", str(p), "--columns", "t=when"])
    assert r.exit_code == 2 and "no column 'when' (mapped to 't')" in r.stderr


# ---------------------------------------------------------------------- plans
def test_geojson_plans_equal_the_strip_table(field, tmp_path):
    from orchardnav.geometry.frames import enu_to_geodetic

    _, plan_csv = field
    plan = read_plan(plan_csv)
    lat_a, lon_a, _ = enu_to_geodetic(plan.a[:, 0], plan.a[:, 1], 0 * plan.a[:, 0], *plan.datum)
    lat_b, lon_b, _ = enu_to_geodetic(plan.b[:, 0], plan.b[:, 1], 0 * plan.b[:, 0], *plan.datum)
    lines = [[[lon_a[k], lat_a[k]], [lon_b[k], lat_b[k]]] for k in range(len(plan))]
    multi = tmp_path / "plan.geojson"
    multi.write_text(json.dumps({"type": "MultiLineString", "coordinates": lines}))
    feats = tmp_path / "plan_features.geojson"
    feats.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"scanline": sid, "include": sid != "106"},
         "geometry": {"type": "LineString", "coordinates": ln}}
        for sid, ln in zip(plan.ids, lines, strict=True)]}))  # fmt: skip
    m, f = read_plan(multi), read_plan(feats)
    assert m.ids == ("1", "2", "3", "4", "5", "6") and m.include.all()
    assert f.ids == plan.ids and f.include.tolist() == plan.include.tolist()
    for other in (m, f):
        np.testing.assert_allclose(other.a, plan.a, atol=1e-6)
        np.testing.assert_allclose(other.b, plan.b, atol=1e-6)
    assert plan_spacing(plan) == pytest.approx(3.0, abs=1e-4)


def test_projected_plan_with_crs_gives_the_same_result(field, tmp_path):
    pyproj = pytest.importorskip("pyproj")
    log, plan_csv = field
    plan = read_plan(plan_csv)
    from orchardnav.geometry.frames import enu_to_geodetic

    tr = pyproj.Transformer.from_crs("EPSG:4326", "EPSG:25832", always_xy=True)
    out = tmp_path / "plan_utm.csv"
    rows = ["id,start_x,start_y,end_x,end_y,include"]
    for k, sid in enumerate(plan.ids):
        e, n = np.r_[plan.a[k, 0], plan.b[k, 0]], np.r_[plan.a[k, 1], plan.b[k, 1]]
        la, lo, _ = enu_to_geodetic(e, n, np.zeros(2), *plan.datum)
        (xa, xb), (ya, yb) = tr.transform(lo, la)
        rows.append(f"{sid},{xa:.4f},{ya:.4f},{xb:.4f},{yb:.4f},{int(plan.include[k])}")
    out.write_text("\n".join(rows) + "\n")
    args = ["--track", str(log), "--heading-unit", "azimuth_deg", "--json"]
    a = json.loads(evaluate("--reference", str(plan_csv), *args).stdout)
    b = json.loads(evaluate("--reference", str(out), "--crs", "EPSG:25832", *args).stdout)
    for sa, sb in zip(a["strips"], b["strips"], strict=True):
        assert sa["epochs"] == sb["epochs"]
        if sa["epochs"]:
            assert sb["lateral"]["signed_mean"] == pytest.approx(
                sa["lateral"]["signed_mean"], abs=1e-4
            )
    r = runner.invoke(app, ["evaluate", "--reference", str(out), "--crs", "EPSG:99999", *args])
    assert r.exit_code == 2 and "--crs EPSG:99999: not a coordinate reference system" in r.stderr


def test_bad_plans_are_one_line(tmp_path):
    p = tmp_path / "flags.csv"
    p.write_text("strip,x1,y1,x2,y2,include\n1,0,0,10,0,maybe\n2,0,3,10,3,1\n")
    with pytest.raises(UserError, match=r"flags\.csv: line 2: include flag 'maybe'"):
        read_plan(p)
    q = tmp_path / "dup.csv"
    q.write_text("strip,x1,y1,x2,y2\n1,0,0,10,0\n1,0,3,10,3\n")
    with pytest.raises(UserError, match="strip id '1' appears more than once"):
        read_plan(q)


# ---------------------------------------------------------------------- tables and help
def test_run_tables_fit_80_columns_in_mm(tmp_path):
    import os
    import subprocess
    import sys

    env = {**os.environ, "COLUMNS": "80"}
    r = subprocess.run(
        [sys.executable, "-m", "orchardnav", "run", "straight", "--trials", "2", "--no-plots",
         "--out", str(tmp_path / "o")],
        capture_output=True, text=True, env=env, timeout=600,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    table = [ln for ln in r.stdout.splitlines() if not ln.startswith("wrote ")]  # long paths
    assert "…" not in r.stdout and max(len(ln) for ln in table) <= 80
    assert "|e_y| [mm]" in r.stdout and "[mrad]" in r.stdout
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    rmse = summary["methods"]["proposed"]["trials"][0]["lateral"]["rmse"]  # SI in the JSON
    row = next(ln for ln in r.stdout.splitlines() if ln.split()[:1] == ["0"])
    assert row.split()[5] == f"{1000 * rmse:.1f}"


def test_help_keeps_units_and_shows_flags_as_flags():
    r = runner.invoke(app, ["evaluate", "--help"], env={"COLUMNS": "80"})
    assert r.exit_code == 0
    assert "[deg]" in r.output and "[m]" in r.output
    assert "<bool>" not in r.output and "--json " in r.output
    assert "--heading-unit" in r.output and "azimuth_deg" in r.output

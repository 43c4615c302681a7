"""``orchardnav inspect``: table and JSON output of real logs; one-line errors, exit code 2."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from typer.testing import CliRunner

from orchardnav.cli import app

runner = CliRunner()


def run(*args: str):
    return runner.invoke(app, list(args))


def assert_one_line_error(result, *fragments: str) -> None:
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith("error: ")
    for f in fragments:
        assert f in lines[0]
    assert "Traceback" not in result.output
    assert result.stdout == ""


def test_inspect_json_trimble(gnss_file):
    path = gnss_file("gpsd-trimble-nmea-rtk.nmea")
    result = run("inspect", str(path), "--json")
    assert result.exit_code == 0, result.output
    s = json.loads(result.stdout)
    assert s["format"] == "nmea"
    assert s["epochs"] == 122
    assert s["fix_types"] == {"rtk_fixed": 18, "rtk_float": 0, "dgps": 104, "single": 0, "none": 0}
    assert s["rate_hz"] == pytest.approx(10.0, rel=1e-4)
    assert s["time_span_s"] == pytest.approx(641.9, abs=1e-3)
    assert s["heading_epochs"] == 0 and s["bad_lines"] == 0
    assert s["source"] == str(path)


def test_inspect_json_skytraq(gnss_file):
    result = run("inspect", str(gnss_file("gpsd-skytraq-px1172rh-dual-antenna.nmea")), "--json")
    s = json.loads(result.stdout)
    assert s["epochs"] == 9 and s["heading_epochs"] == 9 and s["fix_types"]["rtk_float"] == 9


def test_inspect_table(gnss_file):
    result = run("inspect", str(gnss_file("nmea_navsat_driver-static-rtk.nmea")))
    assert result.exit_code == 0, result.output
    out = result.stdout
    for text in ("epochs", "120", "rtk_fixed", "2.000 Hz", "59.500 s", "bad lines", "heading"):
        assert text in out


def test_inspect_logger_prefixed_log(tmp_path, gnss_file):
    """Every line behind a logger's time prefix: the same epochs, no bad line, a note."""
    lines = gnss_file("nmea_navsat_driver-static-rtk.nmea").read_bytes().splitlines()
    p = tmp_path / "prefixed.log"
    p.write_bytes(b"".join(b"[11:17:%02d] %s\n" % (i % 60, ln) for i, ln in enumerate(lines)))
    s = json.loads(run("inspect", str(p), "--json").stdout)
    assert s["epochs"] == 120 and s["bad_lines"] == 0
    assert s["fix_types"]["rtk_fixed"] == 120
    assert s["epoch_sentences"] == {"GGA+RMC": 120}
    assert s["skipped"] == {"logger_prefix": 240}
    result = run("inspect", str(p))
    assert result.exit_code == 0, result.output
    out = result.stdout
    assert "120 (GGA+RMC 120)" in out
    assert "note: 240 line(s) carried a logger prefix" in out


def _corrupt(tmp_path, name: str, data: bytes):
    p = tmp_path / name
    p.write_bytes(data)
    return p


def test_inspect_corrupted_but_readable(tmp_path, gnss_file):
    raw = gnss_file("nmea_navsat_driver-static-rtk.nmea").read_bytes()
    rng = np.random.default_rng(8)
    junk = rng.integers(0, 256, 300, dtype=np.uint8).tobytes()
    p = _corrupt(tmp_path, "noisy.log", raw[:5000] + junk + raw[5000:])
    result = run("inspect", str(p), "--json")
    assert result.exit_code == 0, result.output
    s = json.loads(result.stdout)
    assert s["bad_lines"] >= 1
    assert 118 <= s["epochs"] <= 120


@pytest.mark.parametrize(
    ("name", "data", "fragment"),
    [
        ("empty.log", b"", "empty file"),
        (
            "random.log",
            bytes(np.random.default_rng(1).integers(0, 256, 4000, dtype=np.uint8)),
            "random.log",
        ),
        (
            "nofix.nmea",
            b"$GPGGA,120000.00,,,,,0,00,99.9,,M,,M,,*5C\r\n",
            "no position fix in the log (1 epoch(s))",
        ),
        ("broken.bag", b"#ROSBAG V2.0\n\x00\x01garbage", "not a readable ROS bag"),
        ("cols.csv", b"when,latitude\n1,2\n", "no time column"),
        ("nolon.csv", b"time,latitude\n1,2\n", "no column 'lon'"),
    ],
)
def test_inspect_errors_are_one_line(tmp_path, name, data, fragment):
    p = _corrupt(tmp_path, name, data)
    assert_one_line_error(run("inspect", str(p)), fragment, name)
    assert_one_line_error(run("inspect", str(p), "--json"), fragment)


def test_inspect_missing_directory_and_bad_format(tmp_path, gnss_file):
    assert_one_line_error(run("inspect", str(tmp_path / "nope.log")), "no such file")
    assert_one_line_error(run("inspect", str(tmp_path)), "is a directory")
    path = str(gnss_file("gpsd-trimble-nmea-rtk.nmea"))
    assert_one_line_error(run("inspect", path, "--format", "gpx"), "unknown log format 'gpx'")
    # forcing the wrong reader: CSV finds no columns in NMEA text
    assert_one_line_error(run("inspect", path, "--format", "csv"), "no time column")
    # the UBX reader reads the NMEA sentences of a (mixed) stream: the same epochs
    as_ubx = json.loads(run("inspect", path, "--format", "ubx", "--json").stdout)
    as_nmea = json.loads(run("inspect", path, "--json").stdout)
    assert as_ubx["epochs"] == as_nmea["epochs"] and as_ubx["fix_types"] == as_nmea["fix_types"]


def test_console_script_exit_code_and_stderr(tmp_path):
    p = _corrupt(tmp_path, "empty.nmea", b"")
    proc = subprocess.run(
        [sys.executable, "-c", "from orchardnav.cli import main; main()", "inspect", str(p)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2
    assert proc.stdout == ""
    assert proc.stderr.strip().splitlines() == [f"error: {p}: empty file"]


def test_help_lists_inspect_without_heavy_imports():
    code = (
        "import sys\n"
        "from orchardnav.cli import app\n"
        "heavy = [m for m in ('numpy', 'pymap3d', 'pynmea2', 'pyubx2', 'rosbags', 'matplotlib')"
        " if m in sys.modules]\n"
        "print(','.join(heavy))\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == ""
    result = run("--help")
    assert result.exit_code == 0
    assert "inspect" in result.stdout

"""`orchardnav run`, `scenarios`, `scenario show` end to end (subprocess, as a user runs them)."""

import json
import subprocess
import sys

import pytest


def _cli(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "orchardnav", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=300,
    )


@pytest.fixture
def short_scenario(tmp_path):
    f = tmp_path / "short.toml"
    f.write_text(
        'name = "short"\nspeed = 1.0\n[route]\nkind = "straight"\nlength = 30.0\n'
        "[sim]\nduration = 8.0\n"
    )
    return f


def test_run_json_summary_and_outputs(tmp_path, short_scenario):
    out = tmp_path / "out"
    r = _cli(
        "run", str(short_scenario), "--trials", "2", "--seed", "7", "--out", str(out), "--json"
    )
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["scenario"] == "short" and s["trials"] == 2 and s["seed"] == 7
    for m in ("proposed", "baseline"):
        tr = s["methods"][m]["trials"]
        assert len(tr) == 2 and tr[0]["seed"] == 7
        assert set(tr[0]["lateral"]) >= {"max", "min", "mean", "std", "rmse"}
        assert set(tr[0]["heading"]) >= {"mean", "std", "max"}
        assert set(s["methods"][m]["aggregate"]["lateral"]) >= {
            "mean",
            "std",
            "rmse",
            "max_mean",
            "mean_ci95",
        }
    assert isinstance(s["comparison"]["lateral_rmse_reduction_pct"], float)
    assert json.loads((out / "summary.json").read_text())["seeds"] == [7, 8]
    assert (out / "series" / "proposed_trial0.csv").exists()
    lines = (out / "series" / "proposed_trial0.csv").read_text().splitlines()
    t = [float(ln.split(",", 1)[0]) for ln in lines[1:]]
    assert t == pytest.approx([0.1 * i for i in range(80)], abs=1e-9)  # 8 s at 10 Hz
    assert (out / "path_trial0.png").exists() and (out / "errors_trial0.png").exists()
    assert (out / "modes_proposed_trial0.png").exists()


def test_run_tables(tmp_path, short_scenario):
    r = _cli(
        "run",
        str(short_scenario),
        "--trials",
        "1",
        "--out",
        str(tmp_path / "o"),
        "--no-plots",
        "--methods",
        "proposed,baseline,imm+stanley,ekf+improved",
    )
    assert r.returncode == 0, r.stderr
    for m in ("proposed", "baseline", "imm+stanley", "ekf+improved"):
        assert m in r.stdout
    assert "RMSE reduction" in r.stdout


@pytest.mark.parametrize(
    "args",
    [
        ["run", "no-such-scenario"],
        ["run", "--methods", "magic"],
        ["run", "--trials", "0"],
        ["run", "--series-rate", "7"],
        ["run", "--series-format", "zip"],
        ["run", "--bogus"],
        ["scenario", "show", "nope"],
    ],
)
def test_bad_input_one_line_exit_2(args, tmp_path):
    r = (
        _cli(*args, "--out", str(tmp_path))
        if args[0] == "run" and "--bogus" not in args
        else _cli(*args)
    )
    assert r.returncode == 2
    assert r.stderr.count("\n") == 1 and r.stderr.startswith("error:")
    assert "Traceback" not in r.stderr


def test_series_at_the_control_rate_gzipped_and_the_time_since_the_process_start(
    tmp_path, short_scenario
):
    """--series-rate 20 --series-format csv.gz: every control period, gzip. The printed
    time counts from the process's start: a process that sleeps 1 s before it imports
    orchardnav prints at least 1 s more than the simulation's time (Linux: /proc)."""
    import gzip
    import os
    import re

    out = tmp_path / "o"
    args = ["orchardnav", "run", str(short_scenario), "--trials", "1", "--methods",
            "proposed", "--no-plots", "--series-rate", "20", "--series-format", "csv.gz",
            "--out", str(out)]  # fmt: skip
    code = f"import sys, time; time.sleep(1.0); sys.argv = {args!r}\n"
    code += "from orchardnav.cli import main\nmain()"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    wrote, last = r.stdout.splitlines()[-2:]
    assert wrote == f"wrote {out}/: summary.json, series/*.csv.gz"
    if os.path.exists("/proc/self/stat"):  # the sleep, then the simulation and the rest
        printed = float(re.fullmatch(r"done in ([0-9.]+) s \(.*\)", last).group(1))
        wall = json.loads((out / "summary.json").read_text())["wall_time_s"]
        assert printed + 0.05 >= 1.0 + wall  # printed to 0.1 s
    lines = gzip.decompress((out / "series" / "proposed_trial0.csv.gz").read_bytes())
    t = [float(ln.split(b",", 1)[0]) for ln in lines.splitlines()[1:]]
    assert t == pytest.approx([0.05 * i for i in range(160)], abs=1e-9)  # every period


def test_invalid_toml_value_exit_2(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text("[gnss]\nrate_hz = -3\n")
    r = _cli("run", str(f))
    assert r.returncode == 2 and "gnss.rate_hz" in r.stderr and str(f) in r.stderr


def test_scenarios_and_show():
    r = _cli("scenarios")
    assert r.returncode == 0 and "vineyard" in r.stdout and "circle" in r.stdout
    r = _cli("scenario", "show", "vineyard")
    assert r.returncode == 0 and "row_length = 100.0" in r.stdout


def test_run_bag_writes_readable_mcap(tmp_path, short_scenario):
    from orchardnav.io.bagwriter import bag_topics

    out = tmp_path / "o"
    r = _cli(
        "run",
        str(short_scenario),
        "--trials",
        "1",
        "--out",
        str(out),
        "--no-plots",
        "--bag",
        "--methods",
        "proposed",
    )
    assert r.returncode == 0, r.stderr
    bag = out / "bags" / "proposed_trial0.mcap"
    topics = bag_topics(bag)
    n = topics["/track_controller/commands"][1]
    assert n == 160  # one command per control period
    assert topics["/odometry/filtered"] == ("nav_msgs/msg/Odometry", n)
    assert topics["/joint_states"] == ("sensor_msgs/msg/JointState", n)
    assert topics["/track_controller/commands"][0] == "std_msgs/msg/Float64MultiArray"
    assert topics["/gnss/fix"][0] == "sensor_msgs/msg/NavSatFix"
    assert topics["/gnss/fix_type"] == ("std_msgs/msg/UInt8", topics["/gnss/fix"][1])
    assert topics["/gnss/heading"][0] == "sensor_msgs/msg/Imu"
    assert topics["/diagnostics"][0] == "diagnostic_msgs/msg/DiagnosticArray"
    assert topics["/orchardnav/path"][1] == topics["/orchardnav/meta"][1] == 1
    assert topics["/orchardnav/truth"][1] == n
    # replay = vehicle: the CLI replay of the bag gives its commands and estimates back
    r = _cli("replay", str(bag), "--out", str(tmp_path / "rp"), "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["compared"] == n and s["path"] == "meta route"
    assert s["max_command_diff"] < 1e-6 and s["max_pose_diff"] < 1e-6

"""Every command after ``pip install orchardnav`` without extras (issue 17).

Each command runs in a subprocess through tests/no_extras.py, whose meta-path finder makes
the extras' modules (cyclonedds, dask, distributed, can, cantools, serial, pyproj, optuna,
numba) unimportable, as in a venv without them. A command either works, or prints one
line naming the extra to install and exits with 2 -- never a traceback.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from field_fixture import write

RUNNER = Path(__file__).with_name("no_extras.py")


def _cli(*args: str, cwd: Path, block: str = "", timeout: float = 600):
    env = {**__import__("os").environ, "ORCHARDNAV_BLOCK": block}
    return subprocess.run(
        [sys.executable, str(RUNNER), *args],
        capture_output=True, text=True, cwd=cwd, timeout=timeout, env=env,
    )  # fmt: skip


def _ok(r) -> None:
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr


def _needs(r, extra: str) -> None:
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2, r.stderr
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr
    assert f"pip install 'orchardnav[{extra}]'" in lines[0] or f"orchardnav[{extra}]" in lines[0]


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    d = tmp_path_factory.mktemp("noextras")
    write(d)
    (d / "short.toml").write_text(
        'name = "short"\nspeed = 1.0\n[route]\nkind = "straight"\nlength = 30.0\n'
        "[sim]\nduration = 8.0\n"
    )
    (d / "plan_xy.csv").write_text("id,start_x,start_y,end_x,end_y\n1,0,0,40,0\n2,0,3,40,3\n")
    (d / "x.dbc").write_text("")
    return d


def test_the_blocker_blocks(work):
    r = _cli("--help", cwd=work)
    _ok(r)
    probe = subprocess.run(
        [sys.executable, "-c", f"import runpy; runpy.run_path({str(RUNNER)!r}); import pyproj"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert probe.returncode != 0 and "No module named 'pyproj'" in probe.stderr


@pytest.mark.slow
def test_simulation_and_field_commands_work_without_extras(work):
    _ok(_cli("scenarios", cwd=work))
    _ok(_cli("scenario", "show", "straight", cwd=work))
    r = _cli("run", "short.toml", "--methods", "mpc", "--trials", "1", "--out", "r1", "--json",
             "--bag", cwd=work)  # fmt: skip
    _ok(r)
    assert json.loads(r.stdout)["methods"]["mpc"]["trials"][0]["lateral"]["rmse"] > 0
    assert list((work / "r1" / "bags").glob("*.mcap"))
    _ok(_cli("inspect", "tractor_log.csv", cwd=work))
    _ok(_cli("evaluate", "--reference", "coverage_plan.csv", "--track", "tractor_log.csv",
             "--heading-unit", "azimuth_deg", "--out", "ev", cwd=work))  # fmt: skip
    assert (work / "ev" / "path.png").is_file()
    _ok(_cli("replay", "tractor_log.csv", "--heading-unit", "azimuth_deg", "--out", "rp",
             cwd=work))  # fmt: skip
    assert (work / "rp" / "replay.mcap").is_file()
    _ok(_cli("route", "generate", "--rows", "3", "--length", "20", "--spacing", "3",
             "--r-min", "1.5", "--out", "rt/route", cwd=work))  # fmt: skip
    (work / "wp.csv").write_text("x,y\n0,0\n10,1\n20,0\n30,-1\n")
    _ok(_cli("route", "fit", "wp.csv", "--out", "rt/fit", cwd=work))
    for cmd in (["node", "--help"], ["node", "--print-config"], ["calibrate", "--help"],
                ["benchmark", "--help"], ["route", "rows", "--help"]):  # fmt: skip
        _ok(_cli(*cmd, cwd=work))


def test_benchmark_small_without_extras(work):
    r = _cli("benchmark", "ablation", "--scenario", "short.toml", "--trials-scale", "0.1",
             "--jobs", "1", "--no-report", "--out", "bench", cwd=work)  # fmt: skip
    _ok(r)
    assert "Ablation (no-X" in r.stdout and "no-imm" in r.stdout and "no-slipcomp" in r.stdout
    assert (work / "bench" / "benchmark.json").is_file()


@pytest.mark.slow
def test_extras_are_named_in_one_line(work):
    _needs(_cli("run", "short.toml", "--trials", "1", "--scheduler", "tcp://127.0.0.1:1",
                "--no-plots", "--out", "r2", cwd=work), "cluster")  # fmt: skip
    _needs(_cli("evaluate", "--reference", "plan_xy.csv", "--crs", "EPSG:25832", "--track",
                "tractor_log.csv", cwd=work), "crs")  # fmt: skip
    _needs(_cli("node", "--transport", "dds", "--duration", "1", cwd=work), "ros2")
    _needs(_cli("node", "--transport", "none", "--gnss", "serial:///dev/null", "--duration",
                "1", cwd=work), "serial")  # fmt: skip
    can = ["--can", "socketcan:can0", "--dbc", "x.dbc"]
    _needs(_cli("node", "--transport", "none", "--gnss", "tcp://127.0.0.1:9", *can,
                "--duration", "1", cwd=work), "can")  # fmt: skip
    _needs(_cli("tune", "short.toml", "--method", "baseline", "--seeds", "100000-100000",
                "--budget", "1", "--out", "t1", cwd=work), "tune")  # fmt: skip


def test_osqp_is_core_and_a_broken_install_is_one_line(work):
    import tomllib

    meta = tomllib.loads((Path(__file__).parents[1] / "pyproject.toml").read_text())
    assert any(d.startswith("osqp") for d in meta["project"]["dependencies"])
    r = _cli("run", "short.toml", "--methods", "mpc", "--trials", "1", "--no-plots", "--out",
             "r3", cwd=work, block="osqp")  # fmt: skip
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1 and "needs osqp" in lines[0], r.stderr

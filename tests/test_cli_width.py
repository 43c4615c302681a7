"""Issue 35: everything a command prints fits 80 columns, whatever ``COLUMNS`` says.

Each command runs through typer's CliRunner with ``COLUMNS=120`` (stdout is not a
terminal, so the width must not follow it) on small inputs: a generated route, the real
logs of tests/data/gnss, a short simulated run, a simulated calibration drive. JSON
outputs are exempt. Paths are relative (the test works in its tmp folder), so the lines
do not depend on where the checkout lives.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

from orchardnav.calibration.simulate import simulate_drive
from orchardnav.cli import app
from orchardnav.sim.scenario import builtin_names

WIDTH = 80
LOGS = (
    "gpsd-trimble-nmea-rtk.nmea",
    "nmea_navsat_driver-static-rtk.nmea",
    "gpsd-skytraq-px1172rh-dual-antenna.nmea",
)
runner = CliRunner()


def assert_fits(*args: str) -> str:
    """Run ``orchardnav ARGS`` with COLUMNS=120; every printed line fits :data:`WIDTH`."""
    result = runner.invoke(app, list(args), env={"COLUMNS": "120"})
    assert result.exit_code == 0, result.output + repr(result.exception)
    text = result.stdout + result.stderr
    widest = max(text.splitlines() or [""], key=len)
    assert len(widest) <= WIDTH, f"{' '.join(args)}: {len(widest)} columns: {widest!r}"
    return result.stdout


@pytest.fixture(scope="module")
def work(tmp_path_factory: pytest.TempPathFactory, gnss_dir: Path) -> Path:
    """A folder with copies of the real logs, a prefixed log, rows and waypoints."""
    d = tmp_path_factory.mktemp("w")
    for name in LOGS:
        shutil.copy(gnss_dir / name, d / name)
    lines = (gnss_dir / LOGS[1]).read_bytes().splitlines()
    (d / "prefixed.log").write_bytes(
        b"".join(b"[11:17:%02d] %s\n" % (i % 60, ln) for i, ln in enumerate(lines))
    )
    (d / "rows.csv").write_text(
        "id,start_x,start_y,end_x,end_y\nA,0,0,40,0\nB,0,3.5,40,3.6\nC,0,7,40,7.1\n"
    )
    # an east-west line through the static antenna of LOGS[1] (48.7733478 N, 8.9120818 E)
    (d / "line.csv").write_text(
        "lat,lon\n48.7733478,8.9110\n48.7733478,8.9120\n48.7733478,8.9130\n"
    )
    (d / "short.toml").write_text(
        'name = "short"\nspeed = 1.0\n[route]\nkind = "straight"\nlength = 30.0\n'
        "[sim]\nduration = 8.0\n"
    )
    return d


@pytest.fixture(autouse=True)
def _in_work(work: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(work)


def test_scenarios_and_every_builtin_toml():
    assert_fits("scenarios")
    for name in builtin_names():
        assert_fits("scenario", "show", name)


def test_route_commands():
    origin = ("--origin-lat", "46.0664", "--origin-lon", "11.1211")
    out = assert_fits(
        "route", "generate", "--rows", "4", "--length", "100", "--spacing", "3.75",
        "--r-min", "2.5", *origin, "--out", "gen/vineyard",
    )  # fmt: skip
    assert "minimum radius 2.5 m respected" in out
    assert_fits("route", "generate", "--rows", "3", "--length", "20", "--spacing", "1.5",
                "--r-min", "2.5", "--out", "gen/tight")  # fmt: skip
    assert_fits("route", "fit", "line.csv", "--out", "gen/line")
    assert_fits("route", "rows", "rows.csv", "--out", "gen/block")
    assert_fits("route", "rows", "rows.csv", "--turn", "pivot", "--out", "gen/pivot")
    assert_fits("route", "calibration", *origin, "--out", "gen/cal")
    assert Path("gen/block.report.txt").read_text().count("turn   1: row A -> row B") == 1


@pytest.mark.parametrize("log", [*LOGS, "prefixed.log"])
def test_inspect(log):
    assert_fits("inspect", log)


def test_evaluate_and_replay():
    out = assert_fits("evaluate", "--reference", "line.csv", "--track", LOGS[1])
    assert "[mm]" in out
    assert_fits("evaluate", "--reference", "line.csv", "--track", LOGS[1], "--out", "ev")
    assert_fits("replay", LOGS[0], "--out", "rep")


def test_calibrate_and_check():
    g, e, c = simulate_drive(100000).write(Path("."), "d1")
    out = assert_fits("calibrate", str(g), "--encoders", str(e), "--commands", str(c),
                      "--out", "vehicle.toml")  # fmt: skip
    assert "heading_offset " in out and "actuator_latency " in out  # names not cut
    g2, e2, c2 = simulate_drive(100001).write(Path("."), "d2")
    assert_fits("calibrate", "--check", "vehicle.toml", str(g2), "--encoders", str(e2),
                "--commands", str(c2))  # fmt: skip


def test_run_and_the_replay_of_its_record():
    out = assert_fits("run", "short.toml", "--trials", "1", "--no-plots", "--bag",
                      "--jobs", "1", "--out", "run")  # fmt: skip
    assert "RMSE reduction" in out
    out = assert_fits("replay", "run/bags/proposed_trial0.mcap", "--out", "rec")
    assert "max pose diff [m, rad]" in out and "max command diff [rad/s]" in out


def test_node_print_config():
    assert_fits("node", "--print-config")


def test_methods_and_version():
    out = assert_fits("methods")
    assert "paper " in out and "baseline " in out
    assert assert_fits("--version").startswith("orchardnav ")


def test_evaluate_a_coverage_plan():
    data = Path(__file__).parent / "data" / "plan"
    out = assert_fits("evaluate", "--reference", str(data / "plan.csv"),
                      "--track", str(data / "drive.csv"), "--trim", "1")  # fmt: skip
    assert "3?" in out  # the 0.6-spacing pass keeps its own strip, flagged


def test_benchmark_tables(capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch):
    """The terminal tables of the three benchmarks, from one small paper benchmark."""
    import dataclasses

    from orchardnav.evaluation import benchmark as bm
    from orchardnav.report.console import print_benchmark
    from orchardnav.sim.scenario import load_scenario

    monkeypatch.setenv("COLUMNS", "120")

    def short(name: str):
        sc = load_scenario(name)
        return dataclasses.replace(sc, sim=dataclasses.replace(sc.sim, duration=5.0))

    scs = {n: short(n) for n in ("straight", "circle", "vineyard")}
    bench, _ = bm.paper_benchmark(
        trials_scale=0.05, methods=["proposed", "baseline"], n_jobs=1, scenarios=scs
    )
    print_benchmark(bench)
    print_benchmark({"benchmark": "stress", "table": bm.stress_table(bench)})
    straight = {"experiments": {"straight": bench["experiments"]["straight"]}}
    print_benchmark({"benchmark": "ablation", "table": bm.ablation_table(straight)})
    text = capsys.readouterr().out
    assert "PAPER" in text and "Stress scenarios" in text and "Ablation" in text
    widest = max(text.splitlines(), key=len)
    assert len(widest) <= WIDTH, f"benchmark: {len(widest)} columns: {widest!r}"

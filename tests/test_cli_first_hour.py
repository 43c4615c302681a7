"""The CLI's first hour (issue 35): ``--version``, ``orchardnav methods``, a reused
``--out`` directory, an edited scenario titled after its file, ``--jobs`` checked."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from orchardnav import VERSION_KEY, __version__
from orchardnav.cli.common import clear_earlier_outputs
from orchardnav.navigation.methods import BRIEF_MAX, METHODS
from orchardnav.sim.scenario import builtin_text, describe, load_scenario

ROOT = Path(__file__).resolve().parents[1]


def _cli(*args, cwd=None):
    return subprocess.run(
        [sys.executable, "-m", "orchardnav", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=600,
        env={**os.environ, "COLUMNS": "200"},
    )


# --------------------------------------------------------------------------- --version
def test_version_prints_the_package_version_and_exits_0():
    r = _cli("--version")
    assert r.returncode == 0, r.stderr
    assert r.stdout == f"orchardnav {__version__}\n" and r.stderr == ""
    meta = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert __version__ == meta["project"]["version"]


def test_version_imports_nothing_heavy():
    script = (
        "import sys\n"
        "sys.argv = ['orchardnav', '--version']\n"
        "from orchardnav import cli\n"
        "try:\n    cli._main()\nexcept SystemExit as e:\n    assert e.code == 0, e.code\n"
        "heavy = ('numpy', 'pydantic', 'matplotlib', 'rich', 'scipy', 'numba')\n"
        "print(sorted(m for m in heavy if m in sys.modules))\n"
    )
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.splitlines() == [f"orchardnav {__version__}", "[]"]


# --------------------------------------------------------------------------- methods
def test_methods_lists_every_method_in_80_columns():
    r = _cli("methods")
    assert r.returncode == 0, r.stderr
    lines = r.stdout.splitlines()
    assert [ln.split()[0] for ln in lines] == list(METHODS)
    for ln, (name, m) in zip(lines, METHODS.items(), strict=True):
        assert 0 < len(m.brief) <= BRIEF_MAX, name
        assert len(ln) <= 80 and ln.endswith(m.brief), ln
    assert {"paper", "proposed", "baseline", "mpc", "proposed-no-imm"} <= set(METHODS)


def test_methods_json_names_every_method_with_both_descriptions():
    r = _cli("methods", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d[VERSION_KEY] == __version__
    assert [x["name"] for x in d["methods"]] == list(METHODS)
    for x in d["methods"]:
        assert x["summary"] == METHODS[x["name"]].brief
        assert x["description"] == METHODS[x["name"]].description


def test_run_help_and_node_config_point_at_the_methods_command():
    r = _cli("run", "--help")
    assert r.returncode == 0 and "`orchardnav methods` lists them" in " ".join(r.stdout.split())
    r = _cli("node", "--print-config")
    assert r.returncode == 0, r.stderr
    line = next(ln for ln in r.stdout.splitlines() if ln.startswith("method ="))
    assert "# " in line and "orchardnav methods" in line.split("#", 1)[1]


# --------------------------------------------------------------------------- --jobs
@pytest.mark.parametrize(
    "args", [["run", "straight"], ["benchmark", "paper"], ["benchmark", "stress"]]
)
@pytest.mark.parametrize("jobs", ["0", "-5"])
def test_jobs_zero_and_below_minus_one_are_refused_naming_the_option(args, jobs):
    r = _cli(*args, "--jobs", jobs)
    assert r.returncode == 2
    (line,) = r.stderr.strip().splitlines()
    assert line.startswith("error:") and "--jobs" in line and jobs in line


# --------------------------------------------------------------------------- --out reused
def _short(tmp_path: Path, name: str = "short") -> Path:
    f = tmp_path / f"{name}.toml"
    f.write_text(
        f'name = "{name}"\nspeed = 1.0\n[route]\nkind = "straight"\nlength = 20.0\n'
        "[sim]\nduration = 4.0\n"
    )
    return f


def _files(d: Path) -> set[str]:
    return {str(p.relative_to(d)) for p in d.rglob("*") if p.is_file()}


def test_rerun_into_one_out_leaves_nothing_of_the_first_run(tmp_path):
    out = tmp_path / "out"
    first = _cli(
        "run", str(_short(tmp_path)), "--trials", "2", "--methods", "proposed,baseline",
        "--out", str(out), "--bag", "--json",
    )  # fmt: skip
    assert first.returncode == 0, first.stderr
    assert "replacing" not in first.stderr
    before = _files(out)
    assert {"series/baseline_trial1.csv", "bags/proposed_trial1.mcap", "report.md"} <= before
    (out / "notes.txt").write_text("mine")
    (out / "series" / "mine.csv").write_text("mine")
    second = _cli(
        "run", str(_short(tmp_path)), "--trials", "1", "--methods", "paper", "--out", str(out)
    )
    assert second.returncode == 0, second.stderr
    assert f"replacing the outputs of an earlier run in {out}" in second.stderr.splitlines()
    after = _files(out)
    stale = [f for f in after if "proposed" in f or "baseline" in f or "trial1" in f]
    assert stale == []
    assert not (out / "bags").exists()  # --bag not given: the earlier bags are gone
    assert {"notes.txt", "series/mine.csv", "series/paper_trial0.csv", "report.md"} <= after
    assert (out / "notes.txt").read_text() == "mine"
    summary = json.loads((out / "summary.json").read_text())
    assert list(summary["methods"]) == ["paper"] and summary[VERSION_KEY] == __version__
    assert (out / "report.md").read_text().rstrip().endswith(f"orchardnav {__version__}.")
    assert f"orchardnav {__version__}" in (out / "report.html").read_text()


def test_clearing_keeps_the_inputs_and_other_files(tmp_path):
    (tmp_path / "series").mkdir()
    for f in ("summary.json", "scenario.toml", "series/a_trial0.csv", "path_trial3.png"):
        (tmp_path / f).write_text("x")
    (tmp_path / "keep.png").write_text("x")
    gone = clear_earlier_outputs(
        tmp_path,
        ("summary.json", "scenario.toml", "series/*_trial*.csv", "path_trial*.png"),
        keep=[tmp_path / "scenario.toml"],
    )
    names = sorted(p.relative_to(tmp_path).as_posix() for p in gone)
    assert names == ["path_trial3.png", "series/a_trial0.csv", "summary.json"]
    assert _files(tmp_path) == {"scenario.toml", "keep.png"}
    assert not (tmp_path / "series").exists()  # left empty: removed
    assert clear_earlier_outputs(tmp_path, ("summary.json",)) == []


def test_benchmark_rerun_replaces_its_own_outputs_only(tmp_path):
    out = tmp_path / "bench"
    common = ("--methods", "proposed", "--trials-scale", "0.1", "--jobs", "1", "--out", str(out))
    first = _cli("benchmark", "stress", "--scenarios", str(_short(tmp_path, "one")), *common)
    assert first.returncode == 0, first.stderr
    assert (out / "one" / "summary.json").is_file()
    (out / "notes.txt").write_text("mine")
    (out / "one" / "mine.txt").write_text("mine")
    second = _cli(
        "benchmark", "stress", "--scenarios", str(_short(tmp_path, "two")), "--json", *common
    )
    assert second.returncode == 0, second.stderr
    assert "replacing the outputs of an earlier run" in second.stderr
    assert json.loads(second.stdout)[VERSION_KEY] == __version__
    assert _files(out) == {
        "notes.txt", "one/mine.txt", "benchmark.json", "benchmark.md", "benchmark.html",
        "two/summary.json", "two/scenario.toml",
    }  # fmt: skip
    assert (out / "benchmark.md").read_text().rstrip().endswith(f"orchardnav {__version__}.")
    assert f"orchardnav {__version__}" in (out / "benchmark.html").read_text()


# --------------------------------------------------------------------------- titles
def test_an_edited_builtin_is_titled_after_its_file_and_values(tmp_path):
    f = tmp_path / "my.toml"
    f.write_text(builtin_text("vineyard").replace("n_rows = 4", "n_rows = 2", 1))
    sc = load_scenario(str(f))
    assert sc.route.n_rows == 2
    assert sc.name == "my (from vineyard)"
    assert sc.description == "2 rows × 100 m, 3.75 m spacing, R_min 2.5 m, 1 m/s"
    assert sc.description == describe(sc)
    assert load_scenario("vineyard").name == "vineyard"  # built-ins keep their own text
    # a name equal to the file's, no name, a description of the user's own
    own = tmp_path / "own.toml"
    own.write_text('name = "own"\ndescription = "wet rows"\n[route]\nkind = "circle"\n')
    sc = load_scenario(str(own))
    assert sc.name == "own"
    assert sc.description == "circle of radius 10 m, 2 laps, 1 m/s; wet rows"
    (tmp_path / "anon.toml").write_text("speed = 0.5\n")
    assert load_scenario(str(tmp_path / "anon.toml")).name == "anon"


def test_run_of_an_edited_scenario_shows_the_file_name_everywhere(tmp_path):
    shown = _cli("scenario", "show", "straight")
    assert shown.returncode == 0
    text = shown.stdout.replace("length = 130.0", "length = 30.0", 1)
    text = text.replace("duration = 120.0", "duration = 6.0", 1)
    assert text != shown.stdout
    (tmp_path / "my.toml").write_text(text)
    out = tmp_path / "out"
    r = _cli("run", "my.toml", "--trials", "1", "--methods", "proposed", "--out", "out",
             cwd=tmp_path)  # fmt: skip
    assert r.returncode == 0, r.stderr
    title = "my (from straight): straight line of 30 m, 1 m/s, 6 s"
    assert r.stdout.splitlines()[0].startswith(title)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["scenario"] == "my (from straight)"
    assert summary["description"] == "straight line of 30 m, 1 m/s, 6 s"
    report = (out / "report.md").read_text()
    assert report.startswith("# orchardnav run: my (from straight)\n")
    assert "<title>orchardnav run: my (from straight)</title>" in (out / "report.html").read_text()
    # the report's scenario.toml, run again, does not nest the names
    assert load_scenario(str(out / "scenario.toml")).name == "scenario (from my)"

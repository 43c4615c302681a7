"""Self-contained HTML report and markdown summary of a run and of a benchmark."""

import base64
import dataclasses
import re
import tomllib

import pytest

from orchardnav.evaluation import benchmark as bm
from orchardnav.evaluation.summary import build_summary
from orchardnav.report import html as rh
from orchardnav.report import markdown as rm
from orchardnav.sim.loop import run_closed_loop
from orchardnav.sim.methods import get_methods
from orchardnav.sim.scenario import builtin_text, load_scenario, parse_scenario


@pytest.fixture(scope="module")
def run():
    sc = load_scenario("vineyard")
    sc = dataclasses.replace(sc, sim=dataclasses.replace(sc.sim, duration=15.0))
    res = run_closed_loop(sc, get_methods(["proposed", "baseline"]), [4, 5], record={0, 1})
    return res, build_summary(res, 4)


def test_write_report_is_self_contained_with_all_figures(run, tmp_path):
    res, summary = run
    paths = rh.write_report(res, summary, tmp_path / "rep")
    assert [p.name for p in paths] == ["report.html", "report.md", "scenario.toml"]
    page = (tmp_path / "rep" / "report.html").read_text()
    assert "<img" in page and not re.search(r"src=\"(?!data:)", page)  # nothing external
    imgs = re.findall(r"data:image/png;base64,([A-Za-z0-9+/=]+)", page)
    # box plots, path, error over distance, modes, slip, control effort, NEES
    assert len(imgs) == 7
    for b in imgs:
        assert base64.b64decode(b)[:8] == b"\x89PNG\r\n\x1a\n"
    assert "Seeds: 4, 5" in page
    assert "orchardnav run scenario.toml --seed 4 --trials 2 --methods proposed,baseline" in page
    for key in ("Filter consistency", "Paired against proposed", "RMSE reduction vs baseline"):
        assert key in page


def test_report_records_a_scenario_that_regenerates_the_run(run, tmp_path):
    res, summary = run
    rh.write_report(res, summary, tmp_path)
    toml = (tmp_path / "scenario.toml").read_text()
    assert parse_scenario(tomllib.loads(toml), "x") == res.scenario
    # a modified built-in is recorded by its effective parameters, not the built-in text
    assert "duration = 15.0" in toml and "scenario_toml" not in summary  # not mutated
    page = (tmp_path / "report.html").read_text()
    assert "duration = 15.0" in page and "four adjacent rows of" not in page


def test_markdown_tables_escape_pipes_and_match_the_summary(run):
    _res, summary = run
    text = rm.run_markdown(summary)
    assert text.startswith("# orchardnav run: vineyard")
    header = next(ln for ln in text.splitlines() if ln.startswith("| method | mean"))
    assert "\\|e_y\\|" in header
    ncol = header.count(" | ") + 1
    rows = [ln for ln in text.splitlines() if ln.startswith("| proposed |")]
    assert rows and all(r.count(" | ") + 1 == ncol for r in rows[:1])
    rmse = summary["methods"]["proposed"]["aggregate"]["lateral"]["rmse"]
    assert f"{rmse:.4f}" in rows[0]


def test_benchmark_report_files(run, tmp_path):
    res, summary = run
    summary = dict(summary)
    bm.add_extras(res, summary)
    summary["scenario_toml_effective"] = bm.scenario_toml(res.scenario)
    summary["scenario_toml"] = summary["scenario_toml_effective"]
    exp = bm.Experiment("vineyard", res, summary, summary["scenario_toml"])
    bench = {"benchmark": "stress", "wall_time_s": 1.0, "experiments": {"vineyard": summary}}
    bench["table"] = bm.stress_table(bench)
    paths = rh.write_benchmark_report(bench, [exp], tmp_path)
    assert {p.name for p in paths} >= {"benchmark.html", "benchmark.md", "benchmark.json"}
    md = (tmp_path / "benchmark.md").read_text()
    assert "within ±0.5 m" in md and "| vineyard | proposed |" in md
    page = (tmp_path / "benchmark.html").read_text()
    assert page.count("<table>") >= 4 and "data:image/png;base64," in page


def test_an_unmodified_builtin_is_recorded_by_its_own_text(run):
    res, _ = run
    assert bm.scenario_source(load_scenario("vineyard")) == builtin_text("vineyard")
    assert bm.scenario_source(res.scenario) is None  # duration changed


def test_plain_log_ticks_label_the_same_ticks_as_plain_numbers():
    """The log axes of the report label the ticks matplotlib labels, as plain numbers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from orchardnav.report.layout import plain_log_ticks

    def labels(plain: bool) -> list[tuple[float, str]]:
        fig, ax = plt.subplots()
        ax.plot([0.013, 0.57], [0, 1])
        ax.set_xscale("log")
        if plain:
            plain_log_ticks(ax.xaxis)
        fig.canvas.draw()
        ticks = ax.xaxis.get_major_ticks() + ax.xaxis.get_minor_ticks()
        out = [(t.get_loc(), t.label1.get_text()) for t in ticks if t.label1.get_visible()]
        plt.close(fig)
        return sorted(out)

    default, plain = labels(False), labels(True)
    assert [loc for loc, _ in default] == [loc for loc, _ in plain]
    shown = [(loc, text) for loc, text in plain if text]
    assert [loc for loc, t in default if t] == [loc for loc, _ in shown]
    assert len(shown) >= 3
    for loc, text in shown:
        assert "$" not in text and float(text) == pytest.approx(loc, rel=1e-6)

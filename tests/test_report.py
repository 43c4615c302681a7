"""Self-contained HTML report and markdown summary of a run and of a benchmark."""

import base64
import dataclasses
import itertools
import re
import tomllib
from html.parser import HTMLParser

import pytest

from orchardnav.evaluation import benchmark as bm
from orchardnav.evaluation.summary import build_summary
from orchardnav.report import html as rh
from orchardnav.report import intervals as iv
from orchardnav.report import markdown as rm
from orchardnav.report.md_html import split_title, to_html
from orchardnav.report.plots import path_figure, series_of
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
        _close(fig)
        return sorted(out)

    default, plain = labels(False), labels(True)
    assert [loc for loc, _ in default] == [loc for loc, _ in plain]
    shown = [(loc, text) for loc, text in plain if text]
    assert [loc for loc, t in default if t] == [loc for loc, _ in shown]
    assert len(shown) >= 3
    for loc, text in shown:
        assert "$" not in text and float(text) == pytest.approx(loc, rel=1e-6)


# --------------------------------------------------------------------------- HTML structure
class _Html(HTMLParser):
    """The structure of a report page: headings, tables (rows of cells), the text of the
    paragraphs and of the table cells, outside <pre> and <code>."""

    def __init__(self) -> None:
        super().__init__()
        self.tags: list[str] = []
        self.h1: list[str] = []
        self.tables: list[list[list[str]]] = []
        self.paragraphs: list[str] = []
        self.text: list[str] = []
        self.strong: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append(tag)
        if tag == "table":
            self.tables.append([])
        elif tag == "tr":
            self.tables[-1].append([])
        elif tag in ("td", "th"):
            self.tables[-1][-1].append("")
        elif tag in ("p", "h1", "strong"):
            {"p": self.paragraphs, "h1": self.h1, "strong": self.strong}[tag].append("")

    def handle_endtag(self, tag):
        while self.tags and self.tags.pop() != tag:
            pass

    def handle_data(self, data):
        if {"pre", "code", "style", "title"} & set(self.tags):
            return
        self.text.append(data)
        for tag, where in (("p", self.paragraphs), ("h1", self.h1), ("strong", self.strong)):
            if tag in self.tags:
                where[-1] += data
        if {"td", "th"} & set(self.tags):
            self.tables[-1][-1][-1] += data


def _parse(page: str) -> _Html:
    p = _Html()
    p.feed(page)
    p.close()
    return p


def _assert_renders(page: str, title: str) -> _Html:
    """One <h1> (the title), no literal Markdown, every row as wide as its header."""
    p = _parse(page)
    assert p.h1 == [title]
    text = "".join(p.text)
    assert "**" not in text and "`" not in text and "\\|" not in text
    assert p.tables
    for table in p.tables:
        assert all(len(row) == len(table[0]) for row in table), table[0]
    return p


def _paper_bench(run):
    res, summary = run
    summary = dict(summary)
    bm.add_extras(res, summary)
    summary["scenario_toml_effective"] = bm.scenario_toml(res.scenario)
    summary["scenario_toml"] = summary["scenario_toml_effective"]
    exp = bm.Experiment("vineyard", res, summary, summary["scenario_toml"])
    bench = {"benchmark": "paper", "wall_time_s": 1.0, "experiments": {"vineyard": summary}}
    bench["table"] = bm.paper_table(bench)
    return bench, exp


def test_benchmark_html_renders_title_captions_emphasis_and_tables(run, tmp_path):
    """Issue 35: the benchmark page has one title, its captions are paragraphs (not
    table rows), '**paper**' is bold, and every table row has the header's cells."""
    bench, exp = _paper_bench(run)
    rh.write_benchmark_report(bench, [exp], tmp_path)
    p = _assert_renders((tmp_path / "benchmark.html").read_text(), "orchardnav benchmark paper")
    caption = next(t for t in p.paragraphs if "against the true pose (RMSE vs GNSS" in t)
    assert caption.startswith("|e_y| [m] against")
    for table in p.tables:
        for row in table:
            assert not any("RMSE vs GNSS: against" in c for c in row)  # not a table row
    assert "paper" in p.strong
    paper = next(t for t in p.tables if t[0][:2] == ["experiment", "source / method"])
    assert [r[1] for r in paper[1:]] == ["paper", "proposed", "baseline"]
    # the Markdown itself: every row of every table as wide as its header
    md_lines = (tmp_path / "benchmark.md").read_text().splitlines()
    assert md_lines[0] == "# orchardnav benchmark paper"
    for i, ln in enumerate(md_lines):
        if ln.startswith("| ") and md_lines[i + 1].startswith("| ---"):
            k = len(re.split(r"(?<!\\)\|", ln))
            body = itertools.takewhile(lambda x: x.startswith("|"), md_lines[i + 2 :])
            assert all(len(re.split(r"(?<!\\)\|", r)) == k for r in body), ln


def test_run_html_renders_with_one_title(run, tmp_path):
    res, summary = run
    rh.write_report(res, summary, tmp_path)
    page = (tmp_path / "report.html").read_text()
    _assert_renders(page, "orchardnav run: vineyard")
    assert "<p>Reproduce: <code>orchardnav run scenario.toml --seed 4" in page


def test_markdown_to_html_follows_the_github_rules_the_reports_use():
    text = "\n".join(
        [
            "# Title",
            "",
            "|e_y| [m] is a caption, not a table row",
            "and its second line.",
            "",
            "| a | b \\| c | d |",
            "| --- | --- | --- |",
            "| **x** | `y \\| z` |",
            "| 1 | 2 | 3 | 4 |",
            "- item `cmd`",
            "- 20/20* stays literal",
        ]
    )
    title, rest = split_title(text)
    assert title == "Title" and not rest.startswith("#")
    out = to_html(rest, shift=1)
    assert "<p>|e_y| [m] is a caption, not a table row and its second line.</p>" in out
    assert "<th>b | c</th>" in out
    assert "<td><strong>x</strong></td><td><code>y | z</code></td><td></td>" in out  # padded
    assert "<td>1</td><td>2</td><td>3</td></tr>" in out and "<td>4</td>" not in out  # cut
    assert "<ul><li>item <code>cmd</code></li><li>20/20* stays literal</li></ul>" in out
    assert to_html("## h", shift=1) == "<h3>h</h3>"
    assert to_html("a < b & c") == "<p>a &lt; b &amp; c</p>"


# --------------------------------------------------------------------------- figures
def _close(fig):
    rh._plt().close(fig)


def _legend_sizes(fig):
    return [
        t.get_fontsize() for ax in fig.axes if ax.get_legend() for t in ax.get_legend().get_texts()
    ]


def test_path_figure_tracks_differ_from_the_fixes_and_lie_above_them(run):
    """Issue 35: no method's track is drawn in a fix colour (the first method was green
    like RTK fixed), the tracks are drawn above the fixes, legends are >= 8 pt."""
    from matplotlib.colors import to_rgba

    res, _ = run
    for all_estimates in (True, False):
        fig = path_figure(res, 0, series_of(res, 0), all_estimates=all_estimates)
        (ax,) = fig.axes
        dots = ax.collections
        assert {c.get_label() for c in dots} >= {"GNSS rtk_fixed"}
        dot_colours = {tuple(to_rgba(c.get_facecolor()[0])) for c in dots}
        lines = {ln.get_label(): ln for ln in ax.get_lines()}
        tracks = [lines["proposed: true"], lines["baseline: true"]]
        for ln in [*tracks, lines["proposed: estimate"]]:
            assert to_rgba(ln.get_color()) not in dot_colours
            assert ln.get_zorder() > max(c.get_zorder() for c in dots)
        assert to_rgba(tracks[0].get_color()) != to_rgba(tracks[1].get_color())
        assert ("baseline: estimate" in lines) == all_estimates
        assert min(_legend_sizes(fig)) >= 8
        _close(fig)


def test_control_figure_has_one_quantity_per_axes_with_its_unit(run):
    res, summary = run
    summary = dict(summary)
    bm.add_extras(res, summary)
    fig = rh.control_figure(res, summary, 0)
    a1, a2, a3 = fig.axes
    assert {ln.get_label() for ln in a1.get_lines()} == {"proposed", "baseline"}
    assert re.search(r"\[rad/s\]$", a1.get_ylabel())
    labels = []
    for ax, key in ((a2, "rms_yaw_rate"), (a3, "rms_yaw_accel")):
        (bars,) = ax.containers  # one bar series: one quantity
        assert [b.get_width() for b in bars] == [
            summary["control"][n][key] for n in summary["control"]
        ]
        assert re.search(r"\[rad/s²?\]$", ax.get_xlabel()) and not ax.get_ylabel()
        labels.append(ax.get_xlabel())
    assert labels[0] != labels[1]
    assert min(_legend_sizes(fig)) >= 8
    # the method names left of the bars do not run into the time series
    fig.canvas.draw()
    names = [t.get_window_extent() for t in a2.get_yticklabels() if t.get_text()]
    assert names and a1.get_window_extent().x1 < min(b.x0 for b in names)
    _close(fig)


def test_every_report_figure_has_readable_legends(run, monkeypatch):
    res, summary = run
    summary = dict(summary)
    bm.add_extras(res, summary)
    figs = []
    monkeypatch.setattr(rh, "_png", lambda fig: figs.append(fig) or "")
    rh.run_section(res, summary, "x = 1")
    assert len(figs) == 7
    sizes = [s for f in figs for s in _legend_sizes(f)]
    assert sizes and min(sizes) >= 8
    for f in figs:
        _close(f)


# --------------------------------------------------------------------------- intervals
def test_one_trial_gives_no_interval():
    assert iv.interval([21.7, 21.7], 1, "{:.1f}".format) == "n = 1: no interval"
    assert iv.ci_phrase([21.7, 21.7], 1, "{:.1f}".format) == "n = 1: no interval"
    assert iv.ci_phrase([1.0, 2.0], 2, "{:.1f}".format) == "95 % CI 1.0 to 2.0"
    assert iv.interval(None, 5, "{:.1f}".format) == "–"
    assert iv.interval([1.0, 2.0], None, "{:.1f}".format) == "1.0–2.0"  # n unknown
    assert rm._reduction(21.7, [21.7, 21.7], 1) == "21.7 % (n = 1: no interval)"
    assert rm._ci([0.01, 0.02], 1) == "n = 1: no interval"
    assert rm._ci([0.01, 0.02], 3) == "0.0100–0.0200"


def test_a_reduction_interval_is_cut_at_100_percent_and_marked():
    assert iv.reduction_interval([36.8, 109.9], 6, "{:.1f}".format) == "36.8–100.0†"
    assert iv.reduction_interval([-130.3, 99.9], 10, "{:.1f}".format) == "-130.3–99.9"
    assert rm._reduction(73.4, [36.8, 109.9], 6) == "73.4 % (36.8–100.0†)"
    pct = "{:.1f} %".format
    assert iv.ci_phrase([6.1, 117.5], 2, pct, iv.REDUCTION_MAX_PCT) == "95 % CI 6.1 % to 100.0 %†"
    assert iv.clip_notes([["a", "b †"]]) == [iv.CLIP_NOTE] and iv.clip_notes(["a"]) == []
    # an interval of a difference in m is not a reduction: never cut
    assert iv.interval([0.5, 150.0], 6, "{:.1f}".format) == "0.5–150.0"


def _paper_row(reduction_ci, trials):
    return dict(
        experiment="vineyard", source="orchardnav", method="proposed", trials=trials,
        lateral_mean=0.01, lateral_std=0.002, lateral_std_within=0.01,
        lateral_mean_ci95=[0.008, 0.012], heading_mean=0.01, heading_std=0.001,
        rmse_range=[0.01, 0.02], rmse_mean=0.015, max_mean=0.1, rmse_measured_mean=0.02,
        reduction_pct=73.4, reduction_pct_ci95=reduction_ci,
    )  # fmt: skip


@pytest.mark.parametrize(
    ("ci", "trials", "cell", "note"),
    [
        ([36.8, 109.9], 6, "73.4 % (36.8–100.0†)", True),
        ([50.0, 90.0], 6, "73.4 % (50.0–90.0)", False),
        ([73.4, 73.4], 1, "73.4 % (n = 1: no interval)", False),
    ],
)
def test_paper_table_cuts_reductions_and_says_why(ci, trials, cell, note):
    lines = rm.paper_markdown({"table": [_paper_row(ci, trials)], "experiments": {}})
    row = next(ln for ln in lines if ln.startswith("| vineyard | proposed"))
    assert row.endswith(f"| {cell} |")
    assert (iv.CLIP_NOTE in lines) == note
    assert ("n = 1: no interval" in row) == (trials == 1)


def test_terminal_ablation_table_gives_no_interval_for_one_trial():
    from rich.console import Console

    from orchardnav.report import console

    row = dict(
        method="proposed-no-imm", trials=1, rmse_mean=0.02, max_mean=0.1, delta_rmse=0.001,
        delta_rmse_ci95=[0.001, 0.001], delta_pct=5.0, p_value=float("nan"),
        wilcoxon_p=float("nan"), worse_in=1, success=1, success_of=1,
    )  # fmt: skip
    con = Console(width=200, record=True)

    def shown(r):
        for t in console._ablation({"table": [r]}):
            con.print(t)
        return con.export_text()

    assert "n = 1: no interval" in shown(row) and "1.00..1.00" not in shown(row)
    assert "0.50..1.50" in shown(dict(row, trials=2, delta_rmse_ci95=[0.0005, 0.0015]))

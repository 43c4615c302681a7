"""Coverage plans by drive order (issue 35): passes matched one to one to strips, so an
offset beyond half the spacing is read back, not given to the neighbour; excluded and
degenerate strips never refuse a plan."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import plan_fixture as pf
from orchardnav.cli import app
from orchardnav.errors import UserError
from orchardnav.evaluation.strips import find_passes, match_passes
from orchardnav.io.plan_io import read_plan

DATA = Path(__file__).parent / "data" / "plan"
runner = CliRunner()


def evaluate_json(plan: Path, track: Path, *args: str) -> dict:
    r = runner.invoke(app, ["evaluate", "--reference", str(plan), "--track", str(track),
                            "--json", *args])  # fmt: skip
    assert r.exit_code == 0, r.output
    return json.loads(r.stdout)


@pytest.fixture(scope="module", params=["heading", "course", "track"])
def drive_10hz(request, tmp_path_factory):
    """(direction column, evaluation) of the serpentine at 10 Hz, 5 mm noise (seeded)."""
    d = tmp_path_factory.mktemp(f"plan_{request.param}")
    plan = pf.write_plan(d / "plan.csv")
    track = pf.write_drive(d / "drive.csv", 10.0, request.param, noise=0.005)
    return request.param, evaluate_json(plan, track)


def test_offsets_beyond_half_the_spacing_read_back_within_1_cm(drive_10hz):
    source, res = drive_10hz
    assert res["plan"]["direction_from"] == source
    assert res["plan"]["spacing_m"] == pytest.approx(pf.SPACING, abs=1e-4)
    strips = {s["id"]: s for s in res["strips"]}
    assert list(strips) == ["1", "2", "3", "4", "5", "6", "7"]  # 0: 0.01 m, excluded
    for k, (sid, offset) in enumerate(pf.OFFSETS.items()):
        st = strips[sid]
        assert st["pass_numbers"] == [k + 1], sid  # drive order = plan order
        assert st["lateral"]["signed_mean"] == pytest.approx(offset, abs=0.01), sid
        assert st["epochs"] > 150  # ~20 m at 1 m/s and 10 Hz
    assert strips["7"]["passes"] == 0 and not strips["7"]["include"]
    ex = res["excluded"]
    assert ex["headland"] > 0 and res["epochs_used"] + sum(ex.values()) == res["epochs_total"]


def test_ambiguity_flag_marks_passes_nearer_the_neighbour(drive_10hz):
    _, res = drive_10hz
    flagged = {s["id"] for s in res["strips"] if s["ambiguous"]}
    assert flagged == {"3", "5"}  # 0.6 and 0.9 spacings off; 0.3 (strip 1) is not
    p5 = res["passes"][4]
    assert (p5["strip"], p5["closer_to"], p5["ambiguous"]) == ("5", "6", True)
    assert p5["closer_share"] == 1.0 and p5["median_offset_m"] == pytest.approx(0.9, abs=0.01)
    p1 = res["passes"][0]
    assert (p1["closer_to"], p1["closer_share"], p1["ambiguous"]) == (None, 0.0, False)


def test_committed_fixture_is_what_plan_fixture_writes(tmp_path):
    for made in pf.write(tmp_path):
        assert made.read_bytes() == (DATA / made.name).read_bytes(), made.name


def test_plan_with_degenerate_excluded_strips_reads_and_evaluates(tmp_path):
    plan = read_plan(DATA / "plan.csv")  # strip 0: 0.01 m long, include = n
    assert plan.ids == ("1", "2", "3", "4", "5", "6", "7")
    assert plan.include.tolist() == [True] * 6 + [False]
    assert plan.notes == ("excluded strips left out of the plan: '0' (0.010 m long)",)
    args = ["--reference", str(DATA / "plan.csv"), "--track", str(DATA / "drive.csv")]
    r = runner.invoke(app, ["evaluate", *args, "--trim", "1"], env={"COLUMNS": "80"})
    assert r.exit_code == 0, r.output
    lines = r.stdout.splitlines()
    assert max(len(ln) for ln in lines) <= 80 and "…" not in r.stdout
    row = next(ln for ln in lines if ln.startswith(" 5? "))
    assert row.split()[1:3] == ["5", "36"] and row.split()[8] == "900.4"
    assert "?: pass 5 on strip 5 (offset 0.902 m) is nearer strip 6 for 100 % of it" in r.stdout
    assert "note: excluded strips left out of the plan: '0' (0.010 m long)" in r.stdout
    # an excluded row with empty cells or a repeated id, a one-point excluded line
    p = tmp_path / "p.csv"
    p.write_text("id,x1,y1,x2,y2,include\n1,0,0,20,0,y\n2,,,,,n\n3,0,1,20,1,y\n1,0,2,20,2,n\n")
    got = read_plan(p)
    assert got.ids == ("1", "3") and "'2' (no two ends), '1' (id repeated)" in got.notes[0]
    g = tmp_path / "p.geojson"
    feats = [([[8.0, 48.0], [8.0, 48.0002]], {"id": "a"}),
             ([[8.0, 48.0]], {"id": "b", "include": False}),
             ([[8.00001, 48.0], [8.00001, 48.00000001]], {"id": "c", "exclude": True}),
             ([[8.00002, 48.0], [8.00002, 48.0002]], {"id": "d"})]  # fmt: skip
    g.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": pr, "geometry": {"type": "LineString",
         "coordinates": c}} for c, pr in feats]}))  # fmt: skip
    gp = read_plan(g)
    assert gp.ids == ("a", "d") and "'b' (no two ends), 'c' (0.001 m long)" in gp.notes[0]


def test_degenerate_included_strip_is_skipped_with_a_note(tmp_path):
    p = tmp_path / "plan.csv"
    rows = (DATA / "plan.csv").read_text().splitlines()
    rows.append("8,-6.0622,3.5000,-5.6292,4.2500,y")  # 0.866 m long, included
    p.write_text("\n".join(rows) + "\n")
    plan = read_plan(p)
    assert "8" not in plan.ids
    note = "strip '8' is 0.866 m long (at least 1 m): skipped"
    assert note in plan.notes
    res = evaluate_json(p, DATA / "drive.csv")
    assert note in res["notes"] and note in res["plan"]["notes"]
    assert [s["id"] for s in res["strips"]] == ["1", "2", "3", "4", "5", "6", "7"]
    q = tmp_path / "short.csv"
    q.write_text("id,x1,y1,x2,y2,include\n1,0,0,0.5,0,y\n2,0,1,0,1,y\n3,0,2,20,2,n\n")
    with pytest.raises(UserError, match=r"short\.csv: every strip is excluded or too short"):
        read_plan(q)


def test_one_to_one_matching_keeps_a_pass_nearer_the_neighbour():
    inf = math.inf
    # pass 0 is 0.6 off strip 0 (0.4 from strip 1), pass 1 drives strip 1 on its line
    assert match_passes(np.array([[0.6, 0.4], [1.0, 0.0]]), 1.0).tolist() == [0, 1]
    # a strip driven twice: the pass left over goes to its cheapest candidate
    cost = np.array([[0.1, inf], [0.2, 0.9], [inf, 0.1]])
    assert match_passes(cost, 1.0).tolist() == [0, 0, 1]
    assert match_passes(np.array([[inf, inf]]), 1.0).tolist() == [-1]


def test_passes_split_at_turns_not_at_a_heading_glitch():
    s = np.arange(0.0, 20.0, 0.1)
    x = np.r_[s, np.full(s.size, 20.0)]
    y = np.r_[np.zeros(s.size), s]  # 20 m east, then 20 m north
    yaw = np.r_[np.zeros(s.size), np.full(s.size, math.pi / 2)]
    yaw[50] = 2.0  # one epoch of a glitching heading
    passes = find_passes(x, y, yaw, math.radians(20.0))
    assert [p.number for p in passes] == [1, 2]
    assert passes[0].index.tolist() == list(range(s.size))  # the glitch stays inside
    assert passes[1].yaw == pytest.approx(math.pi / 2)
    assert passes[0].length == pytest.approx(19.9) and passes[1].length == pytest.approx(19.9)

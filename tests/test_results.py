"""The JSON of ``orchardnav run --json`` keeps its keys now that results are dataclasses.

``tests/data/run_json_keys.txt`` is the nested key list of ``orchardnav run straight
--trials 2 --json`` taken from main before the typed results (issue 10); the output of
today's command must have exactly those keys.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from orchardnav.results import TrialResult

FROZEN = Path(__file__).parent / "data" / "run_json_keys.txt"


def nested_keys(v, prefix: str = "") -> set[str]:
    """``a.b.c`` for every key of nested dicts; ``[]`` for the elements of a list."""
    out: set[str] = set()
    if isinstance(v, dict):
        for k, x in v.items():
            q = f"{prefix}.{k}" if prefix else k
            out.add(q)
            out |= nested_keys(x, q)
    elif isinstance(v, list):
        for x in v:
            out |= nested_keys(x, prefix + "[]")
    return out


@pytest.fixture(scope="module")
def run_json(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    r = subprocess.run(
        [sys.executable, "-m", "orchardnav", "run", "straight", "--trials", "2", "--json",
         "--out", str(out)],
        capture_output=True, text=True, timeout=600, check=True,
    )  # fmt: skip
    return json.loads(r.stdout)


def test_run_json_keys_equal_the_frozen_copy(run_json):
    frozen = {ln for ln in FROZEN.read_text().splitlines() if ln and not ln.startswith("#")}
    assert len(frozen) > 150
    got = nested_keys(run_json)
    assert got - frozen == set(), "new keys"
    assert frozen - got == set(), "keys gone"


def test_trial_dict_round_trips_through_the_types(run_json):
    t = run_json["methods"]["proposed"]["trials"][0]
    # the dict form's order is the dataclass field order
    assert list(t) == [f for f in TrialResult.__dataclass_fields__]
    assert list(t["lateral"]) == ["max", "min", "mean", "std", "rmse", "signed_mean", "n"]

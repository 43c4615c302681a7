"""The reference counts of the compiled code (``kernels._jit``): plain increments where
``ORCHARDNAV_NRT_REFCOUNT=plain`` (what the ``orchardnav`` command sets), numba's atomic
ones otherwise; the same results either way."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import pytest

pytest.importorskip("numba", reason="the fast extra (numba) is not installed")

from orchardnav.kernels import REFCOUNT_ENV

_SCRIPT = textwrap.dedent(
    """
    import dataclasses, json, re
    import numpy as np
    from orchardnav.kernels import _jit, imm_nb
    from orchardnav.sim.loop import run_closed_loop
    from orchardnav.sim.methods import get_methods
    from orchardnav.sim.scenario import load_scenario
    from numba.core.runtime import nrt

    sc = load_scenario("vineyard")
    sc = dataclasses.replace(sc, sim=dataclasses.replace(sc.sim, duration=8.0))
    res = run_closed_loop(sc, get_methods(["proposed"]), [3, 4], record={0, 1})
    asm = nrt.rtsys._library.get_asm_str()
    incref = asm[asm.index("NRT_incref:"):]
    incref = incref[: incref.index(".Lfunc_end")]
    run = res.runs["proposed"]
    print(json.dumps({
        "mode": _jit.refcount_mode(),
        "lock": "lock" in incref,
        "series": {str(k): np.asarray(s.data["e_y"]).tolist() for k, s in run.series.items()},
        "x": np.asarray(run.series[1].data["x_est"]).tolist(),
    }))
    """
)


def _run(mode: str | None) -> dict:
    env = {k: v for k, v in os.environ.items() if k != REFCOUNT_ENV}
    if mode is not None:
        env[REFCOUNT_ENV] = mode
    out = subprocess.run(
        [sys.executable, "-c", _SCRIPT], capture_output=True, text=True, timeout=300, env=env
    )
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.splitlines()[-1])


def test_plain_counts_give_the_same_closed_loop_as_atomic_ones():
    plain, atomic, default = _run("plain"), _run("atomic"), _run(None)
    assert (plain["mode"], plain["lock"]) == ("plain", False)  # numba's runtime without lock
    assert (atomic["mode"], atomic["lock"]) == ("atomic", True)
    assert (default["mode"], default["lock"]) == ("atomic", True)  # a library import: numba's
    assert len(plain["series"]["0"]) > 100
    assert plain["series"] == atomic["series"] and plain["x"] == atomic["x"]


def test_the_command_selects_plain_counts_for_itself_and_its_workers(monkeypatch):
    from orchardnav import cli

    seen = []
    monkeypatch.setenv(REFCOUNT_ENV, "unset")  # recorded: restored after the test
    monkeypatch.delenv(REFCOUNT_ENV)
    monkeypatch.setattr(cli, "_main", lambda: seen.append(os.environ.get(REFCOUNT_ENV)))
    monkeypatch.setattr(cli, "_before_exit", lambda: None)
    cli.main()
    assert seen == ["plain"]
    monkeypatch.setenv(REFCOUNT_ENV, "atomic")  # a user's choice stands
    cli.main()
    assert seen == ["plain", "atomic"]

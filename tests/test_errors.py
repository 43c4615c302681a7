"""The one CLI failure path (orchardnav.cli.report_failure): bad input exits 2 with one line, a
bug exits 1 with one line saying it is a bug, and the debug switch adds the traceback.

Each case is a real ``python`` subprocess that replaces one library function with one that
raises, then runs the console-script entry point ``orchardnav.cli.main``.
"""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from orchardnav.errors import UserError

# (module, attribute to replace, argv): a command whose library call is made to raise
CASES = [
    ("orchardnav.cli.inspect", "inspect_log", ["inspect", "x.nmea"]),
    ("orchardnav.sim.scenario", "load_scenario", ["run", "straight", "--trials", "1"]),
    ("orchardnav.paths", "row_route", ["route", "generate", "--rows", "2", "--length",
                                               "20", "--spacing", "4", "--r-min", "2",
                                               "--out", "r"]),
]  # fmt: skip

_SCRIPT = """
import importlib, sys
mod = importlib.import_module(sys.argv[1])
exc_type = {exc}
def boom(*a, **k):
    raise exc_type("forced failure 42")
setattr(mod, sys.argv[2], boom)
sys.argv = ["orchardnav", *sys.argv[3:]]
from orchardnav.cli import main
main()
"""


def _run(tmp_path, module, attr, argv, exc="KeyError", debug=None, flag=False):
    env = {k: v for k, v in os.environ.items() if k != "ORCHARDNAV_DEBUG"}
    if debug is not None:
        env["ORCHARDNAV_DEBUG"] = debug
    args = (["--debug"] if flag else []) + argv
    code = _SCRIPT.format(exc=exc)
    return subprocess.run(
        [sys.executable, "-c", code, module, attr, *args],
        capture_output=True, text=True, cwd=tmp_path, env=env, timeout=120,
    )  # fmt: skip


@pytest.mark.parametrize(("module", "attr", "argv"), CASES, ids=[c[1] for c in CASES])
def test_a_bug_is_one_line_exit_1(tmp_path, module, attr, argv):
    p = _run(tmp_path, module, attr, argv, exc="KeyError")
    assert p.returncode == 1, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    assert lines[0].startswith("error: internal error (a bug): KeyError: ")
    assert "forced failure 42" in lines[0] and "ORCHARDNAV_DEBUG=1" in lines[0]
    assert "Traceback" not in p.stderr


@pytest.mark.parametrize("how", ["env", "flag"])
def test_debug_switch_shows_the_traceback(tmp_path, how):
    module, attr, argv = CASES[1]
    p = _run(tmp_path, module, attr, argv, debug="1" if how == "env" else None, flag=how == "flag")
    assert p.returncode == 1, p.stderr
    assert "Traceback (most recent call last)" in p.stderr
    assert "in boom" in p.stderr  # the frame that raised
    assert p.stderr.strip().splitlines()[-1].startswith("error: internal error (a bug): KeyError")


def test_debug_off_values_hide_the_traceback(tmp_path):
    module, attr, argv = CASES[0]
    p = _run(tmp_path, module, attr, argv, debug="0")
    assert p.returncode == 1 and "Traceback" not in p.stderr


@pytest.mark.parametrize(("module", "attr", "argv"), CASES, ids=[c[1] for c in CASES])
def test_user_error_is_one_line_exit_2(tmp_path, module, attr, argv):
    p = _run(tmp_path, module, attr, argv, exc="__import__('orchardnav.errors').errors.UserError")
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1, p.stderr
    assert lines[0].startswith("error: ") and lines[0].endswith("forced failure 42")
    assert "internal error" not in lines[0]


def test_user_error_is_a_value_error():
    assert issubclass(UserError, ValueError)
    with pytest.raises(ValueError, match="r_min"):
        from orchardnav.paths.routes import row_route

        row_route(n_rows=2, row_length=20.0, spacing=4.0, r_min=-1.0)

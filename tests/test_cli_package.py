"""The CLI package's house rules (docs/architecture.md): one module per command group,
registered explicitly in ``orchardnav/cli/__init__.py``; a command module imports no other
command module (only ``cli._options`` and ``cli.common``, whose names are public); the
log options of ``inspect``, ``evaluate`` and ``replay`` are declared once and reach the
command as one ``LogOptions``."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
import typer.main
from typer.testing import CliRunner

from orchardnav.cli import _options, app
from orchardnav.io.log_options import LogOptions

CLI = Path(__file__).resolve().parents[1] / "src" / "orchardnav" / "cli"
SHARED = {"orchardnav.cli._options", "orchardnav.cli.common"}
COMMAND_MODULES = sorted(
    p for p in CLI.glob("*.py") if p.stem not in ("__init__", "_options", "common")
)
LOG_FLAGS = ["--columns", "--fix-codes", "--heading-unit", "--time-base", "--from", "--until",
             "--crs"]  # fmt: skip


def _cli_imports(f: Path) -> list[tuple[str, list[str]]]:
    """(module, imported names) of every ``from orchardnav.cli... import`` in ``f``."""
    out = []
    for node in ast.walk(ast.parse(f.read_text(encoding="utf-8"))):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("orchardnav.cli"):
            out.append((node.module, [a.name for a in node.names]))
        elif isinstance(node, ast.Import):
            out += [(a.name, []) for a in node.names if a.name.startswith("orchardnav.cli")]
    return out


def test_the_command_modules_are_found():
    names = {p.stem for p in COMMAND_MODULES}
    assert {"sim", "bench", "routes", "inspect", "evaluate", "replay", "tune"} <= names


@pytest.mark.parametrize("f", COMMAND_MODULES, ids=lambda p: p.stem)
def test_a_command_module_imports_only_the_shared_cli_modules(f):
    for mod, names in _cli_imports(f):
        targets = {f"{mod}.{n}" for n in names} if mod == "orchardnav.cli" else {mod}
        assert targets <= SHARED, f"{f.name}: from {mod} import {names}"
        if mod in SHARED:  # a shared module's private helpers stay its own
            assert not [n for n in names if n.startswith("_")], f"{f.name}: {names}"


def test_no_command_is_registered_through_an_import_string():
    for f in CLI.glob("*.py"):
        assert "__import__" not in f.read_text(encoding="utf-8"), f.name


@pytest.mark.parametrize("name", ["inspect", "evaluate", "replay"])
def test_the_log_options_are_the_last_options_of_each_field_command(name):
    cmd = typer.main.get_command(app).commands[name]
    flags = [p.opts[0] for p in cmd.params]
    assert flags[-len(LOG_FLAGS) :] == LOG_FLAGS
    helps = {p.opts[0]: p.help for p in cmd.params}
    assert helps["--columns"] == _options.COLUMNS_HELP


def test_the_log_options_reach_the_command_as_one_log_options(monkeypatch):
    from orchardnav.cli import inspect

    seen = []

    def fake(path, fmt, opts):
        seen.append((path.name, fmt, opts))
        return {"notes": []}

    monkeypatch.setattr(inspect, "inspect_log", fake)
    args = ["inspect", "a.csv", "--json", "--format", "csv", "--columns", "t=time",
            "--fix-codes", "gga", "--heading-unit", "deg", "--time-base", "unix",
            "--from", "5", "--until", "9.5", "--crs", "EPSG:25832"]  # fmt: skip
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 0, r.output
    want = LogOptions("t=time", "gga", "deg", "unix", "5", "9.5", "EPSG:25832")
    assert seen == [("a.csv", "csv", want)]
    r = CliRunner().invoke(app, ["inspect", "b.nmea", "--json"])
    assert r.exit_code == 0, r.output
    assert seen[-1] == ("b.nmea", None, LogOptions())  # none given: every field None

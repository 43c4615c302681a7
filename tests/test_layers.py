"""The import rules of docs/architecture.md, pinned: the on-vehicle runtime loads no
simulator, evaluation, report or plotting code; estimation knows nothing of the simulated
world; sim and evaluation import one way; readers (io) neither plot nor evaluate.

The static rules read every module's imports with ``ast`` (function-local, lazy imports
included), so a rule cannot be dodged by importing inside a function.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "orchardnav"


def _module_name(f: Path) -> str:
    parts = f.relative_to(SRC.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_type_checking(node: ast.AST) -> bool:
    test = getattr(node, "test", None)
    return isinstance(node, ast.If) and (
        (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING")
        or (isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING")
    )


def _runtime_nodes(tree: ast.AST):
    """Every node except those under ``if TYPE_CHECKING:`` (annotations only, never run)."""
    todo = [tree]
    while todo:
        node = todo.pop()
        yield node
        for child in ast.iter_child_nodes(node):
            if _is_type_checking(child):
                todo.extend(child.orelse)
            else:
                todo.append(child)


def _imports() -> dict[str, set[str]]:
    """Module -> every module it imports at run time (``from a.b import c`` counts as
    ``a.b`` and ``a.b.c``), top-level and inside functions."""
    out: dict[str, set[str]] = defaultdict(set)
    for f in SRC.rglob("*.py"):
        mod = _module_name(f)
        for node in _runtime_nodes(ast.parse(f.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
                out[mod].add(node.module)
                out[mod].update(f"{node.module}.{a.name}" for a in node.names)
            elif isinstance(node, ast.Import):
                out[mod].update(a.name for a in node.names)
    return out


IMPORTS = _imports()


def _package(mod: str) -> str:
    """``orchardnav.sim.loop`` -> ``sim``; ``orchardnav.runtime`` -> ``runtime``."""
    parts = mod.split(".")
    return parts[1] if parts[0] == "orchardnav" and len(parts) > 1 else ""


def _package_graph() -> dict[str, set[str]]:
    g: dict[str, set[str]] = defaultdict(set)
    for mod, targets in IMPORTS.items():
        a = _package(mod)
        for t in targets:
            b = _package(t)
            if b and b != a:
                g[a].add(b)
    return g


def _offending(package: str, forbidden: tuple[str, ...]) -> list[str]:
    return sorted(
        f"{mod} -> {t}"
        for mod, targets in IMPORTS.items()
        if _package(mod) == package
        for t in targets
        if t.split(".")[0] in forbidden or _package(t) in forbidden
    )


def test_the_import_reader_sees_the_tree():
    # a broken reader would pass every rule below
    assert len(IMPORTS) > 80
    assert "orchardnav.navigation.pipeline" in IMPORTS["orchardnav.runtime"]


def test_runtime_loads_no_sim_evaluation_report_or_matplotlib():
    code = (
        "import sys, orchardnav.runtime\n"
        "bad = sorted(m for m in sys.modules if m.split('.')[0] == 'matplotlib' or "
        "m.startswith(('orchardnav.sim', 'orchardnav.evaluation', 'orchardnav.report')))\n"
        "print(','.join(bad))\n"
        "print('orchardnav.navigation.pipeline' in sys.modules)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    bad, loaded = r.stdout.splitlines()
    assert bad == ""
    assert loaded == "True"  # the check ran after the runtime's own imports


def test_estimation_imports_nothing_from_world_or_sim():
    assert _offending("estimation", ("world", "sim")) == []


def test_no_cycle_between_sim_and_evaluation():
    g = _package_graph()
    assert "sim" in g["evaluation"]  # evaluation runs the simulator ...
    assert "evaluation" not in g["sim"], _offending("sim", ("evaluation",))  # ... not back


def _reachable(g: dict[str, set[str]], start: str) -> set[str]:
    seen, todo = set(), [start]
    while todo:
        for b in g.get(todo.pop(), ()):
            if b not in seen:
                seen.add(b)
                todo.append(b)
    return seen


@pytest.mark.parametrize(
    ("low", "high"),
    [("sim", "evaluation"), ("sim", "report"), ("evaluation", "report"), ("io", "evaluation"),
     ("navigation", "sim"), ("estimation", "navigation"), ("geometry", "paths")],
)  # fmt: skip
def test_lower_layers_do_not_reach_higher_ones(low, high):
    assert high not in _reachable(_package_graph(), low)


def test_readers_do_not_plot_or_evaluate():
    assert _offending("io", ("matplotlib", "report", "evaluation", "sim")) == []


def test_geometry_is_a_leaf():
    allowed = {"geometry", "errors", "limits", "_types"}
    assert {b for b in _package_graph()["geometry"]} <= allowed


def test_the_node_loads_no_sim_or_evaluation():
    # a node built from a config without a scenario: the vehicle path
    code = (
        "import sys\n"
        "from orchardnav.node.app import Node\n"
        "from orchardnav.node.config import NodeConfig\n"
        "cfg = NodeConfig()\n"
        "cfg.gnss.url = 'tcp://127.0.0.1:9'\n"
        "node = Node(cfg)\n"
        "bad = sorted(m for m in sys.modules if m.startswith(('orchardnav.sim', "
        "'orchardnav.evaluation')))\n"
        "print(','.join(bad))\n"
        "print(type(node.nav).__name__, node.method.name)\n"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    bad, built = r.stdout.splitlines()
    assert bad == ""
    assert built == "Navigator proposed/gnss-only"  # built (no encoders: GNSS-only)


def test_node_modules_import_sim_only_for_a_scenario_and_never_evaluation():
    sil = ("orchardnav.node.sim_vehicle", "orchardnav.node.sil")
    node = [m for m in IMPORTS if _package(m) == "node" and m not in sil]
    assert "orchardnav.node.app" in node
    evaluation = [f"{m} -> {t}" for m in node for t in IMPORTS[m] if _package(t) == "evaluation"]
    assert evaluation == []
    sim = sorted({t for m in node for t in IMPORTS[m] if _package(t) == "sim"})
    # node.scenario (sil): the scenario's navigator setup, nothing else of the simulator
    assert sim == [
        "orchardnav.sim.build",
        "orchardnav.sim.build.navigator_setup",
        "orchardnav.sim.scenario",
        "orchardnav.sim.scenario.load_scenario",
    ]


# ------------------------------------------------------------- the whole graph, pinned
DOC = SRC.parents[1] / "docs" / "architecture.md"
#: modules that form a unit of their own inside a package (docs/architecture.md)
SPLIT = {"orchardnav.node.sil": "sil", "orchardnav.node.sim_vehicle": "sil"}
MODULES = {_module_name(f) for f in SRC.rglob("*.py")}


def _unit(mod: str) -> str:
    """The unit of a module: its package, a top-level module's own name, ``orchardnav``
    for the package's ``__init__``, or a :data:`SPLIT` unit."""
    if mod in SPLIT:
        return SPLIT[mod]
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 else "orchardnav"


def _resolved(node: ast.AST) -> list[str]:
    """The orchardnav modules an import statement loads: ``from a import b`` is ``a.b``
    where that is a module, else ``a``."""
    if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
        if not node.module.startswith("orchardnav"):
            return []
        subs = (f"{node.module}.{a.name}" for a in node.names)
        return [s if s in MODULES else node.module for s in subs]
    if isinstance(node, ast.Import):
        return [a.name for a in node.names if a.name.split(".")[0] == "orchardnav"]
    return []


def unit_graph(src: Path = SRC) -> dict[str, set[str]]:
    """Unit -> the other units its modules import (every unit of ``src`` is a key)."""
    g: dict[str, set[str]] = {}
    for f in src.rglob("*.py"):
        a = _unit(_module_name(f))
        edges = g.setdefault(a, set())
        for node in _runtime_nodes(ast.parse(f.read_text(encoding="utf-8"))):
            edges.update(b for b in map(_unit, _resolved(node)) if b != a)
    return g


def import_rules(text: str) -> dict[str, set[str]]:
    """The table between the ``import-rules`` markers: unit -> the units it may import."""
    body = text.split("<!-- import-rules: begin -->")[1].split("<!-- import-rules: end -->")[0]
    rules: dict[str, set[str]] = {}
    for line in body.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) != 2 or not cells[0].startswith("`"):
            continue
        rules[cells[0].strip("`")] = {c.strip().strip("`") for c in cells[1].split(",")} - {
            "–",
            "",
        }
    return rules


def violations(graph: dict[str, set[str]], rules: dict[str, set[str]]) -> list[str]:
    """Every import the rules do not allow, and every unit they do not list."""
    out = [f"{a}: not in the table" for a in sorted(set(graph) - set(rules))]
    for a in sorted(graph):
        out += [f"{a} -> {b}" for b in sorted(graph[a] - rules.get(a, set()))]
    return out


def cycle(graph: dict[str, set[str]]) -> list[str]:
    """One cycle of ``graph`` as a list of units (first == last), or [] when acyclic."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(a: str) -> list[str]:
        state[a] = 1
        path.append(a)
        for b in sorted(graph.get(a, ())):
            if state.get(b) == 1:
                return [*path[path.index(b) :], b]
            if b not in state and (found := visit(b)):
                return found
        state[a] = 2
        path.pop()
        return []

    for a in sorted(graph):
        if a not in state and (found := visit(a)):
            return found
    return []


RULES = import_rules(DOC.read_text(encoding="utf-8"))


def test_every_import_between_units_is_in_the_table():
    assert len(RULES) >= 25 and "runtime" in RULES  # the table was read
    assert violations(unit_graph(), RULES) == []


def test_the_table_and_so_the_import_graph_has_no_cycle():
    assert cycle(RULES) == []
    assert cycle(unit_graph()) == []


def test_a_back_edge_or_a_cycle_is_caught():
    g = {k: set(v) for k, v in unit_graph().items()}
    g["geometry"].add("sim")  # a leaf importing the simulator
    assert "geometry -> sim" in violations(g, RULES)
    c = cycle(g)
    assert c[0] == c[-1] and "geometry" in c and "sim" in c
    assert cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert violations({"new": set()}, RULES) == ["new: not in the table"]

"""The first run's compile shared by the processes of a run (kernels/warm.py)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from orchardnav.kernels import warm
from orchardnav.navigation.methods import configured

numba = pytest.importorskip("numba", reason="the compiled kernels need the 'fast' extra (numba)")
from numba.core import types as nt  # noqa: E402


def test_types_round_trip():
    sig = (
        nt.Array(nt.float64, 2, "C"),
        nt.Array(nt.int8, 1, "C", readonly=True),
        nt.Array(nt.boolean, 1, "C"),
        nt.Array(nt.float32, 3, "C"),
        nt.float64,
        nt.int64,
        nt.boolean,
    )
    text = warm.format_types(sig)
    assert text == "float64:2C int8:1Cr bool:1C float32:3C float64 int64 bool"
    assert warm.parse_types(text) == sig


@pytest.mark.parametrize("bad", [nt.UniTuple(nt.float64, 2), nt.literal(0), nt.complex128, nt.none])
def test_unrecordable_types_raise(bad):
    with pytest.raises(ValueError, match="cannot record"):
        warm.format_types((nt.float64, bad))


@pytest.mark.parametrize("text", ["float16", "float64:2X", "tuple"])
def test_unknown_type_text_raises(text):
    with pytest.raises(ValueError):
        warm.parse_types(text)


def test_bad_line_names_the_line(tmp_path):
    f = tmp_path / "sigs.txt"
    f.write_text("# comment\nproposed a.b 1.0 float64\nproposed a.b\n")
    with pytest.raises(ValueError, match=r"sigs.txt:3"):
        warm.read_entries(f)


def test_write_read_round_trip(tmp_path):
    es = [warm.Entry("m", "x.f", 1.25, "float64:1C bool"), warm.Entry("n", "x.g", 0.5, "int64")]
    f = tmp_path / "s.txt"
    warm.write_entries(es, f)
    assert warm.read_entries(f) == es


def test_plan_union_distinct_most_expensive_first():
    es = [
        warm.Entry("a", "k.f", 1.0, "float64"),
        warm.Entry("a", "k.g", 3.0, "float64"),
        warm.Entry("b", "k.f", 1.0, "float64"),  # the same kernel and types: once
        warm.Entry("b", "k.f", 2.0, "int64"),  # other types: another entry
        warm.Entry("c", "k.h", 9.0, "float64"),  # a method not in the run
    ]
    p = warm.plan(["a", "b"], es)
    assert [(e.kernel, e.types) for e in p] == [
        ("k.g", "float64"), ("k.f", "int64"), ("k.f", "float64"),
    ]  # fmt: skip
    assert [e.method for e in p] == ["a", "b", "a"]
    assert warm.plan(["zzz"], es) == []


def test_shipped_file_resolves():
    """Every line names a method, a compiled kernel and parsable types."""
    es = warm.read_entries()
    names = set(configured())
    assert {"proposed", "baseline"} <= {e.method for e in es}
    assert {e.method for e in es} - names == {warm.CALLEE}
    for e in es:
        disp = warm._dispatcher(e.kernel)
        assert isinstance(disp, numba.core.registry.CPUDispatcher), e.kernel
        sig = warm.parse_types(e.types)
        assert len(sig) == disp.py_func.__code__.co_argcount, e.kernel
        assert e.cost_s >= 0.0


def _result(p: subprocess.Popen, timeout: float = 600) -> dict:
    out, err = p.communicate(timeout=timeout)
    assert p.returncode == 0, err
    return json.loads(out.strip().splitlines()[-1])


@pytest.mark.slow
@pytest.mark.parametrize("method", ["proposed", "baseline"])
def test_shipped_file_lists_what_the_default_methods_call(method):
    """A fresh process (its kernels loaded from the cache, which a first process fills)
    calls exactly the kernels and types listed for the method."""
    pre = "import json, sys; from orchardnav.sim import kernel_calls as kc; "

    def run(code: str) -> list:
        return _result(subprocess.Popen(
            [sys.executable, "-c", pre + code, method], stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True,
        ))  # fmt: skip

    run("kc.short_run(sys.argv[1:]); print('[]')")  # fills the cache where it is empty
    got = run("print(json.dumps(kc.record(sys.argv[1:])))")
    listed = sorted([e.kernel, e.types] for e in warm.read_entries() if e.method == method)
    assert got == listed


# --- the sharing itself, on two tiny kernels in a module of the test's own (an empty cache)
_DEMO = """
import numpy as np
from numba import njit


@njit(cache=True)
def add(a, b):
    return a + b


@njit(cache=True)
def scale(x, k):
    return x * k


@njit(cache=True)
def inner(x):
    return 2.0 * x


@njit(cache=True)
def outer(x):
    return inner(x) + 1.0


@njit(cache=True)
def ping(x):
    return pong(x - 1.0) if x > 0.0 else x


@njit(cache=True)
def pong(x):
    return ping(x - 1.0) if x > 0.0 else x
"""

_SHARE = """
import json, os, sys, threading, time
from numba.core import event as ev
sys.path.insert(0, sys.argv[1])
from orchardnav.kernels import warm
E = [warm.Entry("demo", "warmdemo.add", 2.0, "float64 float64"),
     warm.Entry("demo", "warmdemo.scale", 1.0, "float64:1C float64"),
     warm.Entry("solo", "warmdemo.scale", 1.0, "float64:1C float64"),
     warm.Entry("nest", "warmdemo.outer", 3.0, "float64"),
     warm.Entry(warm.CALLEE, "warmdemo.inner", 0.5, "float64"),
     # stale lines: a kernel gone, types it does not take, types that do not parse
     warm.Entry("broken", "warmdemo.gone", 9.0, "float64"),
     warm.Entry("broken", "warmdemo.add", 8.0, "float64"),
     warm.Entry("broken", "warmdemo.scale", 7.0, "float64:9X"),
     warm.Entry("broken", "warmdemo.add", 1.0, "float64 float64"),
     # two kernels calling each other: neither is ever ready
     warm.Entry("cycle", "warmdemo.ping", 1.0, "float64"),
     warm.Entry(warm.CALLEE, "warmdemo.pong", 1.0, "float64")]
import warmdemo
mode = sys.argv[2]
held = {"nest": E[4]}.get(sys.argv[3], E[0])
lock = warm._lock_path(getattr(warmdemo, held.kernel.split(".")[1]), held)
if mode in ("held", "held-not-mine", "stale"):
    os.makedirs(os.path.dirname(lock), exist_ok=True)
    open(lock, "w").close()
    if mode == "stale":
        old = time.time() - 2 * warm.LOCK_STALE_S
        os.utime(lock, (old, old))
    else:  # the other process is done after 0.5 s (or, not needed here, much later)
        done = threading.Timer(0.5 if mode == "held" else 120.0, os.unlink, [lock])
        done.daemon = True
        done.start()
t0 = time.perf_counter()
mine = ["solo"] if mode == "held-not-mine" else None
with ev.install_recorder("numba:compile") as rec:
    rep = warm.share_compile([sys.argv[3]], mine, entries=E)
dt = time.perf_counter() - t0
depth, order = 0, []
for _, e in rec.buffer:
    depth += 1 if e.is_start else -1
    if e.is_start:
        order.append([e.data["dispatcher"].py_func.__name__, depth])
f = {n: getattr(warmdemo, n) for n in ("add", "scale", "inner", "outer")}
print(json.dumps({
    "report": [rep.compiled, rep.cached, rep.waited], "seconds": dt, "order": order,
    "misses": {n: sum(d.stats.cache_misses.values()) for n, d in f.items()},
    "loaded": {n: len(d.overloads) for n, d in f.items()},
    "lock_left": os.path.exists(lock),
    "in_cache": {e.kernel.split(".")[1]: warm._cached(f[e.kernel.split(".")[1]],
                 warm.parse_types(e.types)) for e in E[:5]},
}))
"""


@pytest.fixture
def demo(tmp_path):
    (tmp_path / "warmdemo.py").write_text(_DEMO)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"), ORCHARDNAV_KERNELS="numba")
    return tmp_path, env


def _share(demo, mode: str, run: str = "demo") -> subprocess.Popen:
    """A process sharing the compile of method ``run``'s kernels; ``mode``: ``free``, or
    a lock on one of them held by a stand-in for another process (``held``: done after
    0.5 s without saving it; ``held-not-mine``: for 120 s, by a process that compiles a
    kernel this one does not need; ``stale``: a dead process's)."""
    path, env = demo
    return subprocess.Popen(
        [sys.executable, "-c", _SHARE, str(path), mode, run], stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip


def _pair(r1: dict, r2: dict, names: tuple[str, ...]) -> None:
    for n in names:
        assert r1["misses"][n] + r2["misses"][n] == 1  # compiled once
        assert r1["in_cache"][n] and r2["in_cache"][n]  # both can load it
    assert not r1["lock_left"] and not r2["lock_left"]


def test_two_processes_compile_each_kernel_once(demo):
    a, b = _share(demo, "free"), _share(demo, "free")
    _pair(_result(a), _result(b), ("add", "scale"))
    again = _result(_share(demo, "free"))  # a warm cache: only a look at the index
    assert again["report"] == [0, 2, 0]
    assert again["misses"] == {"add": 0, "scale": 0, "inner": 0, "outer": 0}
    assert again["loaded"]["add"] == again["loaded"]["scale"] == 0  # loaded when called


def test_a_called_kernel_is_compiled_once_and_first(demo):
    """``outer`` calls ``inner`` (listed under ``*``): two processes compile each once,
    ``inner`` on its own, not inside ``outer``."""
    a, b = _share(demo, "free", "nest"), _share(demo, "free", "nest")
    ra, rb = _result(a), _result(b)
    _pair(ra, rb, ("inner", "outer"))
    events = ra["order"] + rb["order"]
    assert ["inner", 1] in events and ["outer", 1] in events and len(events) == 2


def test_a_called_kernel_claimed_elsewhere_is_waited_for_before_its_caller(demo):
    r = _result(_share(demo, "held", "nest"))
    assert r["seconds"] >= 0.45
    assert r["order"] == [["inner", 1], ["outer", 1]]  # not inner inside outer
    assert r["report"] == [2, 0, 1]


def test_a_kernel_another_process_compiles_is_waited_for(demo):
    r = _result(_share(demo, "held"))
    assert r["report"] == [2, 0, 1]  # scale compiled here; add waited for, then compiled
    assert r["seconds"] >= 0.45
    # the holder never saved it (it is this test's stand-in): compiled after the wait
    assert r["misses"]["add"] == 1 and r["misses"]["scale"] == 1
    assert r["loaded"]["add"] == 1 and r["loaded"]["scale"] == 1


def test_a_kernel_this_process_does_not_need_is_not_waited_for(demo):
    r = _result(_share(demo, "held-not-mine"))
    assert r["report"] == [1, 0, 0]
    assert r["lock_left"]  # returned while the other process still compiles it
    assert r["loaded"]["add"] == 0 and r["loaded"]["scale"] == 1


def test_a_stale_lock_is_taken_over(demo):
    r = _result(_share(demo, "stale"))
    assert r["report"] == [2, 0, 0]
    assert not r["lock_left"]
    assert r["misses"]["add"] == 1 and r["misses"]["scale"] == 1


def test_stale_lines_are_passed_over(demo):
    r = _result(_share(demo, "free", "broken"))
    assert r["report"] == [1, 0, 0]  # add (two arguments) compiled, nothing raised
    assert r["loaded"]["add"] == 1 and r["in_cache"]["add"]  # the one with its types


def test_kernels_calling_each_other_end_the_sharing_at_once(demo):
    r = _result(_share(demo, "free", "cycle"))
    assert r["report"] == [0, 0, 0] and r["seconds"] < 60.0  # no wait for the stale lock
    assert r["order"] == []  # left to the run (compiled when called)


def test_callees_are_the_dispatchers_a_kernel_names():
    got = warm.callees("orchardnav.kernels.pipeline_nb.encoder_step")
    assert "orchardnav.kernels.pipeline_nb._predict_into" in got
    assert "orchardnav.kernels.pipeline_nb.encoder_step" not in got
    assert warm.callees("orchardnav.kernels.imm_nb.wrap") == set()  # calls no kernel


def test_plan_adds_the_listed_kernels_the_entries_reach():
    p = warm.plan(["proposed"])
    inner = {e.kernel for e in p if e.method == warm.CALLEE}
    assert "orchardnav.kernels.pipeline_nb._predict_into" in inner  # via encoder_step
    assert "orchardnav.kernels.imm_nb.predict_range" in inner  # two calls deeper
    tops = {e.kernel for e in p if e.method != warm.CALLEE}
    assert inner and not inner & tops
    assert [e.cost_s for e in p] == sorted((e.cost_s for e in p), reverse=True)


def test_numpy_backend_does_nothing(monkeypatch):
    monkeypatch.setenv("ORCHARDNAV_KERNELS", "numpy")
    t0 = time.perf_counter()
    assert warm.share_compile(["proposed", "baseline"]) == warm.WarmReport()
    assert time.perf_counter() - t0 < 1.0


def test_signatures_file_is_in_the_package():
    assert warm.SIGNATURES.parent == Path(warm.__file__).parent
    assert warm.SIGNATURES.is_file()

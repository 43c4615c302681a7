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
    for e in es:
        assert e.method in names
        disp = warm._dispatcher(e.kernel)
        assert isinstance(disp, numba.core.registry.CPUDispatcher), e.kernel
        sig = warm.parse_types(e.types)
        assert len(sig) == disp.py_func.__code__.co_argcount, e.kernel
        assert e.cost_s >= 0.0


def _result(p: subprocess.Popen, timeout: float = 600) -> dict:
    out, err = p.communicate(timeout=timeout)
    assert p.returncode == 0, err
    return json.loads(out.strip().splitlines()[-1])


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
"""

_SHARE = """
import json, os, sys, threading, time
sys.path.insert(0, sys.argv[1])
from orchardnav.kernels import warm
E = [warm.Entry("demo", "warmdemo.add", 2.0, "float64 float64"),
     warm.Entry("demo", "warmdemo.scale", 1.0, "float64:1C float64")]
import warmdemo
mode = sys.argv[2]
lock = warm._lock_path(warmdemo.add, E[0])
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
mine = ["other"] if mode == "held-not-mine" else None
rep = warm.share_compile(["demo"], mine, entries=E)
dt = time.perf_counter() - t0
f = {n: getattr(warmdemo, n) for n in ("add", "scale")}
print(json.dumps({
    "report": [rep.compiled, rep.cached, rep.waited], "seconds": dt,
    "misses": {n: sum(d.stats.cache_misses.values()) for n, d in f.items()},
    "loaded": {n: len(d.overloads) for n, d in f.items()},
    "lock_left": os.path.exists(lock),
}))
"""


@pytest.fixture
def demo(tmp_path):
    (tmp_path / "warmdemo.py").write_text(_DEMO)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"), ORCHARDNAV_KERNELS="numba")
    return tmp_path, env


def _share(demo, mode: str) -> subprocess.Popen:
    path, env = demo
    return subprocess.Popen(
        [sys.executable, "-c", _SHARE, str(path), mode], stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, env=env,
    )  # fmt: skip


def test_two_processes_compile_each_kernel_once(demo):
    a, b = _share(demo, "free"), _share(demo, "free")
    ra, rb = _result(a), _result(b)
    for n in ("add", "scale"):
        assert ra["misses"][n] + rb["misses"][n] == 1  # compiled once, loaded by the other
        assert ra["loaded"][n] == rb["loaded"][n] == 1  # both have it afterwards
    assert not ra["lock_left"] and not rb["lock_left"]
    again = _result(_share(demo, "free"))  # a warm cache: only a look at the index
    assert again["report"] == [0, 2, 0]
    assert again["misses"] == {"add": 0, "scale": 0}
    assert again["loaded"] == {"add": 0, "scale": 0}  # loaded when called, not before


def test_a_kernel_another_process_compiles_is_waited_for(demo):
    r = _result(_share(demo, "held"))
    assert r["report"] == [1, 0, 1]  # scale compiled here, add waited for
    assert r["seconds"] >= 0.45
    # the holder never saved it (it is this test's stand-in): compiled after the wait
    assert r["misses"] == {"add": 1, "scale": 1} and r["loaded"] == {"add": 1, "scale": 1}


def test_a_kernel_this_process_does_not_need_is_not_waited_for(demo):
    r = _result(_share(demo, "held-not-mine"))
    assert r["report"] == [1, 0, 0]
    assert r["lock_left"]  # returned while the other process still compiles it
    assert r["loaded"] == {"add": 0, "scale": 1}


def test_a_stale_lock_is_taken_over(demo):
    r = _result(_share(demo, "stale"))
    assert r["report"] == [2, 0, 0]
    assert not r["lock_left"]
    assert r["misses"] == {"add": 1, "scale": 1}


def test_numpy_backend_does_nothing(monkeypatch):
    monkeypatch.setenv("ORCHARDNAV_KERNELS", "numpy")
    t0 = time.perf_counter()
    assert warm.share_compile(["proposed", "baseline"]) == warm.WarmReport()
    assert time.perf_counter() - t0 < 1.0


def test_signatures_file_is_in_the_package():
    assert warm.SIGNATURES.parent == Path(warm.__file__).parent
    assert warm.SIGNATURES.is_file()

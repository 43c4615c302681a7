"""The first run's compile shared by the processes of a run.

On a machine whose kernel cache is empty (a fresh install), every process of a parallel
run would compile the same kernels: the default run's two processes each spent ~30 s on
it, side by side. Before simulating, each process of such a run goes through the kernels
the run's methods call (``signatures.txt``: per method the entry kernels, the ones called
from Python, and their argument types; under ``*`` the kernels those call, with the
types they were compiled for) and compiles the ones no other process has claimed: a claim
is a lock file next to numba's cache index, created exclusively. A kernel is taken once
the listed kernels it calls are in the cache, so that it loads them instead of compiling
them again inside itself; among those ready, the most expensive first. A process returns
when the kernels its own methods need are in the cache. Compiling is all it does: the
compiled code is the same, and so are the results.

A kernel already in the cache costs one look at its index (a warm run loses nothing); a
kernel or signature that is not listed (another method, a route with stops, a changed
argument type) is compiled when it is first called, as without this module, and a line
that no longer resolves or compiles is passed over: this only ever saves time. Methods
are listed by name: one redefined by a methods file may call other kernels (the listed
ones are compiled all the same). A lock older than ``LOCK_STALE_S`` (a process killed
while compiling) is taken over.

``signatures.txt`` is written by ``python benchmarks/kernel_signatures.py`` (with
``sim.kernel_calls``); tests/test_warm.py checks that it lists what the default run's
methods call.
"""

from __future__ import annotations

import hashlib
import importlib
import os
import time
import types
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

#: the recorded entry kernels: ``method kernel cost_s type type ...`` per line
SIGNATURES = Path(__file__).with_name("signatures.txt")

#: a lock file older than this [s] belongs to a process that died while compiling
LOCK_STALE_S = 300.0

#: how often a waiting process looks at a lock [s]
POLL_S = 0.02

_SCALARS = ("float64", "float32", "int64", "int32", "int8", "uint8", "bool")


@dataclass(frozen=True)
class Entry:
    """One recorded call: ``method`` calls ``kernel`` (``module.function``) with argument
    types ``types`` (``format_types``' text); its compile took ``cost_s`` [s] when it
    was recorded (the order in which the processes claim the kernels)."""

    method: str
    kernel: str
    cost_s: float
    types: str


@dataclass(frozen=True)
class WarmReport:
    """What :func:`share_compile` did: kernels compiled here, found in the cache, and
    claimed by another process (waited for until they were in the cache)."""

    compiled: int = 0
    cached: int = 0
    waited: int = 0


def format_types(sig: Sequence[Any]) -> str:
    """Numba argument types as text: scalars by name, arrays as ``dtype:NDIMLAYOUT``
    with ``r`` for a read-only array (``float64:2C``, ``int8:1Cr``)."""
    from numba.core import types as nt

    out = []
    for t in sig:
        if isinstance(t, nt.Array):
            if t.dtype.name not in _SCALARS or not t.aligned:
                raise ValueError(f"cannot record argument type {t!r}")
            out.append(f"{t.dtype.name}:{t.ndim}{t.layout}{'r' if not t.mutable else ''}")
        elif isinstance(t, nt.Number | nt.Boolean) and str(t) in _SCALARS:
            out.append(str(t))
        else:
            raise ValueError(f"cannot record argument type {t!r}")
    return " ".join(out)


def parse_types(text: str) -> tuple[Any, ...]:
    """The numba types of :func:`format_types`' text."""
    from numba.core import types as nt

    def scalar(name: str) -> Any:
        if name not in _SCALARS:
            raise ValueError(f"unknown type {name!r}")
        return nt.boolean if name == "bool" else getattr(nt, name)

    out = []
    for tok in text.split():
        if ":" in tok:
            name, shape = tok.split(":")
            ro = shape.endswith("r")
            shape = shape.rstrip("r")
            ndim, layout = int(shape[:-1]), shape[-1]
            if layout not in "CFA":
                raise ValueError(f"unknown layout in {tok!r}")
            out.append(nt.Array(scalar(name), ndim, layout, readonly=ro))
        else:
            out.append(scalar(tok))
    return tuple(out)


def read_entries(path: Path = SIGNATURES) -> list[Entry]:
    """The entries of a signatures file (ValueError naming the line when one is bad)."""
    entries = []
    for no, line in enumerate(path.read_text().splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.split(maxsplit=3)
        try:
            method, kernel, cost, types = parts
            entries.append(Entry(method, kernel, float(cost), types))
        except ValueError:
            raise ValueError(f"{path}:{no}: expected 'method kernel cost types'") from None
    return entries


def write_entries(entries: Sequence[Entry], path: Path = SIGNATURES) -> None:
    """Write ``entries`` (methods in the order given, each most expensive first)."""
    head = [
        "# The kernels each method's closed loop calls, with their argument types and",
        "# compile time [s] (kernels/warm.py; written by benchmarks/kernel_signatures.py).",
        "# method kernel cost_s types",
    ]
    rows = [f"{e.method} {e.kernel} {e.cost_s:.2f} {e.types}" for e in entries]
    path.write_text("\n".join(head + rows) + "\n")


#: the method of a kernel that the entry kernels call (compiled first, once, by one process)
CALLEE = "*"


def plan(methods: Sequence[str], entries: Sequence[Entry] | None = None) -> list[Entry]:
    """The distinct kernels and signatures ``methods`` call, most expensive first (the
    first method's entry where several list one): their entry kernels and the listed
    kernels those call (``CALLEE`` entries of the kernels they reach, :func:`callees`)."""
    entries = read_entries() if entries is None else entries
    seen: dict[tuple[str, str], Entry] = {}
    for name in methods:
        for e in entries:
            if e.method == name:
                seen.setdefault((e.kernel, e.types), e)
    inner = [e for e in entries if e.method == CALLEE]
    if inner and seen:
        reach, todo = set(), [e.kernel for e in seen.values()]
        while todo:
            for c in callees(todo.pop()):
                if c not in reach:
                    reach.add(c)
                    todo.append(c)
        for e in inner:
            if e.kernel in reach:
                seen.setdefault((e.kernel, e.types), e)
    return sorted(seen.values(), key=lambda e: -e.cost_s)


def callees(kernel: str) -> set[str]:
    """The compiled kernels ``kernel`` calls by name (``module.function``; its globals
    that are numba dispatchers, also through a module it imports); none for a name that
    does not resolve to one."""
    try:
        f = _dispatcher(kernel).py_func
    except (ImportError, AttributeError):
        return set()
    g = f.__globals__
    out = set()
    for name in f.__code__.co_names:
        obj = g.get(name)
        objs = [obj]
        if isinstance(obj, types.ModuleType):
            objs = [getattr(obj, n, None) for n in f.__code__.co_names]
        for o in objs:
            py = getattr(o, "py_func", None)
            if py is not None and hasattr(o, "compile") and py is not f:
                out.add(f"{py.__module__}.{py.__name__}")
    return out


def _dispatcher(kernel: str) -> Any:
    module, _, name = kernel.rpartition(".")
    return getattr(importlib.import_module(module), name)


def _cached(disp: Any, sig: tuple[Any, ...]) -> bool:
    """Whether numba's cache index holds ``sig`` of ``disp`` (numba's cache internals;
    False when they cannot be read: the claim then compiles, or loads, as usual)."""
    try:
        cache = disp._cache
        key = cache._index_key(sig, disp.targetctx.codegen())
        return key in cache._cache_file._load_index()
    except Exception:  # any change of numba's internals: not known to be cached
        return False


def _lock_path(disp: Any, e: Entry) -> str | None:
    """The lock file of entry ``e`` next to ``disp``'s cache (None: no cache)."""
    try:
        folder = disp._cache.cache_path
    except AttributeError:
        return None
    tag = hashlib.sha256(e.types.encode()).hexdigest()[:12]
    return os.path.join(folder, f"{e.kernel}.{tag}.lock")


def _claim(lock: str) -> bool:
    """Create ``lock`` exclusively (a stale one is taken over); False: another process
    holds it."""
    for _ in range(2):
        try:
            os.makedirs(os.path.dirname(lock), exist_ok=True)
            os.close(os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
            return True
        except FileExistsError:
            if not _stale(lock):
                return False
            try:
                os.unlink(lock)
            except OSError:
                pass
        except OSError:  # a read-only cache: compile here, as without sharing
            return True
    return False


def _stale(lock: str) -> bool:
    try:
        return time.time() - os.path.getmtime(lock) > LOCK_STALE_S
    except OSError:
        return False


def _release(lock: str) -> None:
    try:
        os.unlink(lock)
    except OSError:
        pass


@dataclass
class _Item:
    entry: Entry
    disp: Any
    sig: tuple[Any, ...]
    lock: str | None
    deps: list[int]  # the items of the kernels it calls


def share_compile(
    run_methods: Sequence[str],
    mine: Sequence[str] | None = None,
    entries: Sequence[Entry] | None = None,
) -> WarmReport:
    """Compile the kernels of ``run_methods`` (every method of the run, in all its
    processes) that are not in the cache, each once among the processes: a kernel when
    the listed kernels it calls are in the cache (so that it loads them, not compiles
    them again), the most expensive first, unless another process has claimed it. Returns
    when the kernels of ``mine`` (this process's methods; default all) are in the cache
    (compiled here, or by another process: waited for). ``entries``: default
    ``signatures.txt``'s. Nothing is done without the compiled kernels."""
    from orchardnav.kernels import use_numba

    if not use_numba():
        return WarmReport()
    entries = read_entries() if entries is None else entries
    todo = plan(run_methods, entries)
    need = {(e.kernel, e.types) for e in (todo if mine is None else plan(mine, entries))}
    items = []
    for e in todo:
        try:
            disp = _dispatcher(e.kernel)
            items.append(_Item(e, disp, parse_types(e.types), _lock_path(disp, e), []))
        except (ImportError, AttributeError, ValueError):  # a stale line: not shared
            need.discard((e.kernel, e.types))
    index: dict[str, list[int]] = {}
    for i, it in enumerate(items):
        index.setdefault(it.entry.kernel, []).append(i)
    for it in items:
        it.deps = [j for c in callees(it.entry.kernel) for j in index.get(c, ())]
    done: set[int] = set()
    held: set[int] = set()  # seen claimed by another process
    compiled = cached = 0
    last = time.monotonic()
    while any(
        (it.entry.kernel, it.entry.types) in need and i not in done for i, it in enumerate(items)
    ):
        moved = waiting = False
        for i, it in enumerate(items):
            if i in done:
                continue
            if it.sig in it.disp.overloads or _cached(it.disp, it.sig):
                done.add(i)
                cached += i not in held
                moved = True
                continue
            if any(j not in done for j in it.deps):
                continue
            if it.lock is None or _claim(it.lock):
                try:
                    it.disp.compile(it.sig)  # loads it instead if it was saved meanwhile
                    compiled += 1
                except Exception:  # types the kernel no longer takes: compiled when called
                    pass
                finally:
                    if it.lock is not None:
                        _release(it.lock)
                done.add(i)
                moved = True
                break  # from the most expensive again: this one may have unblocked it
            held.add(i)
            waiting = True
        if moved:
            last = time.monotonic()
        elif not waiting or time.monotonic() - last > LOCK_STALE_S:
            break  # nothing another process compiles (kernels calling each other): done
        else:
            time.sleep(POLL_S)
    return WarmReport(compiled, cached, len(held & done))


__all__ = [
    "CALLEE",
    "LOCK_STALE_S",
    "SIGNATURES",
    "Entry",
    "WarmReport",
    "callees",
    "format_types",
    "parse_types",
    "plan",
    "read_entries",
    "share_compile",
    "write_entries",
]  # fmt: skip

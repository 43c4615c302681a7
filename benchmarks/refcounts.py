"""Where numba's reference counts are taken: every call of ``NRT_incref`` / ``NRT_decref``
during a Monte Carlo, counted per vehicle and control period and by the kernel that made
it (docs/speed.md, "Why the code is shaped this way").

    python benchmarks/refcounts.py [--trials 200] [--duration 20]

numba's runtime is built in each process (it is not cached), so this script rebuilds its
two functions with a ring buffer that takes the return address of the latest 4 M calls,
before anything is compiled or loaded. The kernels come from numba's cache: a child
process runs a short closed loop first, so that nothing has to be compiled here (new
code would link a second copy of the buffer). A call site is given to the kernel whose
entry point is the nearest one below it (helpers are inlined into their callers).
"""

from __future__ import annotations

import argparse
import bisect
import collections
import ctypes
import dataclasses
import importlib
import pkgutil
import subprocess
import sys
import time

N_BUF = 1 << 22
#: a short closed loop in a child process: the kernels into numba's cache
_WARM = "from orchardnav.sim import kernel_calls as kc; kc.short_run(['proposed'], 2.0)"


def _instrument() -> None:
    """NRT_incref / NRT_decref record their return address (top bit: decref)."""
    from llvmlite import ir
    from numba.core.runtime import nrtdynmod

    i64 = ir.IntType(64)

    def record(module, name, tag):
        fn = module.get_global(name)
        buf = module.globals.get("rc_buf")
        if buf is None:
            buf = ir.GlobalVariable(module, ir.ArrayType(i64, N_BUF), "rc_buf")
            buf.initializer = ir.Constant(buf.type.pointee, None)
            idx = ir.GlobalVariable(module, i64, "rc_idx")
            idx.initializer = ir.Constant(i64, 0)
            ir.Function(module, ir.FunctionType(ir.IntType(8).as_pointer(), [ir.IntType(32)]),
                        "llvm.returnaddress")  # fmt: skip
        idx = module.get_global("rc_idx")
        b = ir.IRBuilder(fn.blocks[0])
        b.position_at_start(fn.blocks[0])
        ra = b.call(module.get_global("llvm.returnaddress"), [ir.Constant(ir.IntType(32), 0)])
        i = b.load(idx)
        slot = b.gep(buf, [ir.Constant(ir.IntType(32), 0), b.and_(i, ir.Constant(i64, N_BUF - 1))])
        b.store(b.or_(b.ptrtoint(ra, i64), ir.Constant(i64, tag << 63)), slot)
        b.store(b.add(i, ir.Constant(i64, 1)), idx)

    inc, dec = nrtdynmod._define_nrt_incref, nrtdynmod._define_nrt_decref

    def inc2(module, atomic):
        inc(module, atomic)
        record(module, "NRT_incref", 0)

    def dec2(module, atomic):
        dec(module, atomic)
        record(module, "NRT_decref", 1)

    nrtdynmod._define_nrt_incref, nrtdynmod._define_nrt_decref = inc2, dec2


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=200)
    ap.add_argument("--duration", type=float, default=20.0, help="seconds of each trial")
    a = ap.parse_args()
    subprocess.run([sys.executable, "-c", _WARM], check=True)
    _instrument()

    import numpy as np
    from numba.core.registry import CPUDispatcher
    from numba.core.runtime import nrt

    from orchardnav.sim.loop import run_closed_loop
    from orchardnav.sim.methods import get_methods
    from orchardnav.sim.scenario import load_scenario

    sc = load_scenario("vineyard")
    sc = dataclasses.replace(sc, sim=dataclasses.replace(sc.sim, duration=a.duration))
    meths = get_methods(["proposed"])
    run_closed_loop(sc, meths, [0])
    eng = nrt.rtsys.library._codegen._engine
    count = ctypes.c_int64.from_address(eng.get_global_value_address("rc_idx"))
    i0 = count.value
    t0 = time.perf_counter()
    run_closed_loop(sc, meths, list(range(a.trials)))
    wall = time.perf_counter() - t0
    calls = count.value - i0
    periods = a.trials * round(a.duration * sc.sim.control_hz)
    buf = np.frombuffer((ctypes.c_uint64 * N_BUF).from_address(
        eng.get_global_value_address("rc_buf")), dtype=np.uint64)  # fmt: skip
    kept = min(calls, N_BUF)
    last = (count.value - 1 - np.arange(kept)) & (N_BUF - 1)
    import orchardnav.kernels as pkg

    entries = []
    for info in pkgutil.iter_modules(pkg.__path__):
        if not info.name.endswith("_nb"):
            continue
        name = info.name
        mod = importlib.import_module(f"{pkg.__name__}.{name}")
        for attr, f in vars(mod).items():
            if isinstance(f, CPUDispatcher):
                for cres in f.overloads.values():
                    ptr = cres.library.get_pointer_to_function(cres.fndesc.llvm_func_name)
                    entries.append((ptr, f"{name}.{attr}"))
    entries.sort()
    starts = [e[0] for e in entries]
    by = collections.Counter()
    for ra, k in collections.Counter(buf[last].tolist()).items():
        j = bisect.bisect_right(starts, ra & ((1 << 63) - 1)) - 1
        by[(entries[j][1] if j >= 0 else "?", "decref" if ra >> 63 else "incref")] += k
    scale = calls / kept / periods
    print(f"{a.trials} trials x {a.duration:g} s: {wall:.2f} s (instrumented), {calls} calls, "
          f"{calls / periods:.1f} per vehicle and control period")  # fmt: skip
    for (kernel, what), k in by.most_common(20):
        print(f"  {kernel:36s} {what:6s} {k * scale:8.2f}")


if __name__ == "__main__":
    main()

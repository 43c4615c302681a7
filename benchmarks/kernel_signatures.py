"""Write src/orchardnav/kernels/signatures.txt: the kernels each method calls.

    python benchmarks/kernel_signatures.py [--methods a,b,...] [--check]

One fresh process runs a short closed loop of every method on the vineyard scenario
(``sim.kernel_calls.short_run``) in a new, empty numba cache; then, for every method, a
fresh process runs its loop again with that cache and lists the entry kernels and
argument types it called (all loaded from the cache: none of the kernels they call is
listed). The compile time of each entry kernel is the one measured in the first process
(numba's compile events, the default run's methods first); it orders the kernels the
processes of a first run claim. The kernels the entry kernels call are listed under
``*`` with the argument types they were compiled for in that process (those with a
literal argument are left out: they are compiled inside their callers). ``--check``
compares instead of writing (exit 1 on a difference).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile

from orchardnav.kernels import warm
from orchardnav.navigation.methods import configured

_RECORD = "import json, sys; from orchardnav.sim import kernel_calls as kc; print(json.dumps(kc.record(sys.argv[1].split(','))))"  # noqa: E501

_COST = r"""
import json, sys
from numba.core import event as ev
from orchardnav.kernels.warm import format_types
from orchardnav.sim.kernel_calls import short_run
cost, inner, stack = {}, {}, []
with ev.install_recorder("numba:compile") as rec:
    short_run(sys.argv[1].split(","))
for ts, e in rec.buffer:
    if e.is_start:
        stack.append(ts)
        continue
    t0 = stack.pop()
    f = e.data["dispatcher"].py_func
    key = f"{f.__module__}.{f.__name__}"
    if not stack:  # an entry kernel (the kernels it calls are compiled inside it)
        cost[key] = max(cost.get(key, 0.0), round(ts - t0, 2))
        continue
    if not key.startswith("orchardnav."):  # numba's own overloads (np.full, ...)
        continue
    try:
        types = format_types(e.data["args"])
    except ValueError:  # a literal argument: compiled inside its caller only
        continue
    k = key + " " + types
    inner[k] = max(inner.get(k, 0.0), round(ts - t0, 2))
print(json.dumps({"cost": cost, "inner": inner}))
"""


def _run(code: str, methods: str, cache: str) -> str:
    env = dict(os.environ, NUMBA_CACHE_DIR=cache)
    out = subprocess.run(
        [sys.executable, "-c", code, methods], env=env, capture_output=True, text=True
    )
    if out.returncode:
        sys.exit(f"{methods}: failed:\n{out.stderr}")
    return out.stdout.strip().splitlines()[-1]


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--methods", default=",".join(configured()))
    ap.add_argument("--check", action="store_true")
    args = ap.parse_args()
    methods = args.methods.split(",")
    first = ["proposed", "baseline"] + [m for m in methods if m not in ("proposed", "baseline")]
    with tempfile.TemporaryDirectory() as tmp:
        cache = os.path.join(tmp, "cache")
        got = json.loads(_run(_COST, ",".join(first), cache))  # fills the empty cache
        cost = got["cost"]
        entries = []
        for m in methods:
            for kernel, types in json.loads(_run(_RECORD, m, cache)):
                c = cost.get(kernel, 0.0)
                entries.append(warm.Entry(m, kernel, c, types))
            print(f"{m}: {sum(e.method == m for e in entries)} kernels", file=sys.stderr)
    entries.sort(key=lambda e: (methods.index(e.method), -e.cost_s, e.kernel))
    tops = {(e.kernel, e.types) for e in entries}
    for k, c in sorted(got["inner"].items(), key=lambda kv: (-kv[1], kv[0])):
        kernel, types = k.split(" ", 1)
        if (kernel, types) not in tops:  # called from Python too: listed with its methods
            entries.append(warm.Entry(warm.CALLEE, kernel, c, types))
    if args.check:
        old = [(e.method, e.kernel, e.types) for e in warm.read_entries()]
        new = [(e.method, e.kernel, e.types) for e in entries]
        if sorted(old) != sorted(new):
            print("signatures.txt is out of date", file=sys.stderr)
            return 1
        return 0
    warm.write_entries(entries)
    print(f"wrote {warm.SIGNATURES} ({len(entries)} entries)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())

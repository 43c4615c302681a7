"""The CLI's exit (``cli._before_exit``): idle local workers are stopped and the objects
are out of the final garbage collection's reach (tests/test_cli_run.py checks the
outputs of runs that end this way)."""

from __future__ import annotations

import subprocess
import sys
import textwrap

_SCRIPT = textwrap.dedent(
    """
    import gc, os, sys, time
    from joblib.externals.loky import get_reusable_executor
    from orchardnav import cli

    pool = get_reusable_executor(max_workers=1)
    pid = pool.submit(os.getpid).result()
    assert pid != os.getpid()
    cli._before_exit()
    for _ in range(100):  # killed: gone within a second
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.01)
    else:
        sys.exit("worker still running")
    print(gc.get_freeze_count())
    """
)


def test_before_exit_stops_idle_workers_and_freezes_the_objects():
    out = subprocess.run(
        [sys.executable, "-c", _SCRIPT], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    assert int(out.stdout.strip()) > 1000  # numpy, joblib, typer ... are frozen
    assert "leaked" not in out.stderr  # loky's resource tracker found nothing left over


def test_before_exit_without_a_worker_starts_none():
    script = (
        "import sys; from orchardnav import cli; cli._before_exit(); "
        "print('joblib.externals.loky.reusable_executor' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"

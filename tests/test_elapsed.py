"""orchardnav.elapsed: the time a command prints counts from the process's start (the
interpreter's start-up and the imports included), not from an import of orchardnav."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pytest

from orchardnav import elapsed

LINUX_PROC = os.path.exists("/proc/self/stat") and hasattr(time, "CLOCK_BOOTTIME")


def _python(code: str) -> str:
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=True
    )
    return r.stdout


@pytest.mark.skipif(not LINUX_PROC, reason="the process start is read from /proc")
def test_the_origin_is_the_process_start_not_the_import():
    """A process that sleeps 1 s before it imports orchardnav reports at least 1 s more
    than the time since the import (the bound holds however loaded the machine: the time
    since the import is read first, and load only adds time)."""
    out = _python(
        "import time; time.sleep(1.0)\n"
        "import orchardnav\n"
        "from orchardnav.elapsed import since_start\n"
        "since_import = time.monotonic() - orchardnav._IMPORTED\n"
        "print(since_import, since_start())"
    )
    since_import, age = map(float, out.split())
    assert age >= since_import + 1.0


@pytest.mark.skipif(not LINUX_PROC, reason="the process start is read from /proc")
def test_the_age_grows_with_the_clock():
    a = elapsed.process_start_age()
    time.sleep(0.05)
    b = elapsed.process_start_age()
    assert a is not None and b is not None and 0.0 <= a < b


def test_without_proc_the_origin_is_the_package_import(monkeypatch):
    import orchardnav

    monkeypatch.setattr(elapsed, "process_start_age", lambda: None)
    before = time.monotonic() - orchardnav._IMPORTED
    t = elapsed.since_start()
    assert before <= t <= time.monotonic() - orchardnav._IMPORTED


def test_an_unreadable_proc_gives_none(monkeypatch):
    def refuse(*args, **kwargs):
        raise OSError("no /proc")

    monkeypatch.setattr(elapsed, "open", refuse, raising=False)
    assert elapsed.process_start_age() is None

"""gpsd fed by gpsfake (gpsd's own replay harness) with a real receiver log, the node as
one gpsd client and ``gpspipe -w`` as another beside it. Needs Debian's gpsd and
gpsd-clients (.ci/run installs them)."""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from node_support import DATA, read_bag, start_node, stop, wait_for

pytestmark = pytest.mark.skipif(
    not (shutil.which("gpsfake") and shutil.which("gpspipe") and shutil.which("gpsd")),
    reason="gpsd / gpsfake / gpspipe not installed (apt-get install gpsd gpsd-clients)",
)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_every_tpv_gpsd_emits_reaches_the_node(tmp_path) -> None:
    port = _free_port()
    log = DATA / "nmea_navsat_driver-static-rtk.nmea"
    bag = tmp_path / "gpsd.mcap"
    # gpsfake starts its own gpsd on 127.0.0.1:port and feeds it the log once (-1) after
    # the first client connects (-c 0.04 s between sentences); it keeps gpsd up until
    # it is stopped
    fake = subprocess.Popen(
        ["gpsfake", "-1", "-q", "-c", "0.04", "-P", str(port), str(log)],
        cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        start_new_session=True,
    )  # fmt: skip
    node = pipe = None
    lines: list[tuple[float, str]] = []
    try:
        assert wait_for(lambda: _listening(port), 10), "gpsd did not start"
        node = start_node(["--gnss", f"gpsd://127.0.0.1:{port}", "--record", str(bag)], tmp_path)
        # the node connects first (the feed starts then) ...
        assert wait_for(lambda: _connected(port) or node.poll() is not None, 30)
        assert node.poll() is None, "node died"
        pipe = subprocess.Popen(
            ["gpspipe", "-w", f"127.0.0.1:{port}"], stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL, text=True,
        )  # fmt: skip
        reader = threading.Thread(target=_collect, args=(pipe, lines), daemon=True)
        reader.start()

        def quiet() -> bool:  # ... and the log is done: nothing new for 2 s
            tpv = [t for t, ln in lines if '"TPV"' in ln]
            return bool(tpv) and time.monotonic() - tpv[-1] > 2.0

        assert wait_for(quiet, 40), "gpsd sent no TPV"
        assert node.poll() is None, "node died"
        rc, _out, err = stop(node)
    finally:
        if pipe is not None:
            pipe.kill()
            pipe.wait(5)
        if fake.poll() is None:
            os.killpg(fake.pid, signal.SIGTERM)  # gpsfake and its gpsd
            try:
                fake.wait(10)
            except subprocess.TimeoutExpired:
                os.killpg(fake.pid, signal.SIGKILL)
                fake.wait(5)
        if node is not None and node.poll() is None:
            stop(node)
    assert rc == 0 and "Traceback" not in err, err
    seen = set()
    for _, line in lines:
        try:
            d = json.loads(line)
        except ValueError:
            continue
        if d.get("class") == "TPV" and int(d.get("mode", 0)) >= 2:
            seen.add((d.get("time", ""), round(d["lat"], 9), round(d["lon"], 9)))
    assert len(seen) > 5, "gpspipe saw too few TPVs"
    msgs = read_bag(bag)
    got = {(round(m.latitude, 9), round(m.longitude, 9)) for _, m in msgs["/gnss/fix"]}
    missing = {s for s in seen if (s[1], s[2]) not in got}
    assert not missing, f"{len(missing)} of {len(seen)} TPVs did not reach the node"
    print(f"gpspipe: {len(seen)} TPV epochs with a fix; node recorded {len(msgs['/gnss/fix'])}")
    # the recording opens with orchardnav inspect too
    r = subprocess.run(
        [sys.executable, "-m", "orchardnav", "inspect", str(bag), "--json"],
        capture_output=True, text=True, timeout=60, cwd=tmp_path,
    )  # fmt: skip
    assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
    assert json.loads(r.stdout)


def _collect(p: subprocess.Popen, lines: list) -> None:
    assert p.stdout is not None
    for line in p.stdout:
        lines.append((time.monotonic(), line))


def _tcp_rows() -> list[list[str]]:
    try:
        return [r.split() for r in Path("/proc/net/tcp").read_text().splitlines()[1:]]
    except OSError:
        return []


def _connected(port: int) -> bool:
    """A client (the node) has connected to 127.0.0.1:port."""
    want = f"0100007F:{port:04X}"
    return any(r[2] == want and r[3] == "01" for r in _tcp_rows())


def _listening(port: int) -> bool:
    """A socket listens on 127.0.0.1:port (read from /proc: connecting would start the
    gpsfake feed)."""
    want = f"0100007F:{port:04X}"
    return any(r[1] == want and r[3] == "0A" for r in _tcp_rows())

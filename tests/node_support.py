"""Helpers of the node tests: loopback servers, a node subprocess, bag reading, NMEA.

Every server binds 127.0.0.1; every process started here is stopped by the caller's
``finally`` (``stop``), with a timeout and a kill as the last resort.
"""

from __future__ import annotations

import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from functools import reduce
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "gnss"
DATUM = (46.0, 11.0, 200.0)


def loopback_env() -> dict[str, str]:
    """The environment of a node subprocess: Cyclone pinned to 127.0.0.1, no multicast."""
    from orchardnav.node.transports.dds import loopback_xml

    env = dict(os.environ)
    env["CYCLONEDDS_URI"] = loopback_xml()
    env["PYTHONUNBUFFERED"] = "1"
    return env


def nmea(body: str) -> bytes:
    """``$body*CS\\r\\n``."""
    cs = reduce(lambda a, c: a ^ ord(c), body, 0)
    return f"${body}*{cs:02X}\r\n".encode()


def _ddmm(v: float, lat: bool) -> tuple[str, str]:
    hemi = ("N" if v >= 0 else "S") if lat else ("E" if v >= 0 else "W")
    v = abs(v)
    d = int(v)
    m = round((v - d) * 60.0, 8)
    if m >= 60.0:
        d, m = d + 1, 0.0
    return (f"{d:02d}{m:011.8f}" if lat else f"{d:03d}{m:011.8f}"), hemi


def gga(tod: float, lat: float, lon: float, quality: int = 4, hdop: float = 0.8) -> bytes:
    hh, rem = divmod(tod, 3600.0)
    mm, ss = divmod(rem, 60.0)
    la, ns = _ddmm(lat, True)
    lo, ew = _ddmm(lon, False)
    t = f"{int(hh):02d}{int(mm):02d}{ss:05.2f}"
    return nmea(
        f"GNGGA,{t},{la},{ns},{lo},{ew},{quality},14,{hdop:.1f},150.000,M,50.000,M,1.0,0000"
    )


def hdt(azimuth_deg: float) -> bytes:
    return nmea(f"GNHDT,{azimuth_deg:.2f},T")


def enu_to_latlon(x: float, y: float) -> tuple[float, float]:
    from orchardnav.geometry.frames import enu_to_geodetic

    lat, lon, _ = enu_to_geodetic(x, y, 0.0, *DATUM)
    return float(lat), float(lon)


class TcpStream:
    """A TCP server on 127.0.0.1 that sends what :meth:`send` is given to every client;
    :meth:`kill` drops the clients and stops listening, :meth:`restart` listens again on
    the same port."""

    def __init__(self) -> None:
        self.port = 0
        self.clients: list[socket.socket] = []
        self.lock = threading.Lock()
        self.accepted = threading.Event()
        self._listen()

    def _listen(self) -> None:
        self.srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.srv.bind(("127.0.0.1", self.port))
        self.port = self.srv.getsockname()[1]
        self.srv.listen(4)
        self.srv.settimeout(0.1)
        self._stop = threading.Event()
        self.th = threading.Thread(target=self._accept, daemon=True)
        self.th.start()

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                c, _ = self.srv.accept()
            except (TimeoutError, OSError):
                continue
            with self.lock:
                self.clients.append(c)
            self.accepted.set()

    def send(self, data: bytes) -> int:
        with self.lock:
            n = 0
            for c in list(self.clients):
                try:
                    c.sendall(data)
                    n += 1
                except OSError:
                    self.clients.remove(c)
            return n

    def kill(self) -> None:
        self._stop.set()
        self.th.join(1.0)
        with self.lock:
            for c in self.clients:
                try:
                    c.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass
                c.close()
            self.clients.clear()
        self.srv.close()
        self.accepted.clear()

    def restart(self) -> None:
        self._listen()

    def close(self) -> None:
        if not self._stop.is_set():
            self.kill()


def start_node(args: list[str], cwd: Path) -> subprocess.Popen[bytes]:
    """``python -m orchardnav node ARGS`` (loopback DDS environment)."""
    return subprocess.Popen(
        [sys.executable, "-m", "orchardnav", "node", "--status", "off", *args],
        cwd=cwd,
        env=loopback_env(),
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )


def stop(
    p: subprocess.Popen[bytes], sig: int = signal.SIGINT, timeout: float = 15.0
) -> tuple[int, str, str]:
    """Signal, wait, kill as a last resort; (returncode, stdout, stderr)."""
    if p.poll() is None:
        p.send_signal(sig)
    try:
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        out, err = p.communicate(timeout=5)
    return p.returncode, out.decode(errors="replace"), err.decode(errors="replace")


def read_bag(path: Path) -> dict[str, list[tuple[float, Any]]]:
    """{topic: [(bag time [s], message)]} of a bag."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out: dict[str, list[tuple[float, Any]]] = {}
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as r:
        for c, ns, raw in r.messages():
            out.setdefault(c.topic, []).append((ns * 1e-9, r.deserialize(raw, c.msgtype)))
    return out


def wait_for(pred: Any, timeout: float, step: float = 0.02) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(step)
    return bool(pred())


def static_epochs(x: float = 1.0, y: float = 0.0, rate: float = 10.0) -> Iterator[bytes]:
    """GGA + HDT (azimuth 90: facing east = along +x) of a still antenna at ENU (x, y)."""
    lat, lon = enu_to_latlon(x, y)
    k = 0
    while True:
        tod = 43200.0 + k / rate
        yield gga(tod, lat, lon) + hdt(90.0)
        k += 1


def diag_values(msg: Any) -> dict[str, str]:
    return {kv.key: kv.value for st in msg.status for kv in st.values}


def isclose(a: float, b: float, tol: float = 1e-9) -> bool:
    return math.isfinite(a) and abs(a - b) <= tol

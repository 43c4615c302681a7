"""Property-based tests (hypothesis): filters, controllers, parsers, projection.

Bounded and reproducible in CI: ``derandomize=True`` (the examples are a fixed function of
the test), no example database, no deadline. ``benchmarks/fuzz.py`` runs the same
properties with many more examples and random seeds: it sets ``ORCHARDNAV_FUZZ_EXAMPLES``
(and ``ORCHARDNAV_FUZZ_SEED``) before importing this module. ``CALLS`` counts the examples
each property ran.
"""

from __future__ import annotations

import json
import os
import struct
import tempfile
from collections import Counter
from functools import cache
from pathlib import Path as FsPath

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from orchardnav.control.registry import CONTROLLERS, ControlInput, yaw_rate_command
from orchardnav.control.tracks import CommandLimits, limit_yaw_rate
from orchardnav.errors import UserError
from orchardnav.estimation.registry import make_estimator
from orchardnav.io.detect import read_log
from orchardnav.io.nmea import parse_nmea_bytes
from orchardnav.io.record import GnssLog
from orchardnav.io.ubx import parse_ubx_bytes
from orchardnav.paths.path import Path
from orchardnav.paths.routes import circle_route, row_route
from orchardnav.sensors.measurements import GnssBatch
from orchardnav.sim.methods import METHODS
from orchardnav.vehicle.params import TrackedVehicleParams

_FUZZ = int(os.environ.get("ORCHARDNAV_FUZZ_EXAMPLES", "0"))
_SEED = os.environ.get("ORCHARDNAV_FUZZ_SEED")
CALLS: Counter[str] = Counter()


def _profile(n: int) -> settings:
    """CI: n examples, derandomized. Fuzz: the requested number, seeded by the caller."""
    return settings(
        max_examples=_FUZZ or n,
        deadline=None,
        derandomize=not _FUZZ or _SEED is None,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
        print_blob=True,
    )


VEH = TrackedVehicleParams()
finite = st.floats(allow_nan=False, allow_infinity=False)


# ------------------------------------------------------------------------------------ filters
def _estimator_configs():
    seen, out = set(), []
    for name, m in METHODS.items():
        key = repr(m.estimator)
        if key not in seen:
            seen.add(key)
            out.append((name, m.estimator))
    return out


ESTIMATORS = _estimator_configs()

maybe_nan = st.one_of(st.just(float("nan")), st.floats(-1e4, 1e4))
accuracy = st.one_of(st.just(float("nan")), st.just(0.0), st.floats(1e-6, 1e3, allow_nan=False))
epoch = st.fixed_dictionaries(
    {
        "u": st.tuples(st.floats(-40, 40), st.floats(-40, 40)),
        "dt": st.floats(1e-4, 1.0),
        "gnss": st.booleans(),
        # position: near the estimate (an offset) or anywhere in the field
        "near": st.booleans(),
        "dx": st.floats(-20, 20),
        "dy": st.floats(-20, 20),
        "x": maybe_nan,
        "y": maybe_nan,
        "heading": st.one_of(st.just(float("nan")), st.floats(-20, 20)),
        "fix": st.integers(0, 4),
        "h_acc": accuracy,
        "head_acc": accuracy,
    }
)


def _check_state(est, state, cfg):
    # the IMM's per-model posteriors (r, 3, 3), or the slip/bias EKF's full state (1, n, n)
    xs, P = (state.imm.x, state.imm.P[0]) if hasattr(state, "imm") else (state.x, state.P)
    assert np.all(np.isfinite(xs)) and np.all(np.isfinite(P))
    scale = max(1.0, float(np.max(np.abs(P))))
    assert np.max(np.abs(P - np.swapaxes(P, -1, -2))) <= 1e-12 * scale
    assert np.all(np.linalg.eigvalsh(P) > 0)
    mu = est.mode_probabilities(state)[0]
    assert abs(mu.sum() - 1.0) <= 1e-9
    assert np.all(mu > 0) if getattr(cfg, "mu_floor", 0.0) > 0 else np.all(mu >= 0)
    x, Pf = est.fused(state)
    assert np.all(np.isfinite(x)) and np.all(np.isfinite(Pf))
    assert np.max(np.abs(Pf - np.swapaxes(Pf, -1, -2))) <= 1e-12 * max(1.0, np.max(np.abs(Pf)))
    assert np.all(np.linalg.eigvalsh(Pf[0]) > 0)
    assert -np.pi < x[0, 2] <= np.pi


@pytest.mark.parametrize("name, cfg", ESTIMATORS, ids=[n for n, _ in ESTIMATORS])
@_profile(60)
@given(
    # init() keeps theta as given (it is not wrapped until the first step; reported), so
    # the start heading is drawn wrapped
    start=st.tuples(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3), st.floats(-3.14159, 3.14159)),
    steps=st.lists(epoch, min_size=1, max_size=25),
)
def test_filters_keep_an_spd_covariance_and_normalised_probabilities(name, cfg, start, steps):
    CALLS["filters"] += 1
    est = make_estimator(cfg, VEH)  # every registered estimator a method uses
    x0 = np.array([[start[0], start[1], start[2]]])
    state = est.init(x0)
    _check_state(est, state, cfg)
    for e in steps:
        state = est.predict(state, np.array([e["u"]]), e["dt"])
        _check_state(est, state, cfg)
        if not e["gnss"]:
            continue
        xf, _ = est.fused(state)
        zx, zy = (xf[0, 0] + e["dx"], xf[0, 1] + e["dy"]) if e["near"] else (e["x"], e["y"])
        batch = GnssBatch(
            np.array([[zx, zy, e["heading"]]]),
            np.array([e["fix"]]),
            np.array([e["h_acc"]]),
            np.array([e["head_acc"]]),
            np.ones(1, dtype=bool),
        )
        state, cnt = est.update(state, batch)
        _check_state(est, state, cfg)
        assert cnt.dof[0] in (0, 1, 2, 3)


# -------------------------------------------------------------------------------- controllers
@cache
def _vineyard() -> Path:
    return row_route()


def _controller_gains():
    out = {}
    for m in METHODS.values():
        out.setdefault(m.controller, m.gains)
    return out


def test_every_registered_controller_is_checked():
    assert set(CONTROLLERS) <= set(_controller_gains()), "a controller without a method"


@pytest.mark.parametrize("controller", sorted(_controller_gains()))
@_profile(60)
@given(
    x=st.floats(-200, 300),
    y=st.floats(-200, 200),
    theta=st.floats(-1e3, 1e3),
    guess=st.one_of(st.none(), st.floats(0, 480)),
    v=st.floats(0.0, 5.0),
    sigma=st.one_of(st.floats(0.0, 10.0), st.just(float("nan")), st.just(float("inf"))),
    omega_prev=st.floats(-1.0, 1.0),
)
def test_controllers_give_finite_bounded_commands(
    controller, x, y, theta, guess, v, sigma, omega_prev
):
    CALLS["controllers"] += 1
    path = _vineyard()
    lim = CommandLimits()
    gains = _controller_gains()[controller]
    pr = path.project(
        np.array([x]),
        np.array([y]),
        np.array([theta]),
        s_guess=None if guess is None else np.array([guess]),
    )
    inp = ControlInput(
        np.array([[x, y, theta]]),
        pr,
        path,
        np.array([v]),
        np.array([sigma]),
        np.array([omega_prev]),
        0.05,
        VEH,
        lim,
    )
    w = yaw_rate_command(controller, gains, inp)
    assert w.shape == (1,) and np.all(np.isfinite(w))
    # before the caller's limits: a commanded curvature |w / v| of at most 1/0.25 m (Stanley:
    # tan(max_steer) / L_eq = 2.6 1/m; pure pursuit: 2 / l_min), at v = 0 at most the
    # yaw-rate limit (or the previous command, which MPC keeps within one rate step)
    bound = max(v / 0.25, lim.max_yaw_rate, abs(omega_prev) + lim.max_yaw_accel * 0.05)
    assert abs(w[0]) <= bound + 1e-9
    limited = limit_yaw_rate(w, np.array([omega_prev]), 0.05, lim)
    assert abs(limited[0]) <= lim.max_yaw_rate + 1e-12


# ------------------------------------------------------------------------------------ parsers
def _nmea_sentence(body: str) -> bytes:
    cs = 0
    for ch in body.encode("ascii", "replace"):
        cs ^= ch
    return f"${body}*{cs:02X}\r\n".encode("ascii", "replace")


TALKERS = ["GP", "GN", "GL"]
TYPES = ["GGA", "RMC", "GNS", "GLL", "VTG", "GST", "ZDA", "HDT", "THS", "HPR"]
field = st.one_of(
    st.text(alphabet="0123456789.-+NSEWAVDFRMPE", max_size=12),
    st.sampled_from(
        [
            "",
            "123519.00",
            "4807.038",
            "N",
            "01131.000",
            "E",
            "4",
            "08",
            "0.9",
            "545.4",
            "M",
            "46.9",
            "230394",
            "A",
            "R",
            "99",
            "-1",
            "1e309",
            "nan",
        ]
    ),
)
sentence = st.builds(
    lambda talker, kind, fields, flip: _nmea_sentence(f"{talker}{kind}," + ",".join(fields))[
        : -5 if flip else None
    ],
    st.sampled_from([*TALKERS, "P"]),
    st.sampled_from([*TYPES, "TNL", "STI"]),
    st.lists(field, max_size=16),
    st.booleans(),
)
nmea_stream = st.lists(st.one_of(sentence, st.binary(max_size=40)), max_size=40).map(b"".join)


def _check_log(log):
    assert isinstance(log, GnssLog)
    json.dumps(log.summary(), allow_nan=False)  # the summary is JSON-safe


@_profile(150)
@given(data=st.one_of(st.binary(max_size=3000), nmea_stream))
def test_nmea_parser_never_raises_on_arbitrary_bytes(data):
    CALLS["nmea"] += 1
    try:
        log = parse_nmea_bytes(data)
    except UserError:
        return
    _check_log(log)


def _ubx_frame(cls: int, mid: int, payload: bytes) -> bytes:
    body = bytes([cls, mid]) + struct.pack("<H", len(payload)) + payload
    a = b = 0
    for byte in body:
        a = (a + byte) & 0xFF
        b = (b + a) & 0xFF
    return b"\xb5\x62" + body + bytes([a, b])


UBX_IDS = [
    (0x01, 0x07, 92),
    (0x01, 0x14, 36),
    (0x01, 0x04, 18),
    (0x01, 0x3C, 64),
    (0x01, 0x3C, 40),
    (0x01, 0x35, 8),
    (0x05, 0x01, 2),
]
ubx_frame = st.builds(
    lambda spec, payload, cut: _ubx_frame(spec[0], spec[1], payload)[: cut or None],
    st.sampled_from(UBX_IDS),
    st.binary(min_size=0, max_size=100),
    st.integers(0, 30),
)
ubx_exact = st.sampled_from(UBX_IDS).flatmap(
    lambda spec: st.binary(min_size=spec[2], max_size=spec[2]).map(
        lambda p: _ubx_frame(spec[0], spec[1], p)
    )
)
ubx_stream = st.lists(st.one_of(ubx_exact, ubx_frame, st.binary(max_size=30)), max_size=25).map(
    b"".join
)


@_profile(150)
@given(data=st.one_of(st.binary(max_size=3000), ubx_stream))
def test_ubx_parser_never_raises_on_arbitrary_bytes(data):
    CALLS["ubx"] += 1
    try:
        log = parse_ubx_bytes(data)
    except UserError:
        return
    _check_log(log)


@_profile(80)
@given(
    data=st.one_of(
        st.binary(max_size=2000), nmea_stream, ubx_stream, st.text(max_size=500).map(str.encode)
    ),
    ext=st.sampled_from(
        ["", ".nmea", ".ubx", ".csv", ".tsv", ".log", ".txt", ".bag", ".mcap", ".db3"]
    ),
)
def test_read_log_raises_only_user_errors_on_arbitrary_files(data, ext):
    CALLS["read_log"] += 1
    with tempfile.TemporaryDirectory() as d:
        f = FsPath(d) / f"log{ext}"
        f.write_bytes(data)
        try:
            log = read_log(f)
        except UserError as exc:
            assert "\n" not in str(exc).strip()
            return
        _check_log(log)
        assert log.valid.any()  # read_log promises at least one position epoch


# --------------------------------------------------------------------------------- projection
@cache
def _paths() -> dict[str, Path]:
    xs = np.linspace(0.0, 60.0, 13)
    return {
        "vineyard": row_route(),
        "arc": circle_route(radius=8.0, laps=0.8),
        "s-curve": Path.from_waypoints(np.column_stack([xs, 4.0 * np.sin(xs / 9.0)])),
    }


def _point(path: Path, s0: float, frac: float, cap: float = np.inf):
    """A point at arc length s0, offset along the left normal by frac x min(half the
    smallest radius, cap) [m]: away from the evolute (the centres of curvature)."""
    k_max = float(np.max(np.abs(path.curvature)))
    d = frac * min(0.5 / max(k_max, 1e-9), cap)
    x, y, h, _ = path.sample(s0)
    return float(x - d * np.sin(h)), float(y + d * np.cos(h)), float(h), d, k_max


@pytest.mark.parametrize("name", ["vineyard", "arc", "s-curve"])
@_profile(120)
@given(
    u=st.floats(0.0, 1.0),
    frac=st.floats(-0.95, 0.95),
    ang=st.floats(0.0, 2 * np.pi),
    step=st.floats(1e-6, 1e-3),
)
def test_projection_is_continuous_along_the_path(name, u, frac, ang, step):
    CALLS["projection"] += 1
    path = _paths()[name]
    s0 = 1.0 + u * (path.length - 2.0)  # away from the ends
    # the vineyard's rows are 3.75 m apart: stay nearer to this row than to the next
    x, y, h, d, k_max = _point(path, s0, frac, cap=1.25)
    a = path.project(x, y, h, s_guess=s0)
    b = path.project(x + step * np.cos(ang), y + step * np.sin(ang), h, s_guess=s0)
    lip = 1.0 / (1.0 - abs(d) * k_max)  # |ds/dq| of the exact curve; e_y moves at most 1:1
    assert abs(float(b.s - a.s)) <= 1.5 * lip * step + 1e-9
    assert abs(float(b.e_y - a.e_y)) <= 1.5 * step + 1e-9
    assert abs(float(a.s) - s0) <= 0.01  # the foot point is where the point came from
    assert abs(float(a.e_y) - d) <= 0.01


@pytest.mark.parametrize("name", ["arc", "s-curve"])
@pytest.mark.parametrize("window", [(2.0, 8.0), (1.0, 2.0)], ids=["default", "loop"])
@_profile(100)
@given(
    u=st.floats(0.0, 1.0),
    frac=st.floats(-0.95, 0.95),
    err=st.floats(-0.9, 0.9),
    theta=st.floats(-4.0, 4.0),
)
def test_windowed_projection_equals_global_near_a_non_overlapping_path(
    name, window, u, frac, err, theta
):
    CALLS["windowed"] += 1
    path = _paths()[name]
    s0 = u * path.length
    x, y, _, _, _ = _point(path, s0, frac)
    back, ahead = window
    g = path.project(x, y, theta)
    w = path.project(x, y, theta, s_guess=s0 + err, window_back=back, window_ahead=ahead)
    for a, b in zip(g, w, strict=True):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-9)

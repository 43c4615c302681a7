"""Size limits on every input a user controls, checked at the edge before any work.

Each limit is a named :class:`Limit` (value, unit, the environment variable that
overrides it). :func:`check` raises :class:`~orchardnav.errors.UserError` with one line
naming the field, the value and the limit, e.g.::

    scenario.toml: route.length: 1e7 m is above the limit 50 km

The values come from what orchards are (docs/world-parameters.md: rows of up to a few
hundred metres, blocks of up to a few hundred rows) with generous headroom, and from
measured costs (docs/faults.md, "Size limits"). A user who really needs more sets the
variable, e.g. ``ORCHARDNAV_LIMIT_PATH_LENGTH_M=200000``; the work then stays linear in the
size, only slower and bigger.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any

from orchardnav.errors import UserError

ENV_PREFIX = "ORCHARDNAV_LIMIT_"


@dataclass(frozen=True)
class Limit:
    """An upper bound on a user-controlled size.

    name     suffix of the overriding environment variable (``ORCHARDNAV_LIMIT_<name>``)
    default  the bound in ``unit``
    unit     unit of the value ("m", "s", "rows", "bytes", ...)
    what     what is bounded (for docs/faults.md and ``orchardnav limits``)
    """

    name: str
    default: float
    unit: str
    what: str

    @property
    def env(self) -> str:
        """Name of the environment variable that overrides the default."""
        return ENV_PREFIX + self.name

    @property
    def value(self) -> float:
        """The bound in force: the environment override if set (a positive number)."""
        raw = os.environ.get(self.env)
        if raw is None or not raw.strip():
            return float(self.default)
        try:
            v = float(raw)
        except ValueError:
            raise UserError(f"{self.env}={raw!r}: not a number") from None
        if not (v > 0.0):  # also refuses NaN
            raise UserError(f"{self.env}={raw!r}: a limit must be a positive number")
        return v

    def describe(self, value: float | None = None) -> str:
        """The bound (or ``value``) with a readable unit: ``50 km``, ``512 MiB``."""
        return _fmt(self.value if value is None else value, self.unit)


ROWS = Limit("ROWS", 1000, "rows", "rows of a generated route (--rows, route.n_rows)")
ROW_LENGTH = Limit("ROW_LENGTH_M", 2000.0, "m", "length of one row (--length, route.row_length)")
PATH_LENGTH = Limit(
    "PATH_LENGTH_M",
    50_000.0,
    "m",
    "length of a reference path: generated, straight, circle, fitted or read",
)
PATH_SAMPLES = Limit(
    "PATH_SAMPLES",
    2_000_000,
    "samples",
    "samples of a reference path (length / ds; route CSV rows)",
)
WAYPOINTS = Limit("WAYPOINTS", 200_000, "waypoints", "surveyed waypoints in a CSV or GeoJSON")
ROUTE_FILE = Limit(
    "ROUTE_FILE_BYTES",
    512 * 2**20,
    "bytes",
    "size of a waypoint or route file (CSV, GeoJSON)",
)
CSV_COLUMNS = Limit("CSV_COLUMNS", 1000, "columns", "columns of a CSV header (waypoints, logs)")
LOG_FILE = Limit(
    "LOG_BYTES",
    128 * 2**20,
    "bytes",
    "size of a GNSS log (NMEA, UBX, CSV; a ROS bag: all its files)",
)
SIM_DURATION = Limit(
    "SIM_DURATION_S", 2 * 3600.0, "s", "simulated time of one trial (sim.duration, sim.max_time)"
)
SIM_SECONDS = Limit(
    "SIM_VEHICLE_SECONDS",
    2.0e7,
    "vehicle-s",
    "trials x methods x simulated time of one `run`",
)
RECORDED_SECONDS = Limit(
    "RECORDED_SECONDS",
    30_000.0,
    "vehicle-s",
    "recorded time series: --series trials x methods x simulated time",
)

ALL: tuple[Limit, ...] = (
    ROWS,
    ROW_LENGTH,
    PATH_LENGTH,
    PATH_SAMPLES,
    WAYPOINTS,
    ROUTE_FILE,
    CSV_COLUMNS,
    LOG_FILE,
    SIM_DURATION,
    SIM_SECONDS,
    RECORDED_SECONDS,
)


def _num(v: float) -> str:
    """Short, exact-looking number: 1000, 2.5, 1e7, 1.25e-05."""
    v = float(v)
    if not math.isfinite(v):
        return str(v)
    if v == int(v) and abs(v) < 1e6:
        return str(int(v))
    return f"{v:.6g}".replace("e+0", "e").replace("e+", "e").replace("e-0", "e-")


def _fmt(v: float, unit: str) -> str:
    if unit == "m" and abs(v) >= 1000.0:
        return f"{_num(v / 1000.0)} km"
    if unit == "bytes":
        for div, name in ((2**30, "GiB"), (2**20, "MiB"), (2**10, "KiB")):
            if abs(v) >= div:
                return f"{_num(round(v / div, 1))} {name}"
        return f"{_num(v)} bytes"
    if unit == "s" and abs(v) >= 3600.0:
        return f"{_num(round(v / 3600.0, 3))} h"
    return f"{_num(v)} {unit}"


def check(value: float, limit: Limit, field: str, source: str | None = None) -> None:
    """Raise :class:`UserError` when ``value`` (in ``limit.unit``) exceeds ``limit``.

    ``field`` names the input (``route.length``, ``--rows``); ``source`` the file, if any.
    The message is one line: ``SOURCE: FIELD: VALUE is above the limit LIMIT (set
    ORCHARDNAV_LIMIT_... to raise it)``. Non-finite values are refused too.
    """
    v = float(value)
    bound = limit.value
    if math.isfinite(v) and v <= bound:
        return
    where = f"{source}: " if source else ""
    if math.isnan(v):
        raise UserError(f"{where}{field}: not a number (nan)")
    shown = _fmt(v, "bytes") if limit.unit == "bytes" else f"{_num(v)} {limit.unit}"
    raise UserError(
        f"{where}{field}: {shown} is above the limit {limit.describe()} "
        f"(set {limit.env} to raise it)"
    )


def file_size(path: str | os.PathLike[str]) -> int:
    """Size in bytes of a file, or of all files under a directory (a ROS 2 bag); 0 if absent."""
    p = os.fspath(path)
    try:
        if os.path.isdir(p):
            total = 0
            for root, _, files in os.walk(p):
                for f in files:
                    try:
                        total += os.path.getsize(os.path.join(root, f))
                    except OSError:
                        pass
            return total
        return os.path.getsize(p)
    except OSError:
        return 0


def check_file(path: str | os.PathLike[str], limit: Limit, what: str = "file size") -> None:
    """Refuse a file (or bag directory) larger than ``limit`` (bytes) before reading it."""
    check(file_size(path), limit, what, source=os.fspath(path))


def route_length(
    n_rows: int,
    row_length: float,
    spacing: float,
    r_min: float,
    headland: float,
    lead_in: float,
    lead_out: float,
) -> float:
    """Length [m] of :func:`orchardnav.paths.routes.row_route` with these arguments.

    Rows plus, per headland turn, two headland straights and the turn's arcs (omega when
    spacing < 2 r_min, else U), plus the leads. Computed without building the path, so a
    hostile size is refused in microseconds.
    """
    r, d = float(r_min), float(spacing)
    if d < 2.0 * r:
        a = math.sqrt(max(4.0 * r * r - (0.5 * d + r) ** 2, 0.0))
        phi = math.atan2(0.5 * d + r, a)
        turn = 2.0 * r * (0.5 * math.pi - phi) + r * (2.0 * math.pi - 2.0 * phi)
    else:
        turn = math.pi * r + (d - 2.0 * r)
    n = int(n_rows)
    return (
        n * float(row_length)
        + max(n - 1, 0) * (2.0 * float(headland) + turn)
        + float(lead_in)
        + float(lead_out)
    )


def check_path(length: float, ds: float, field: str, source: str | None = None) -> None:
    """Refuse a path longer than :data:`PATH_LENGTH` or with more than
    :data:`PATH_SAMPLES` samples at spacing ``ds`` [m]."""
    check(length, PATH_LENGTH, field, source)
    if ds > 0 and math.isfinite(ds):
        n = length / ds
        if n > PATH_SAMPLES.value:
            where = f"{source}: " if source else ""
            raise UserError(
                f"{where}{field}: {_num(length)} m at ds = {_num(ds)} m is {_num(round(n))} "
                f"samples, above the limit {PATH_SAMPLES.describe()} "
                f"(set {PATH_SAMPLES.env} to raise it)"
            )


def sim_time_bound(scenario: Any) -> float:
    """Upper bound [s] of the simulated time of one trial of ``scenario`` (as the loop
    ends it: ``sim.duration``, else ``min(max_time, 1.5 length / speed + 30)``, with the
    route length computed analytically; ``max_time`` for a waypoint route)."""
    sim, r = scenario.sim, scenario.route
    if sim.duration > 0:
        return float(sim.duration)
    if r.kind == "rows":
        length = route_length(
            r.n_rows, r.row_length, r.spacing, r.r_min, r.headland, r.lead_in, r.lead_out
        )
    elif r.kind == "straight":
        length = float(r.length)
    elif r.kind == "circle":
        length = 2.0 * math.pi * r.radius * r.laps
    else:
        return float(sim.max_time)
    return float(min(sim.max_time, 1.5 * length / scenario.speed + 30.0))


def check_run_size(
    scenario: Any, trials: int, n_methods: int, series: int, explicit_series: bool
) -> tuple[int, str | None]:
    """Check ``orchardnav run``'s work and recorded series before simulating.

    Refuses trials x methods x simulated time above :data:`SIM_SECONDS`. The time series
    of ``series`` trials take memory in proportion to series x methods x time
    (:data:`RECORDED_SECONDS`): above it, an explicit ``--series`` is refused, the default
    is lowered. Returns the number of trials to record and a note (or None) for the user.
    """
    t = sim_time_bound(scenario)
    check(trials * n_methods * t, SIM_SECONDS, "--trials x methods x simulated time")
    if series * n_methods * t <= RECORDED_SECONDS.value:
        return series, None
    if explicit_series:
        check(series * n_methods * t, RECORDED_SECONDS, "--series x methods x simulated time")
    k = int(RECORDED_SECONDS.value // (n_methods * t))
    note = (
        f"note: time series for the first {k} trial(s) only: {series} x {n_methods} methods "
        f"x {_num(round(t))} s is above the limit {RECORDED_SECONDS.describe()} "
        f"(set {RECORDED_SECONDS.env} to raise it)"
    )
    return k, note


__all__ = [
    "ALL",
    "CSV_COLUMNS",
    "LOG_FILE",
    "PATH_LENGTH",
    "PATH_SAMPLES",
    "RECORDED_SECONDS",
    "ROUTE_FILE",
    "ROWS",
    "ROW_LENGTH",
    "SIM_DURATION",
    "SIM_SECONDS",
    "WAYPOINTS",
    "Limit",
    "check",
    "check_file",
    "check_path",
    "check_run_size",
    "file_size",
    "route_length",
    "sim_time_bound",
]

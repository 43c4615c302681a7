"""A small, seeded calibration-drive simulator (for tests and the recovery benchmark).

Independent of :mod:`orchardnav.sim` on purpose: it drives a route with a pure-pursuit law
on the TRUE pose and writes what a real vehicle logs. World: specification §2 kinematics
(:func:`orchardnav.vehicle.kinematics.step`, taken along the mid-step heading) at
``world_hz`` with the true radius and
gauge and a random firm-ground slip (0.03 plus slowly varying Ornstein-Uhlenbeck parts, a
common one and one per track). Drive: the controller runs at ``control_hz`` and maps its
(v, omega) to sprocket commands with the NOMINAL vehicle (it does not know the truth); a
command takes effect one control period later and the sprocket speed follows it with a
first-order lag ``tau``. Sensors: encoders at ``control_hz`` (count difference of a
``cpr`` counts-per-revolution encoder over the period, plus white noise); dual-antenna GNSS
at ``gnss_hz`` (RTK fixed, antenna at reference + R(theta) [l_f, l_l], white noise per axis;
raw heading theta - psi + noise, so that theta = raw + psi as in specification §1).

All draws come from ``numpy.random.default_rng(seed)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path as FsPath

import numpy as np

from orchardnav._types import Array
from orchardnav.calibration.route import CalibrationRoute, calibration_route
from orchardnav.vehicle.kinematics import body_velocity, step

LAT0, LON0 = 46.0664, 11.1211  # datum of the written logs (a vineyard near Trento)


@dataclass(frozen=True)
class TrueVehicle:
    """The simulated vehicle's true parameters (defaults: the acceptance test of issue 19).

    Attributes:
        radius: true sprocket radius [m] (nominal 0.15, +3 %).
        gauge: true effective gauge [m] (nominal 0.90, +8 %).
        lever_forward, lever_left: antenna lever arm [m].
        heading_offset: heading mounting offset psi [rad] (theta = raw + psi).
        tau: actuator first-order lag [s].
        latency: actuator dead time [s] (one control period).
        slip: mean firm-ground slip [-]; slip_sd: sd of its slow variation (common and per
            track), slip_tc: its correlation time [s].
    """

    radius: float = 0.15 * 1.03
    gauge: float = 0.90 * 1.08
    lever_forward: float = 0.4
    lever_left: float = 0.1
    heading_offset: float = math.radians(1.5)
    tau: float = 0.15
    latency: float = 0.05
    slip: float = 0.03
    slip_sd: float = 0.003
    slip_tc: float = 3.0


@dataclass(frozen=True, eq=False)
class SimulatedDrive:
    """Logged arrays of a simulated drive (one clock, seconds from the start)."""

    t_enc: Array
    omega_left: Array
    omega_right: Array
    t_gnss: Array
    x: Array
    y: Array
    heading: Array
    t_cmd: Array
    cmd_left: Array
    cmd_right: Array
    truth: TrueVehicle
    mean_slip: float

    def write(self, directory: str | FsPath, stem: str = "drive") -> tuple[FsPath, FsPath, FsPath]:
        """Write GNSS CSV (lat/lon about :data:`LAT0`, :data:`LON0`, the project's GnssLog
        format), encoder CSV (t, omega_left, omega_right) and commands CSV (t, left, right).
        Returns the three paths."""
        from orchardnav.geometry.frames import enu_to_geodetic
        from orchardnav.io.record import GnssLog

        d = FsPath(directory)
        d.mkdir(parents=True, exist_ok=True)
        lat, lon, _ = enu_to_geodetic(self.x, self.y, np.zeros_like(self.x), LAT0, LON0, 0.0)
        n = self.t_gnss.size
        log = GnssLog.from_columns(
            self.t_gnss,
            lat=np.asarray(lat, dtype=float),
            lon=np.asarray(lon, dtype=float),
            height=np.zeros(n),
            fix=np.full(n, 4),
            h_acc=np.full(n, 0.01 * math.sqrt(2.0)),
            heading=self.heading,
            heading_acc=np.full(n, 0.0035),
            n_sats=np.full(n, 18),
            hdop=np.full(n, 0.7),
        )
        gnss = log.to_csv(d / f"{stem}_gnss.csv")
        enc = d / f"{stem}_encoders.csv"
        _write_columns(
            enc, ("t", "omega_left", "omega_right"), self.t_enc, self.omega_left, self.omega_right
        )
        cmd = d / f"{stem}_commands.csv"
        _write_columns(cmd, ("t", "left", "right"), self.t_cmd, self.cmd_left, self.cmd_right)
        return gnss, enc, cmd


def _write_columns(path: FsPath, names: tuple[str, ...], *cols: Array) -> None:
    with path.open("w", encoding="utf-8") as fh:
        fh.write(",".join(names) + "\n")
        for row in zip(*cols, strict=True):
            fh.write(",".join(repr(float(v)) for v in row) + "\n")


def simulate_drive(
    seed: int,
    truth: TrueVehicle | None = None,
    route: CalibrationRoute | None = None,
    nominal_radius: float = 0.15,
    nominal_gauge: float = 0.90,
    world_hz: int = 100,
    control_hz: int = 20,
    gnss_hz: int = 10,
    cpr: int = 4096,
    encoder_noise: float = 0.01,
    gnss_sigma: float = 0.01,
    heading_sigma: float = 0.0035,
    lookahead: float = 1.2,
) -> SimulatedDrive:
    """Drive ``route`` (default :func:`calibration_route`) once; see the module docstring.

    Speeds in rad/s, lengths in m, times in s. The vehicle starts at rest on the route's
    start pose, stops ``route.stop_time`` at each ``route.stop_s`` and the drive ends after
    the last stop.
    """
    truth = truth or TrueVehicle()
    route = route or calibration_route()
    rng = np.random.default_rng(seed)
    path = route.path
    px, py, ps = np.asarray(path.x), np.asarray(path.y), np.asarray(path.s)
    h = 1.0 / world_hz
    per_ctrl = world_hz // control_hz
    per_gnss = world_hz // gnss_hz
    lat_steps = round(truth.latency * world_hz)
    a_lag = math.exp(-h / truth.tau)
    mean_fac = truth.tau / h * (1.0 - a_lag)  # mean over a step of a first-order response
    a_ou = math.exp(-h / truth.slip_tc)
    b_ou = truth.slip_sd * math.sqrt(1.0 - a_ou**2)
    ou = rng.normal(0.0, truth.slip_sd, 3)  # common, left, right
    x = np.array([px[0], py[0], float(path.heading[0])])
    omega = np.zeros(2)
    angle = np.zeros(2)
    pending: list[tuple[int, Array]] = []
    target = np.zeros(2)
    i_near = 0
    stops = list(route.stop_s)
    stop_until = -1
    t_end_step: int | None = None
    enc_t, enc_l, enc_r, counts_prev = [], [], [], np.zeros(2)
    g_t, g_x, g_y, g_h = [], [], [], []
    c_t, c_l, c_r = [], [], []
    slip_sum = slip_dist = 0.0
    max_steps = int((route.duration * 3 + 60) * world_hz)
    for n in range(max_steps):
        t = n * h
        if n % per_ctrl == 0:
            if n > 0:  # encoders: count difference over the last control period
                counts = np.floor(angle * cpr / (2.0 * math.pi))
                sp = (counts - counts_prev) * 2.0 * math.pi / cpr / (per_ctrl * h)
                sp = sp + rng.normal(0.0, encoder_noise, 2)
                counts_prev = counts
                enc_t.append(t)
                enc_l.append(float(sp[0]))
                enc_r.append(float(sp[1]))
            lo, hi = max(0, i_near - 20), min(px.size, i_near + 200)
            i_near = lo + int(np.argmin((px[lo:hi] - x[0]) ** 2 + (py[lo:hi] - x[1]) ** 2))
            s_now = ps[i_near]
            if stops and s_now >= stops[0] - 0.02:
                stops.pop(0)
                stop_until = n + int(route.stop_time * world_hz)
                if not stops:
                    t_end_step = stop_until
            v_cmd = 0.0 if n < stop_until or t_end_step is not None else route.speed
            j = min(px.size - 1, int(np.searchsorted(ps, s_now + lookahead)))
            dx, dy = px[j] - x[0], py[j] - x[1]
            alpha = math.atan2(dy, dx) - x[2]
            dist = max(math.hypot(dx, dy), 0.3)
            w_cmd = v_cmd * 2.0 * math.sin(alpha) / dist
            cmd = np.array(
                [
                    (v_cmd - 0.5 * w_cmd * nominal_gauge) / nominal_radius,
                    (v_cmd + 0.5 * w_cmd * nominal_gauge) / nominal_radius,
                ]
            )
            cmd = np.clip(cmd, -20.0, 20.0)
            c_t.append(t)
            c_l.append(float(cmd[0]))
            c_r.append(float(cmd[1]))
            pending.append((n + lat_steps, cmd))
        while pending and pending[0][0] <= n:
            target = pending.pop(0)[1]
        if n % per_gnss == 0:
            c, s = math.cos(x[2]), math.sin(x[2])
            g_t.append(t)
            g_x.append(
                x[0] + c * truth.lever_forward - s * truth.lever_left + rng.normal(0.0, gnss_sigma)
            )
            g_y.append(
                x[1] + s * truth.lever_forward + c * truth.lever_left + rng.normal(0.0, gnss_sigma)
            )
            g_h.append(
                float(
                    np.angle(
                        np.exp(1j * (x[2] - truth.heading_offset + rng.normal(0.0, heading_sigma)))
                    )
                )
            )
        if t_end_step is not None and n >= t_end_step:
            break
        # actuators: exact first-order lag over the step; the mean speed moves the vehicle
        w_mean = target + (omega - target) * mean_fac
        omega = target + (omega - target) * a_lag
        angle = angle + w_mean * h
        ou = a_ou * ou + b_ou * rng.normal(size=3)
        slip = truth.slip + ou[0] + ou[1:]
        eta = np.array([slip[0], slip[1], 0.0])
        # specification §2 step, taken along the mid-step heading: the plain Euler form moves
        # along the heading at the start of the step, a lag of T/2 that looks exactly like
        # a forward lever-arm shift of v T/2 (5 mm at 1 m/s and 100 Hz) in the fit
        _, yaw_rate = body_velocity(w_mean, eta, truth.radius, truth.gauge)
        half = np.array([x[0], x[1], x[2] + 0.5 * h * float(yaw_rate)])
        x = step(half, w_mean, eta, h, truth.radius, truth.gauge)
        x[2] -= 0.5 * h * float(yaw_rate)
        dist_step = abs(truth.radius * float(np.mean(w_mean)))
        slip_sum += float(np.mean(slip)) * dist_step
        slip_dist += dist_step
    return SimulatedDrive(
        t_enc=np.asarray(enc_t),
        omega_left=np.asarray(enc_l),
        omega_right=np.asarray(enc_r),
        t_gnss=np.asarray(g_t),
        x=np.asarray(g_x),
        y=np.asarray(g_y),
        heading=np.asarray(g_h),
        t_cmd=np.asarray(c_t),
        cmd_left=np.asarray(c_l),
        cmd_right=np.asarray(c_r),
        truth=truth,
        mean_slip=slip_sum / slip_dist if slip_dist > 0 else truth.slip,
    )


__all__ = ["LAT0", "LON0", "SimulatedDrive", "TrueVehicle", "simulate_drive"]

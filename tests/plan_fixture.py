"""A serpentine drive over strips 1 m apart, off some strips by more than half a spacing.

Six strips (ids ``1`` .. ``6``, local x/y metres, running 30 deg east of north),
:data:`SPACING` apart and :data:`LENGTH` long, driven in plan order,
serpentine, each at its own known lateral offset left of the direction of travel
(:data:`OFFSETS`: 0.3, 0.6 and 0.9 spacings on strips 1, 3, 5, each towards the next
strip, which is driven on its line). Between the strips a bulb turn
:data:`HEAD` metres into the headland. The plan also holds a 0.01 m strip ``0`` and a
strip ``7`` beyond the last one, both ``include = n`` and not driven.

Run it to write the files of ``tests/data/plan/`` (the README's example; 2 Hz keeps the
log short):

    python tests/plan_fixture.py tests/data/plan
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

SPACING = 1.0  # [m]
LENGTH = 20.0  # [m]
YAW = math.radians(60.0)  # ENU yaw of the strips, start -> end (azimuth 30 deg)
#: Known lateral offset of each strip's pass [m], left of the direction of travel.
OFFSETS = {"1": 0.3, "2": 0.0, "3": 0.6, "4": 0.0, "5": 0.9, "6": 0.0}
HEAD = 2.0  # [m] run beyond each strip end, and the depth of the bulb turn
SPEED = 1.0  # [m/s]


def _frame() -> tuple[np.ndarray, np.ndarray]:
    u = np.array([math.cos(YAW), math.sin(YAW)])  # along the strips
    return u, np.array([-u[1], u[0]])  # across, to the left


def _dense_path(offsets: dict[str, float], length: float) -> np.ndarray:
    """(N, 2) points (along, across) [m] of the drive, every ~1 cm."""
    parts = []
    ids = list(offsets)
    for k, sid in enumerate(ids):
        fwd = k % 2 == 0
        v = k * SPACING + (offsets[sid] if fwd else -offsets[sid])
        u0, u1 = (-HEAD, length + HEAD) if fwd else (length + HEAD, -HEAD)
        n = round(abs(u1 - u0) / 0.01)
        parts.append(np.column_stack([np.linspace(u0, u1, n, endpoint=False), np.full(n, v)]))
        if k + 1 < len(ids):
            nxt = (k + 1) * SPACING + (-offsets[ids[k + 1]] if fwd else offsets[ids[k + 1]])
            phi = np.linspace(0.0, math.pi, 2000, endpoint=False)
            bulb = u1 + (1.0 if fwd else -1.0) * HEAD * np.sin(phi)
            parts.append(np.column_stack([bulb, v + (nxt - v) * (1.0 - np.cos(phi)) / 2.0]))
    return np.concatenate(parts)


def drive(
    rate: float,
    offsets: dict[str, float] = OFFSETS,
    length: float = LENGTH,
    noise: float = 0.0,
    yaw_noise: float = 0.0,
    seed: int = 35,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(t [s], x, y [m], yaw [rad]) of the drive at ``rate`` [Hz] and :data:`SPEED`, ENU;
    ``noise`` [m] and ``yaw_noise`` [rad] are 1-sigma noises (seeded)."""
    st = _dense_path(offsets, length)
    u, v = _frame()
    xy = st[:, :1] * u + st[:, 1:] * v
    d = np.r_[0.0, np.cumsum(np.hypot(*np.diff(xy, axis=0).T))]
    yaw_dense = np.unwrap(np.arctan2(*np.gradient(xy, axis=0).T[::-1]))
    s = np.arange(0.0, d[-1], SPEED / rate)
    x, y = np.interp(s, d, xy[:, 0]), np.interp(s, d, xy[:, 1])
    yaw = np.angle(np.exp(1j * np.interp(s, d, yaw_dense)))
    rng = np.random.default_rng(seed)
    x, y = x + rng.normal(0.0, noise, s.size), y + rng.normal(0.0, noise, s.size)
    return s / SPEED, x, y, yaw + rng.normal(0.0, yaw_noise, s.size)


def write_plan(path: Path, length: float = LENGTH) -> Path:
    """The plan CSV (``id, start_x, start_y, end_x, end_y, include``)."""
    u, v = _frame()
    lines = ["id,start_x,start_y,end_x,end_y,include"]
    for k in range(-1, len(OFFSETS) + 1):  # strip 0 and 7: excluded, not driven
        a = k * SPACING * v
        b = a + (0.01 if k < 0 else length) * u
        inc = "y" if 0 <= k < len(OFFSETS) else "n"
        lines.append(f"{k + 1},{a[0]:.4f},{a[1]:.4f},{b[0]:.4f},{b[1]:.4f},{inc}")
    path.write_text("\n".join(lines) + "\n")
    return path


def write_drive(path: Path, rate: float, columns: str = "heading", **kw: float) -> Path:
    """The drive as CSV ``t, x, y, fix`` and the direction as ``heading`` or ``course``
    [rad, ENU] (``columns``; ``"track"``: neither)."""
    t, x, y, yaw = drive(rate, **kw)  # type: ignore[arg-type]
    extra = columns != "track"
    head = "t,x,y,fix" + (f",{columns}" if extra else "")
    rows = [f"{a:.2f},{b:.4f},{c:.4f},4" + (f",{d:.4f}" if extra else "")
            for a, b, c, d in zip(t, x, y, yaw, strict=True)]  # fmt: skip
    path.write_text(head + "\n" + "\n".join(rows) + "\n")
    return path


def write(out_dir: Path) -> tuple[Path, Path]:
    """``plan.csv`` and ``drive.csv`` (2 Hz, heading; noise 1 cm, 2 mrad) in ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    plan = write_plan(out_dir / "plan.csv")
    return plan, write_drive(out_dir / "drive.csv", 2.0, noise=0.01, yaw_noise=0.002)


if __name__ == "__main__":
    for f in write(Path(sys.argv[1] if len(sys.argv) > 1 else ".")):
        print(f)

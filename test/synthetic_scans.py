"""Synthetic 2D laser scans ray-cast in polygonal worlds the tests own.

A world is an array of wall segments ``(S, 4)`` = ``(x0, y0, x1, y1)`` [m]. A scan is ray-cast
beam by beam from the sensor pose at the beam's time, so a moving sensor produces the skew of
a real sweep. Range noise is Gaussian; invalid beams (NaN, +inf, 0) are sprinkled in at random
and beams that hit nothing within range are +inf, as real drivers report them.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from odom_laser_calib.core import se2
from odom_laser_calib.matching.scan import LaserScanData


def _polygon(vertices: list[tuple[float, float]]) -> NDArray[np.float64]:
    v = np.asarray(vertices, dtype=float)
    return np.column_stack([v, np.roll(v, -1, axis=0)])


def _box(cx: float, cy: float, w: float, h: float, yaw_rad: float = 0.0) -> NDArray[np.float64]:
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    corners = [(cx + c * dx - s * dy, cy + s * dx + c * dy)
               for dx, dy in ((-w / 2, -h / 2), (w / 2, -h / 2), (w / 2, h / 2), (-w / 2, h / 2))]
    return _polygon(corners)


def room_world() -> NDArray[np.float64]:
    """An irregular 12 m x 9 m room (no symmetry) with an alcove, a pillar and three boxes."""
    walls = _polygon([(-6.0, -4.5), (6.0, -4.5), (6.0, 1.5), (4.0, 1.5), (4.0, 4.5),
                      (-3.0, 4.5), (-4.5, 3.0), (-6.0, 3.0)])
    return np.vstack([walls, _box(2.5, -2.0, 1.2, 0.8, 0.3), _box(-3.5, -1.5, 0.6, 0.6, 0.0),
                      _box(-1.0, 2.8, 1.5, 0.5, -0.2), _box(3.0, 3.2, 0.3, 0.3, 0.0)])


def other_room_world() -> NDArray[np.float64]:
    """A different, smaller room (for 'disjoint scans' tests): a skewed hexagon."""
    return _polygon([(-2.0, -1.0), (1.5, -2.5), (3.0, 0.5), (2.0, 2.5), (-0.5, 3.0), (-2.5, 1.0)])


def corridor_world(length_m: float = 200.0, width_m: float = 2.0) -> NDArray[np.float64]:
    """Two parallel featureless walls along x, far longer than the sensor's range."""
    half = width_m / 2.0
    return np.array([[-length_m / 2, -half, length_m / 2, -half],
                     [-length_m / 2, half, length_m / 2, half]])


def raycast(world: NDArray[np.float64], origins_xy: NDArray[np.float64],
            directions_rad: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distance along each ray (origin (B, 2), direction (B,)) to the first wall; inf if none."""
    o = np.asarray(origins_xy, dtype=float).reshape(-1, 2)[:, None, :]
    d = np.stack([np.cos(directions_rad), np.sin(directions_rad)], axis=-1)[:, None, :]
    a = world[None, :, 0:2]
    e = world[None, :, 2:4] - a
    denom = d[..., 0] * e[..., 1] - d[..., 1] * e[..., 0]
    w = a - o
    with np.errstate(divide='ignore', invalid='ignore'):
        t = (w[..., 0] * e[..., 1] - w[..., 1] * e[..., 0]) / denom   # along the ray
        u = (w[..., 0] * d[..., 1] - w[..., 1] * d[..., 0]) / denom   # along the wall
    hit = (np.abs(denom) > 1e-12) & (t > 1e-9) & (u >= 0.0) & (u <= 1.0)
    return np.where(hit, t, np.inf).min(axis=1)


@dataclass(frozen=True)
class Scanner:
    """A scanner model: beams, field of view, noise, timing."""

    n_beams: int = 360
    fov_rad: float = 2.0 * np.pi
    range_min_m: float = 0.1
    range_max_m: float = 30.0
    noise_std_m: float = 0.01
    #: Fraction of beams replaced by NaN, +inf or 0 (a third each).
    invalid_fraction: float = 0.03
    #: Duration of one sweep [s]; the beams are spread over it.
    sweep_time_s: float = 0.1
    #: The beams turned by this from the centred grid (an interlacing scanner's sweeps) [rad].
    angle_offset_rad: float = 0.0

    @property
    def angle_min_rad(self) -> float:
        return (-np.pi if self.full_circle else -self.fov_rad / 2.0) + self.angle_offset_rad

    @property
    def full_circle(self) -> bool:
        return self.fov_rad >= 2.0 * np.pi - 1e-9

    @property
    def angle_increment_rad(self) -> float:
        return self.fov_rad / (self.n_beams if self.full_circle else self.n_beams - 1)


SCANNER_360 = Scanner(n_beams=360, fov_rad=2.0 * np.pi)
SCANNER_270 = Scanner(n_beams=1081, fov_rad=np.deg2rad(270.0), sweep_time_s=0.025)


def pose_along_twist(start_pose: NDArray[np.float64], twist: tuple[float, float, float],
                     dt_s: NDArray[np.float64]) -> NDArray[np.float64]:
    """Poses after moving for ``dt_s`` at a constant body twist (vx, vy, ω) from ``start_pose``."""
    vx, vy, w = twist
    dt = np.asarray(dt_s, dtype=float)
    th = w * dt
    # Exact SE(2) exponential of a constant twist.
    small = np.abs(th) < 1e-9
    safe = np.where(small, 1.0, th)
    a = np.where(small, dt, np.sin(safe) / np.where(small, 1.0, w))
    b = np.where(small, 0.0, (1.0 - np.cos(safe)) / np.where(small, 1.0, w))
    dx = a * vx - b * vy
    dy = b * vx + a * vy
    return se2.compose(np.asarray(start_pose, dtype=float), np.stack([dx, dy, th], axis=-1))


def make_scan(world: NDArray[np.float64], pose: NDArray[np.float64], rng: np.random.Generator, *,
              scanner: Scanner = SCANNER_360, twist: tuple[float, float, float] = (0.0, 0.0, 0.0),
              stamp_ns: int = 1_000_000_000) -> LaserScanData:
    """Ray-cast one sweep; ``pose`` is the sensor pose at the stamp (the first beam).

    With a non-zero ``twist`` (vx, vy, ω in the sensor frame) the sensor moves during the sweep,
    and beam i is cast from the pose at ``i * time_increment``.
    """
    n = scanner.n_beams
    angles = scanner.angle_min_rad + np.arange(n) * scanner.angle_increment_rad
    time_increment_s = scanner.sweep_time_s / n
    poses = pose_along_twist(pose, twist, np.arange(n) * time_increment_s)
    ranges = raycast(world, poses[:, :2], poses[:, 2] + angles)
    ranges = ranges + rng.normal(0.0, scanner.noise_std_m, n)
    ranges[ranges > scanner.range_max_m] = np.inf
    n_bad = int(round(scanner.invalid_fraction * n))
    bad = rng.choice(n, size=n_bad, replace=False)
    ranges[bad] = np.array([np.nan, np.inf, 0.0])[np.arange(n_bad) % 3]
    return LaserScanData(stamp_ns=stamp_ns, angle_min_rad=scanner.angle_min_rad,
                         angle_increment_rad=scanner.angle_increment_rad,
                         time_increment_s=time_increment_s, scan_time_s=scanner.sweep_time_s,
                         range_min_m=scanner.range_min_m, range_max_m=scanner.range_max_m,
                         ranges_m=ranges, frame_id='laser')


def random_poses_in_room(rng: np.random.Generator, n: int) -> NDArray[np.float64]:
    """Sensor poses well inside the open part of :func:`room_world`, clear of the obstacles."""
    out = []
    world = room_world()
    while len(out) < n:
        p = np.array([rng.uniform(-4.5, 4.5), rng.uniform(-3.5, 2.5), rng.uniform(-np.pi, np.pi)])
        # Keep 0.6 m from every wall and obstacle.
        clearance = raycast(world, np.repeat(p[None, :2], 16, 0), np.linspace(0, 2 * np.pi, 16, endpoint=False))
        if clearance.min() > 0.6 and np.isfinite(clearance).all():
            out.append(p)
    return np.array(out)

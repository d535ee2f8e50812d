"""LaserScan-like input -> valid points in the sensor frame; per-beam times; deskew.

No ROS types here: the node converts ``sensor_msgs/LaserScan`` into :class:`LaserScanData`.

Conventions (as in ``sensor_msgs/LaserScan`` and REP 117):

- beam ``i`` has angle ``angle_min + i * angle_increment`` in the sensor frame (x forward,
  y left, counter-clockwise angles) and was measured at ``stamp + i * time_increment``, so the
  stamp is the time of the first beam;
- a reading ``r`` is valid when it is finite, non-zero and ``range_min <= r <= range_max``.

Frames: a :class:`PreparedScan` holds its points in the sensor frame *at the scan stamp*. Before
:func:`deskew` that is only true for a sensor at rest; after it, it is true for a moving one.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odom_laser_calib.config import ScanConfig
from odom_laser_calib.core import se2
from odom_laser_calib.errors import DeskewError

#: The reasons a reading is rejected, in the order they are tested.
REJECTION_REASONS: tuple[str, ...] = ('nan', 'inf', 'zero', 'below_min', 'above_max')


def _readonly(array: ArrayLike, dtype: type) -> NDArray:
    out = np.array(array, dtype=dtype)
    out.flags.writeable = False
    return out


@dataclass(frozen=True, kw_only=True)
class LaserScanData:
    """One sweep of a 2D laser scanner, with the fields of ``sensor_msgs/LaserScan``."""

    #: Time of the first beam [ns since the epoch of the message clock].
    stamp_ns: int
    #: Angle of the first beam in the sensor frame [rad].
    angle_min_rad: float
    #: Angle between consecutive beams (negative for clockwise scanners) [rad].
    angle_increment_rad: float
    #: Time between consecutive beams (0 if unknown) [s].
    time_increment_s: float
    #: Time between scans [s].
    scan_time_s: float
    #: Shortest valid range [m].
    range_min_m: float
    #: Longest valid range [m].
    range_max_m: float
    #: One range per beam [m], shape (n_beams,).
    ranges_m: NDArray[np.float64]
    #: Frame of the sensor, informational.
    frame_id: str = ''

    def __post_init__(self) -> None:
        object.__setattr__(self, 'ranges_m', _readonly(self.ranges_m, np.float64).reshape(-1))

    @property
    def n_beams(self) -> int:
        return int(self.ranges_m.shape[0])


@dataclass(frozen=True, kw_only=True)
class PreparedScan:
    """The valid readings of a scan as points, with where and when each was measured.

    ``time_offset_ns[i]`` is the measurement time of point ``i`` *relative to* ``stamp_ns``
    (add ``stamp_ns`` for the absolute time). ``angle_rad`` and ``beam_index`` are those of
    the beam that measured the point (the bearing of a deskewed point may differ slightly).
    """

    stamp_ns: int
    #: Valid points in the sensor frame at the stamp [m], shape (N, 2), in beam order.
    points_xy_m: NDArray[np.float64]
    #: Index of the beam of each point, shape (N,), increasing.
    beam_index: NDArray[np.intp]
    #: Angle of the beam of each point in the sensor frame [rad], shape (N,).
    angle_rad: NDArray[np.float64]
    #: Time of each point relative to ``stamp_ns`` [ns], shape (N,).
    time_offset_ns: NDArray[np.int64]
    #: Number of beams of the raw scan (valid or not).
    n_beams: int
    angle_min_rad: float
    angle_increment_rad: float
    #: Count of rejected readings per reason (every reason of REJECTION_REASONS is present).
    rejected: Mapping[str, int] = field(default_factory=lambda: MappingProxyType({}))
    #: True when the points were motion-compensated by :func:`deskew`.
    deskewed: bool = False
    frame_id: str = ''

    def __post_init__(self) -> None:
        object.__setattr__(self, 'points_xy_m', _readonly(self.points_xy_m, np.float64).reshape(-1, 2))
        object.__setattr__(self, 'beam_index', _readonly(self.beam_index, np.intp))
        object.__setattr__(self, 'angle_rad', _readonly(self.angle_rad, np.float64))
        object.__setattr__(self, 'time_offset_ns', _readonly(self.time_offset_ns, np.int64))
        object.__setattr__(self, 'rejected', MappingProxyType(dict(self.rejected)))

    @property
    def n_points(self) -> int:
        return int(self.points_xy_m.shape[0])

    @property
    def full_circle(self) -> bool:
        """True when the beams cover 360° (the first and last beams are neighbours)."""
        span = abs(self.angle_increment_rad) * self.n_beams
        return span >= 2.0 * np.pi - 1.5 * abs(self.angle_increment_rad)


def beam_times_ns(scan: LaserScanData) -> NDArray[np.int64]:
    """Absolute measurement time of every beam: ``stamp + i * time_increment`` [ns], (n_beams,)."""
    offsets = np.rint(np.arange(scan.n_beams) * (scan.time_increment_s * 1e9)).astype(np.int64)
    return scan.stamp_ns + offsets


def scan_problem(scan: LaserScanData, *, max_beams: int, min_angle_increment_rad: float) -> str:
    """Why a scan cannot be used at all ('' when it can): more beams than ``max_beams``, or an
    angle increment finer than ``min_angle_increment_rad`` (or not finite). Checked before any
    per-beam work, so that a broken driver's scan allocates nothing beyond the message."""
    if scan.n_beams > max_beams:
        return f'{scan.n_beams} beams, more than {max_beams}'
    increment = abs(scan.angle_increment_rad)
    if not increment >= min_angle_increment_rad or not np.isfinite(increment):
        return (f'angle_increment {scan.angle_increment_rad!r} rad, finer than '
                f'{min_angle_increment_rad} rad')
    return ''


def classify_ranges(scan: LaserScanData, config: ScanConfig = ScanConfig()) -> NDArray[np.int8]:
    """Per beam, -1 if valid, else the index of its reason in :data:`REJECTION_REASONS`."""
    r = scan.ranges_m
    lo = max(scan.range_min_m, config.min_range_m)
    hi = min(scan.range_max_m - config.range_max_margin_m, config.max_range_m)
    reason = np.full(r.shape, -1, dtype=np.int8)
    with np.errstate(invalid='ignore'):
        # Assigned in reverse order so that the first matching reason wins.
        reason[r > hi] = 4
        reason[r < lo] = 3
        reason[r == 0.0] = 2
        reason[np.isinf(r)] = 1
        reason[np.isnan(r)] = 0
    return reason


def preprocess(scan: LaserScanData, config: ScanConfig = ScanConfig()) -> PreparedScan:
    """Drop invalid readings (counting each reason) and convert the rest to points.

    Never raises on bad ranges: an all-invalid or empty scan gives a PreparedScan with no
    points and the counts saying why.
    """
    reason = classify_ranges(scan, config)
    counts = np.bincount(reason[reason >= 0], minlength=len(REJECTION_REASONS))
    valid = np.flatnonzero(reason < 0)
    angles = scan.angle_min_rad + valid * scan.angle_increment_rad
    ranges = scan.ranges_m[valid]
    points = np.column_stack([ranges * np.cos(angles), ranges * np.sin(angles)])
    offsets = np.rint(valid * (scan.time_increment_s * 1e9)).astype(np.int64)
    return PreparedScan(
        stamp_ns=int(scan.stamp_ns), points_xy_m=points, beam_index=valid, angle_rad=angles,
        time_offset_ns=offsets, n_beams=scan.n_beams, angle_min_rad=float(scan.angle_min_rad),
        angle_increment_rad=float(scan.angle_increment_rad),
        rejected={name: int(n) for name, n in zip(REJECTION_REASONS, counts)},
        frame_id=scan.frame_id)


def interpolate_poses(times_ns: ArrayLike, poses: ArrayLike, query_ns: ArrayLike) -> NDArray[np.float64]:
    """Poses (x, y, θ) at ``query_ns``, linear in x, y and in the unwrapped angle.

    ``times_ns`` (K,) must be strictly increasing and cover every query time; raises
    :class:`DeskewError` otherwise.
    """
    t = np.asarray(times_ns, dtype=np.int64)
    p = np.asarray(poses, dtype=float).reshape(-1, 3)
    q = np.asarray(query_ns, dtype=np.int64)
    if t.ndim != 1 or t.shape[0] != p.shape[0] or t.shape[0] < 2:
        raise DeskewError(f'need K >= 2 poses with K times, got {p.shape[0]} poses, {t.size} times')
    if np.any(np.diff(t) <= 0):
        raise DeskewError('pose times must be strictly increasing')
    if q.size and (q.min() < t[0] or q.max() > t[-1]):
        raise DeskewError(f'poses cover [{t[0]}, {t[-1]}] ns but the sweep needs '
                          f'[{q.min()}, {q.max()}] ns; wait for more odometry')
    # Interpolate in float seconds relative to the first pose: exact enough, no int64 overflow.
    ts = (t - t[0]) * 1e-9
    qs = (q - t[0]) * 1e-9
    theta = np.unwrap(p[:, 2])
    return np.stack([np.interp(qs, ts, p[:, 0]), np.interp(qs, ts, p[:, 1]),
                     np.interp(qs, ts, theta)], axis=-1)


def deskew(prepared: PreparedScan, sensor_times_ns: ArrayLike, sensor_poses: ArrayLike) -> PreparedScan:
    """Motion compensation: express every point in the sensor frame at the scan stamp.

    ``sensor_poses`` (K, 3) are poses of the *sensor* in any fixed frame F at the increasing
    times ``sensor_times_ns`` (K,) [ns, same clock as the stamp]; they must cover the stamp and
    the last point's time. A point measured at time t_i from the sensor pose ``P(t_i)`` is
    moved to ``(⊖P(stamp) ⊕ P(t_i)) · p_i``.
    """
    if prepared.deskewed:
        raise DeskewError('scan is already deskewed')
    query = np.concatenate([[prepared.stamp_ns], prepared.stamp_ns + prepared.time_offset_ns])
    poses = interpolate_poses(sensor_times_ns, sensor_poses, query)
    rel = se2.between(poses[0], poses[1:])  # (N, 3): pose at t_i in the frame at the stamp
    p = prepared.points_xy_m
    c, s = np.cos(rel[:, 2]), np.sin(rel[:, 2])
    moved = np.column_stack([c * p[:, 0] - s * p[:, 1] + rel[:, 0],
                             s * p[:, 0] + c * p[:, 1] + rel[:, 1]])
    return replace(prepared, points_xy_m=moved, deskewed=True)

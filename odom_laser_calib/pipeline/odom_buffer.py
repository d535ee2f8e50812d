"""Cumulative wheel angles over time, interpolated at scan times.

Both odometry sources end up here: JointState wheel positions directly, and nav_msgs/Odometry
poses through :class:`WheelAnglesFromPoses`, which inverts the robot's own (nominal) odometry
into wheel rotations. Between two messages the wheel speeds are taken as constant, so the
angles are interpolated linearly and each message interval is one exact-arc sub-step of a
motion sample. Times are message stamps in integer nanoseconds.
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odom_laser_calib.core.odometry import wheel_rotations_from_motion
from odom_laser_calib.errors import CalibrationError


class OdometryCoverageError(CalibrationError):
    """The buffer does not cover the requested time (not yet, or no longer)."""


class OdometryGapError(CalibrationError):
    """The requested interval spans a gap between odometry messages."""


@dataclass(frozen=True)
class AppendResult:
    """``accepted``, or the rejection ``reason``: 'duplicate_stamp' or 'time_backwards'."""

    accepted: bool
    reason: str = ''
    jump_back_s: float = 0.0


class WheelOdometryBuffer:
    """Time-ordered ``(stamp_ns, φ_L [rad], φ_R [rad])`` with gap bookkeeping."""

    def __init__(self, *, max_gap_s: float, buffer_s: float) -> None:
        self._max_gap_ns = int(max_gap_s * 1e9)
        self._horizon_ns = int(buffer_s * 1e9)
        self._t: list[int] = []
        self._phi: list[tuple[float, float]] = []

    def __len__(self) -> int:
        return len(self._t)

    @property
    def latest_ns(self) -> int | None:
        return self._t[-1] if self._t else None

    def clear(self) -> None:
        self._t.clear()
        self._phi.clear()

    def append(self, stamp_ns: int, left_rad: float, right_rad: float) -> AppendResult:
        """Add a reading; older data beyond the buffer length is dropped."""
        if self._t and stamp_ns <= self._t[-1]:
            if stamp_ns == self._t[-1]:
                return AppendResult(False, 'duplicate_stamp')
            return AppendResult(False, 'time_backwards', (self._t[-1] - stamp_ns) * 1e-9)
        self._t.append(int(stamp_ns))
        self._phi.append((float(left_rad), float(right_rad)))
        cut = bisect.bisect_left(self._t, stamp_ns - self._horizon_ns)
        if cut > 0:
            del self._t[:cut]
            del self._phi[:cut]
        return AppendResult(True)

    def covers(self, start_ns: int, end_ns: int) -> bool:
        return bool(self._t) and self._t[0] <= start_ns and end_ns <= self._t[-1]

    def at(self, stamp_ns: int) -> tuple[float, float]:
        """Wheel angles at ``stamp_ns``, interpolated; raises OdometryCoverageError/GapError."""
        return self._interval(stamp_ns, stamp_ns)[1][0]

    def path(self, start_ns: int, end_ns: int) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Times ``(K + 1,)`` [ns] and wheel angles ``(K + 1, 2)`` [rad] from ``start_ns`` to
        ``end_ns``: the messages in between, the ends interpolated. Raises OdometryGapError
        over a gap, OdometryCoverageError outside the buffer."""
        times, phis = self._interval(start_ns, end_ns)
        t = np.asarray(times, dtype=np.int64)
        phi = np.asarray(phis, dtype=float)
        keep = np.concatenate([[True], np.diff(t) > 0])
        return t[keep], phi[keep]

    def steps(self, start_ns: int, end_ns: int) -> NDArray[np.float64]:
        """Sub-steps ``(K, 3)`` ``[Δφ_L, Δφ_R, Δt]`` from ``start_ns`` to ``end_ns``, one per
        message interval (see :meth:`path`)."""
        return path_steps(*self.path(start_ns, end_ns))

    def _interval(self, start_ns: int, end_ns: int
                  ) -> tuple[list[int], list[tuple[float, float]]]:
        if not self.covers(start_ns, end_ns):
            have = f'[{self._t[0]}, {self._t[-1]}]' if self._t else 'nothing'
            raise OdometryCoverageError(f'odometry covers {have} ns, need [{start_ns}, {end_ns}]')
        i0 = max(bisect.bisect_right(self._t, start_ns) - 1, 0)
        i1 = min(bisect.bisect_left(self._t, end_ns), len(self._t) - 1)
        span = self._t[i0:i1 + 1]
        if len(span) > 1 and max(np.diff(span)) > self._max_gap_ns:
            raise OdometryGapError(
                f'odometry has a gap of {max(np.diff(span)) * 1e-9:.3f} s (more than '
                f'{self._max_gap_ns * 1e-9:.3f} s) between {start_ns} and {end_ns} ns')
        times = [start_ns] + span[1:-1] + [end_ns] if len(span) > 1 else [start_ns, end_ns]
        return times, [self._lerp(t) for t in times]

    def _lerp(self, stamp_ns: int) -> tuple[float, float]:
        i = bisect.bisect_left(self._t, stamp_ns)
        if self._t[i] == stamp_ns:
            return self._phi[i]
        t0, t1 = self._t[i - 1], self._t[i]
        w = (stamp_ns - t0) / (t1 - t0)
        (l0, r0), (l1, r1) = self._phi[i - 1], self._phi[i]
        return l0 + w * (l1 - l0), r0 + w * (r1 - r0)


def sub_path(times_ns: NDArray[np.int64], wheels_rad: NDArray[np.float64], start_ns: int,
             end_ns: int) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """The part ``[start_ns, end_ns]`` of a path (times ``(K,)`` increasing, wheel angles
    ``(K, 2)``), its ends interpolated, as :meth:`WheelOdometryBuffer.path` gives it. The
    path must cover the part (OdometryCoverageError otherwise)."""
    if not (times_ns[0] <= start_ns <= end_ns <= times_ns[-1]):
        raise OdometryCoverageError(f'the path covers [{times_ns[0]}, {times_ns[-1]}] ns, '
                                    f'need [{start_ns}, {end_ns}]')
    inside = (times_ns > start_ns) & (times_ns < end_ns)
    t = np.concatenate([[start_ns], times_ns[inside], [end_ns]]).astype(np.int64)
    rel = (t - times_ns[0]).astype(float)
    base = (times_ns - times_ns[0]).astype(float)
    phi = np.column_stack([np.interp(rel, base, wheels_rad[:, 0]),
                           np.interp(rel, base, wheels_rad[:, 1])])
    keep = np.concatenate([[True], np.diff(t) > 0])
    return t[keep], phi[keep]


def path_steps(times_ns: NDArray[np.int64], wheels_rad: NDArray[np.float64]
               ) -> NDArray[np.float64]:
    """``(K, 3)`` sub-steps ``[Δφ_L, Δφ_R, Δt [s]]`` between consecutive path points."""
    return np.column_stack([np.diff(wheels_rad[:, 0]), np.diff(wheels_rad[:, 1]),
                            np.diff(times_ns) * 1e-9])


class WheelAnglesFromPoses:
    """Cumulative wheel angles from a robot's odometry poses (x, y, yaw) in its odom frame.

    The robot integrated its encoders with ``nominal_wheel_radius_m`` and
    ``nominal_wheel_base_m``; each pose increment is inverted into the wheel rotations that
    produced it (an exact arc per message interval; reverse driving gives negative rotations).
    """

    def __init__(self, *, nominal_wheel_radius_m: float, nominal_wheel_base_m: float) -> None:
        self._radius_m = nominal_wheel_radius_m
        self._base_m = nominal_wheel_base_m
        self._last_pose: tuple[float, float, float] | None = None
        self._angles = (0.0, 0.0)

    def reset(self) -> None:
        self._last_pose = None
        self._angles = (0.0, 0.0)

    def update(self, pose: ArrayLike) -> tuple[float, float]:
        """Wheel angles after this pose (0, 0 at the first pose after a reset). Plain floats:
        this runs for every odometry message, where numpy's per-call cost would dominate."""
        x, y, th = (float(v) for v in pose)
        if self._last_pose is not None:
            x0, y0, th0 = self._last_pose
            c, s = math.cos(th0), math.sin(th0)
            dx, dy = x - x0, y - y0
            # The pose increment in the previous base frame (se2.between), then its arc.
            motion = (c * dx + s * dy, -s * dx + c * dy, math.remainder(th - th0, 2.0 * math.pi))
            left, right = wheel_rotations_from_motion(motion, radius_m=self._radius_m,
                                                      wheel_base_m=self._base_m)
            self._angles = (self._angles[0] + left, self._angles[1] + right)
        self._last_pose = (x, y, th)
        return self._angles

"""An odometry message on its way into the wheel-angle buffer: a nav_msgs/Odometry pose
inverted into the wheel rotations that the robot's own (nominal) odometry integrated
(:class:`WheelAnglesFromPoses`), and the steps no robot makes dropped
(:class:`OdometryJumpFilter`). Used by :class:`~odom_laser_calib.pipeline.frontend.Frontend`.
"""
from __future__ import annotations

import math

from numpy.typing import ArrayLike

from odom_laser_calib.core.odometry import wheel_rotations_from_motion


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

    @property
    def angles(self) -> tuple[float, float]:
        """The wheel angles after the last pose kept [rad]."""
        return self._angles

    def update(self, pose: ArrayLike) -> tuple[float, float]:
        """Wheel angles after this pose (0, 0 at the first pose after a reset), kept."""
        angles = self.angles_at(pose)
        self.keep(pose, angles)
        return angles

    def angles_at(self, pose: ArrayLike) -> tuple[float, float]:
        """Wheel angles after this pose, from the last one kept (nothing is kept). Plain
        floats: this runs for every odometry message, where numpy's per-call cost would
        dominate."""
        x, y, th = (float(v) for v in pose)
        if self._last_pose is None:
            return self._angles
        x0, y0, th0 = self._last_pose
        c, s = math.cos(th0), math.sin(th0)
        dx, dy = x - x0, y - y0
        # The pose increment in the previous base frame (se2.between), then its arc.
        motion = (c * dx + s * dy, -s * dx + c * dy, math.remainder(th - th0, 2.0 * math.pi))
        left, right = wheel_rotations_from_motion(motion, radius_m=self._radius_m,
                                                  wheel_base_m=self._base_m)
        return (self._angles[0] + left, self._angles[1] + right)

    def keep(self, pose: ArrayLike, angles: tuple[float, float]) -> None:
        """The next pose is turned into wheel angles from this one, at ``angles``."""
        x, y, th = (float(v) for v in pose)
        self._last_pose = (x, y, th)
        self._angles = (float(angles[0]), float(angles[1]))


#: Odometry steps are judged over at least this time [s]: stamps taken on receipt come in
#: bursts, where a message 0.1 ms after the last carries an ordinary step (the Intel log's
#: 1.2 cm); at 10 m/s a step must then exceed 1 m to be a jump.
JUMP_MIN_INTERVAL_S = 0.1


class OdometryJumpFilter:
    """Odometry steps no robot makes: a wheel that would have travelled faster than
    ``max_wheel_speed_mps`` since the last message kept (wheel angle × the nominal
    ``wheel_radius_m``, over at least :data:`JUMP_MIN_INTERVAL_S`). Such a message is a
    glitch of its publisher (a pose 100 m off, an encoder count that wraps): :meth:`check`
    says 'jump', the message is dropped and the next one is judged against the last kept
    one, so that the glitch reaches no interval. ``restart_messages`` such messages in a
    row are the odometry starting again elsewhere (a driver restart, an odom frame reset):
    'restart', and the caller begins anew at that message."""

    def __init__(self, *, max_wheel_speed_mps: float, wheel_radius_m: float,
                 restart_messages: int) -> None:
        self._max_speed_mps = max_wheel_speed_mps
        self._radius_m = wheel_radius_m
        self.restart_messages = restart_messages
        self._last: tuple[int, tuple[float, float]] | None = None
        self._run = 0
        #: The wheel speed [m/s] the last message checked implied.
        self.last_speed_mps = 0.0

    def check(self, stamp_ns: int, wheels_rad: tuple[float, float]) -> str:
        """'' (keep the message), 'jump' or 'restart' (see the class)."""
        if self._last is not None:
            last_ns, (left0, right0) = self._last
            dt_s = max((stamp_ns - last_ns) * 1e-9, JUMP_MIN_INTERVAL_S)
            travel_m = max(abs(wheels_rad[0] - left0), abs(wheels_rad[1] - right0)) * \
                self._radius_m
            self.last_speed_mps = travel_m / dt_s
            if not self.last_speed_mps <= self._max_speed_mps:  # NaN too
                self._run += 1
                if self._run < self.restart_messages:
                    return 'jump'
                self.restart_at(stamp_ns, wheels_rad)
                return 'restart'
        self.restart_at(stamp_ns, wheels_rad)
        return ''

    def restart_at(self, stamp_ns: int, wheels_rad: tuple[float, float]) -> None:
        """The next message is judged against these wheel angles."""
        self._last = (int(stamp_ns), (float(wheels_rad[0]), float(wheels_rad[1])))
        self._run = 0

    def reset(self) -> None:
        self._last, self._run = None, 0

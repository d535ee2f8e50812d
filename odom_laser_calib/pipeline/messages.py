"""Input message fields → core types, by duck typing: works on rclpy messages (the node) and
on rosbags' deserialised ones (``bag``) alike, and imports no message package."""
from __future__ import annotations

import array
import math
from typing import Any

import numpy as np

from odom_laser_calib.errors import CalibrationError
from odom_laser_calib.matching.scan import LaserScanData


class MessageError(CalibrationError):
    """A message cannot be used; the text says why."""


def stamp_to_ns(stamp: Any) -> int:
    """A builtin_interfaces/Time as integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def laser_scan_to_data(msg: Any) -> LaserScanData:
    """A sensor_msgs/LaserScan as :class:`LaserScanData`."""
    return LaserScanData(
        stamp_ns=stamp_to_ns(msg.header.stamp), angle_min_rad=float(msg.angle_min),
        angle_increment_rad=float(msg.angle_increment),
        time_increment_s=float(msg.time_increment), scan_time_s=float(msg.scan_time),
        range_min_m=float(msg.range_min), range_max_m=float(msg.range_max),
        ranges_m=_float_array(msg.ranges), frame_id=str(msg.header.frame_id))


def _float_array(values: Any) -> np.ndarray:
    """rclpy's float32[] fields are array.array('f'): read through the buffer (fast), not
    element by element; rosbags' are numpy arrays already."""
    if isinstance(values, array.array) and values.typecode == 'f':
        return np.frombuffer(values, dtype=np.float32).astype(np.float64)
    return np.asarray(values, dtype=np.float64)


def odometry_pose(msg: Any, *, quaternion_norm_tolerance: float = 0.01
                  ) -> tuple[int, tuple[float, float, float]]:
    """``(stamp_ns, (x [m], y [m], yaw [rad]))`` of a nav_msgs/Odometry's base pose. Raises
    MessageError for non-finite values and for an orientation whose quaternion norm is not
    1 within ``quaternion_norm_tolerance`` (its yaw would be wrong or undefined)."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    values = (p.x, p.y, q.x, q.y, q.z, q.w)
    if not all(math.isfinite(v) for v in values):
        raise MessageError('Odometry pose has a non-finite value')
    norm = math.sqrt(q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w)
    if abs(norm - 1.0) > quaternion_norm_tolerance:
        raise MessageError(f'Odometry orientation quaternion has norm {norm:.4g}, not 1: the '
                           'publisher does not normalise it (or leaves it unset)')
    return stamp_to_ns(msg.header.stamp), (float(p.x), float(p.y),
                                           yaw_from_quaternion(q.x, q.y, q.z, q.w))


def joint_state_wheels(msg: Any, left: str, right: str) -> tuple[int, float, float]:
    """``(stamp_ns, φ_L [rad], φ_R [rad])`` from a sensor_msgs/JointState's named wheels."""
    names = list(msg.name)
    try:
        i, j = names.index(left), names.index(right)
    except ValueError as exc:
        raise MessageError(f'JointState lacks {left!r} or {right!r}; it names {names} (set '
                           'odometry.left_wheel_joint and odometry.right_wheel_joint)') from exc
    if len(msg.position) <= max(i, j):
        raise MessageError('JointState has fewer positions than names')
    phi_l, phi_r = float(msg.position[i]), float(msg.position[j])
    if not (math.isfinite(phi_l) and math.isfinite(phi_r)):
        raise MessageError('JointState wheel position is not finite')
    return stamp_to_ns(msg.header.stamp), phi_l, phi_r

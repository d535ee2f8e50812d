"""ROS messages ↔ core types. The only module besides ``node`` that imports message types."""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState, LaserScan
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from .errors import CalibrationError
from .estimator import CalibrationResult
from .likelihood import PARAM_NAMES
from .report import DISPLAY
from .scan import LaserScanData


class MessageError(CalibrationError):
    """A message cannot be used; the text says why."""


def stamp_to_ns(stamp: Time) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(stamp_ns: int) -> Time:
    return Time(sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000))


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def laser_scan_to_data(msg: LaserScan) -> LaserScanData:
    return LaserScanData(
        stamp_ns=stamp_to_ns(msg.header.stamp), angle_min_rad=float(msg.angle_min),
        angle_increment_rad=float(msg.angle_increment),
        time_increment_s=float(msg.time_increment), scan_time_s=float(msg.scan_time),
        range_min_m=float(msg.range_min), range_max_m=float(msg.range_max),
        ranges_m=np.asarray(msg.ranges, dtype=np.float64), frame_id=msg.header.frame_id)


def odometry_pose(msg: Odometry) -> tuple[int, tuple[float, float, float]]:
    """``(stamp_ns, (x [m], y [m], yaw [rad]))`` of the base in the odometry frame."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    values = (p.x, p.y, q.x, q.y, q.z, q.w)
    if not all(math.isfinite(v) for v in values):
        raise MessageError('Odometry pose has a non-finite value')
    return stamp_to_ns(msg.header.stamp), (float(p.x), float(p.y),
                                           yaw_from_quaternion(q.x, q.y, q.z, q.w))


def joint_state_wheels(msg: JointState, left: str, right: str) -> tuple[int, float, float]:
    """``(stamp_ns, φ_L [rad], φ_R [rad])`` from the named wheel joints' positions."""
    try:
        i, j = msg.name.index(left), msg.name.index(right)
    except ValueError as exc:
        raise MessageError(f'JointState lacks {left!r} or {right!r} (has {list(msg.name)})') \
            from exc
    if len(msg.position) <= max(i, j):
        raise MessageError('JointState has fewer positions than names')
    phi_l, phi_r = float(msg.position[i]), float(msg.position[j])
    if not (math.isfinite(phi_l) and math.isfinite(phi_r)):
        raise MessageError('JointState wheel position is not finite')
    return stamp_to_ns(msg.header.stamp), phi_l, phi_r


def calibration_array(result: CalibrationResult) -> Float64MultiArray:
    """7×6 row-major: row 0 the estimate (m, rad), rows 1–6 its covariance."""
    data = np.vstack([result.estimate.params, result.estimate.covariance])
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label='rows', size=7, stride=42),
                      MultiArrayDimension(label='r_L,r_R,b,l_x,l_y,l_theta', size=6, stride=6)]
    msg.layout.data_offset = 0
    msg.data = [float(v) for v in data.ravel()]
    return msg


def laser_pose_message(result: CalibrationResult, *, frame_id: str,
                       stamp_ns: int) -> PoseWithCovarianceStamped:
    """The laser pose in ``frame_id``; covariance filled for x, y and yaw (indices 0, 1, 5)."""
    x, y, yaw = (float(v) for v in result.estimate.params[3:6])
    msg = PoseWithCovarianceStamped()
    msg.header.frame_id = frame_id
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    cov = np.zeros((6, 6))
    block = result.estimate.covariance[3:6, 3:6]
    for a, i in enumerate((0, 1, 5)):
        for b, j in enumerate((0, 1, 5)):
            cov[i, j] = block[a, b]
    msg.pose.covariance = [float(v) for v in cov.ravel()]
    return msg


def diagnostics_message(*, name: str, stamp: Time, state: str, level: bytes, summary: str,
                        values: Sequence[tuple[str, str]]) -> DiagnosticArray:
    """One DiagnosticStatus; ``level`` is DiagnosticStatus.OK, WARN or ERROR."""
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    status = DiagnosticStatus(level=level, name=name, message=summary,
                              hardware_id='odom_laser_calib')
    status.values = [KeyValue(key='state', value=state)] + \
        [KeyValue(key=k, value=v) for k, v in values]
    msg.status = [status]
    return msg


def estimate_values(result: CalibrationResult) -> list[tuple[str, str]]:
    """``(name, 'value ± 1σ unit')`` for the six parameters, in display units."""
    out = []
    for name, v, s in zip(PARAM_NAMES, result.estimate.params, result.estimate.std):
        label, unit, k = DISPLAY[name]
        out.append((name, f'{v * k:.3f} ± {s * k:.3f} {unit}'))
    return out

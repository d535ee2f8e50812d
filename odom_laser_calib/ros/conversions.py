"""Core types → ROS messages (the node's outputs). Inputs are read by :mod:`messages`."""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseWithCovarianceStamped
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from odom_laser_calib.core.estimator import CalibrationResult, Estimate
from odom_laser_calib.session.status import ERROR, OK, WARN, CalibrationStatus
from odom_laser_calib.ros.visuals import quaternion


def ns_to_stamp(stamp_ns: int) -> Time:
    return Time(sec=int(stamp_ns // 1_000_000_000), nanosec=int(stamp_ns % 1_000_000_000))


def calibration_array(result: CalibrationResult | None) -> Float64MultiArray:
    """7×6 row-major: row 0 the estimate (m, rad), rows 1–6 its covariance; all NaN for
    None (no estimate: after ~/reset)."""
    data = np.full((7, 6), np.nan) if result is None else \
        np.vstack([result.estimate.params, result.estimate.covariance])
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label='rows', size=7, stride=42),
                      MultiArrayDimension(label='r_L,r_R,b,l_x,l_y,l_theta', size=6, stride=6)]
    msg.layout.data_offset = 0
    msg.data = [float(v) for v in data.ravel()]
    return msg


def laser_pose_message(estimate: Estimate | None, *, frame_id: str, stamp_ns: int,
                       upside_down: bool = False) -> PoseWithCovarianceStamped:
    """The laser pose of ``estimate`` (a result's, or one laser's of a joint estimate) in
    ``frame_id`` (with roll π when mounted upside down); covariance filled for x, y and yaw
    (indices 0, 1, 5). For None (no estimate: after ~/reset) every number is NaN."""
    msg = PoseWithCovarianceStamped()
    msg.header.frame_id = frame_id
    msg.header.stamp = ns_to_stamp(stamp_ns)
    if estimate is None:
        p, o = msg.pose.pose.position, msg.pose.pose.orientation
        p.x = p.y = p.z = o.x = o.y = o.z = o.w = math.nan
        msg.pose.covariance = [math.nan] * 36
        return msg
    x, y, yaw = (float(v) for v in estimate.params[3:6])
    msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
    o = msg.pose.pose.orientation
    o.x, o.y, o.z, o.w = quaternion(yaw, math.pi if upside_down else 0.0)
    cov = np.zeros((6, 6))
    block = estimate.covariance[3:6, 3:6]
    for a, i in enumerate((0, 1, 5)):
        for b, j in enumerate((0, 1, 5)):
            cov[i, j] = block[a, b]
    msg.pose.covariance = [float(v) for v in cov.ravel()]
    return msg


#: Diagnostic levels of :mod:`odom_laser_calib.session.status`.
LEVELS = {OK: DiagnosticStatus.OK, WARN: DiagnosticStatus.WARN, ERROR: DiagnosticStatus.ERROR}


def diagnostics_message(*, stamp: Time, hardware_id: str,
                        reports: Sequence[tuple[str, CalibrationStatus]]) -> DiagnosticArray:
    """One DiagnosticStatus per (name, report) of ``reports``: the report's level, summary,
    state and values."""
    msg = DiagnosticArray()
    msg.header.stamp = stamp
    for name, report in reports:
        status = DiagnosticStatus(level=LEVELS[report.level], name=name,
                                  message=report.summary, hardware_id=hardware_id)
        status.values = [KeyValue(key='state', value=report.state)] + \
            [KeyValue(key=k, value=v) for k, v in report.values]
        msg.status.append(status)
    return msg

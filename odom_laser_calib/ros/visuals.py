"""Messages for seeing the calibration in RViz: the laser's paths, the scan drawn at the
calibrated laser pose, and the optional static transform to ``<laser_frame>_calibrated``."""
from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped, TransformStamped
from nav_msgs.msg import Path
from numpy.typing import NDArray
from sensor_msgs.msg import PointCloud2, PointField

from odom_laser_calib.matching.scan import LaserScanData


def quaternion(yaw_rad: float, roll_rad: float = 0.0) -> tuple[float, float, float, float]:
    """``(x, y, z, w)`` of R = Rz(yaw) · Rx(roll), the static_transform_publisher order."""
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    return (cy * sr, sy * sr, sy * cr, cy * cr)


def path_message(poses: NDArray[np.float64], *, frame_id: str, stamp: Time) -> Path:
    """nav_msgs/Path of ``(N, 3)`` planar poses (x [m], y [m], θ [rad]) in ``frame_id``."""
    msg = Path()
    msg.header.frame_id, msg.header.stamp = frame_id, stamp
    out = []
    for x, y, theta in np.asarray(poses, dtype=float):
        p = PoseStamped()
        p.header = msg.header
        p.pose.position.x, p.pose.position.y = float(x), float(y)
        p.pose.orientation.z, p.pose.orientation.w = math.sin(theta / 2), math.cos(theta / 2)
        out.append(p)
    msg.poses = out
    return msg


def scan_points_m(scan: LaserScanData) -> NDArray[np.float64]:
    """``(N, 2)`` the scan's valid readings (finite, within the sensor's range limits) as
    points in the (upright) laser frame [m]; no deskew, for display."""
    r = np.asarray(scan.ranges_m, dtype=float)
    angle = scan.angle_min_rad + scan.angle_increment_rad * np.arange(r.size)
    ok = np.isfinite(r) & (r > 0.0) & (r >= scan.range_min_m) & (r <= scan.range_max_m)
    return np.column_stack([r[ok] * np.cos(angle[ok]), r[ok] * np.sin(angle[ok])])


def cloud_message(points_xy_m: NDArray[np.float64], *, frame_id: str,
                  stamp: Time) -> PointCloud2:
    """sensor_msgs/PointCloud2 (x, y, z float32; z = 0) of ``(N, 2)`` points in ``frame_id``."""
    xyz = np.zeros((points_xy_m.shape[0], 3), dtype=np.float32)
    xyz[:, :2] = points_xy_m
    msg = PointCloud2()
    msg.header.frame_id, msg.header.stamp = frame_id, stamp
    msg.height, msg.width = 1, int(xyz.shape[0])
    msg.fields = [PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1)
                  for i, n in enumerate('xyz')]
    msg.is_bigendian, msg.point_step, msg.row_step = False, 12, 12 * int(xyz.shape[0])
    msg.is_dense = True
    msg.data = xyz.tobytes()
    return msg


def laser_transform(params: NDArray[np.float64], *, parent: str, child: str, stamp: Time,
                    upside_down: bool) -> TransformStamped:
    """geometry_msgs/TransformStamped parent → child of the estimated laser pose (z = 0: not
    observable from planar motion), with roll π for a laser mounted upside down."""
    msg = TransformStamped()
    msg.header.frame_id, msg.header.stamp, msg.child_frame_id = parent, stamp, child
    msg.transform.translation.x = float(params[3])
    msg.transform.translation.y = float(params[4])
    q = quaternion(float(params[5]), math.pi if upside_down else 0.0)
    r = msg.transform.rotation
    r.x, r.y, r.z, r.w = q
    return msg


def tf_static_publisher(node, qos):
    """``(TFMessage, a /tf_static publisher)``; ValueError (a parameter that cannot be
    honoured) naming the package when tf2_msgs is missing."""
    try:
        from tf2_msgs.msg import TFMessage
    except ImportError as exc:
        raise ValueError('tf.publish_calibrated needs the tf2_msgs package (apt install '
                          'ros-jazzy-tf2-msgs, part of every ROS 2 desktop install)') from exc
    return TFMessage, node.create_publisher(TFMessage, '/tf_static', qos)

"""What the calibration node publishes of an estimate: ``~/calibration``, ``~/laser_pose``
(and ``~/laser_pose/<frame>`` of each laser with several), the calibrated /tf_static (every
laser's), the ``calibration.*`` result parameters, the paths and the scan at
the estimated pose. Called by the output timer and after a save, from either thread: one
short lock keeps a publication whole."""
from __future__ import annotations

import math
import re
import threading
import time
from typing import Any, Callable, Mapping

import numpy as np
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Path
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import LaserScan, PointCloud2
from std_msgs.msg import Float64MultiArray

from odom_laser_calib.core import se2
from odom_laser_calib.core.estimator import CalibrationResult, Estimate
from odom_laser_calib.core.samples import MotionSample, MotionSamples
from odom_laser_calib.parameters import RESULT_PARAMETERS
from odom_laser_calib.pipeline.calibrator import mirrored_scan
from odom_laser_calib.pipeline.messages import laser_scan_to_data
from odom_laser_calib.ros.conversions import calibration_array, laser_pose_message, ns_to_stamp
from odom_laser_calib.ros.node_parameters import result_default
from odom_laser_calib.ros.visuals import (
    cloud_message,
    laser_transform,
    path_message,
    scan_points_m,
    tf_static_publisher,
)
from odom_laser_calib.session.paths import AFTER, BEFORE, LASER, laser_paths

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
PATH_TOPICS = {LASER: '~/paths/laser', BEFORE: '~/paths/odometry_before',
               AFTER: '~/paths/odometry_after'}
#: The paths are published again at most this often [s] (wall clock) ...
PATHS_PERIOD_S = 2.0
#: ... with at most this many poses each (evenly thinned, the last one kept).
PATH_MAX_POSES = 5000


def topic_token(frame: str) -> str:
    """A frame id as a relative topic name: characters a name cannot have become '_', empty
    tokens are dropped, a token starting with a digit gets a leading '_'."""
    tokens = [re.sub(r'\W', '_', t, flags=re.ASCII) for t in frame.split('/') if t]
    return '/'.join(f'_{t}' if t[0].isdigit() else t for t in tokens) or '_'


class ResultPublisher:
    """The estimate's topics and parameters on ``node``. ``set_results`` updates the
    result parameters (:meth:`NodeParameters.set_results`); ``laser_frame`` names the laser
    frame the calibrated transform is of."""

    def __init__(self, node: Node, configs: Mapping[str, Any], *,
                 set_results: Callable[[list[Parameter]], None],
                 laser_frame: Callable[[], str]) -> None:
        self._node, self._odom_cfg, self._cfg = node, configs['odometry'], configs['node']
        self._initial, self._upside_down = configs['initial'], configs['scan'].upside_down
        self._set_results, self._laser_frame = set_results, laser_frame
        self._lock = threading.Lock()
        self.generation = 0  # how many clear() calls so far
        self._tf = tf_static_publisher(node, LATCHED) if configs['tf'].publish_calibrated \
            else None
        self._calibration_pub = node.create_publisher(Float64MultiArray, '~/calibration',
                                                      LATCHED)
        self._pose_pub = node.create_publisher(PoseWithCovarianceStamped, '~/laser_pose',
                                               LATCHED)
        #: ``~/laser_pose/<frame>`` of each laser, with several (by frame).
        self._frame_pose_pubs: dict[str, Any] = {}
        self._path_pubs = {k: node.create_publisher(Path, topic, LATCHED)
                           for k, topic in PATH_TOPICS.items()}
        self._cloud_pub = node.create_publisher(PointCloud2, '~/scan_calibrated', 10)
        self._paths_key: tuple[int, int, int] | None = None
        self._paths_published_s = -math.inf
        #: The scan and the estimate of the last cloud published (the same again is not).
        self._cloud_of: tuple[LaserScan, CalibrationResult] | None = None

    def publish(self, result: CalibrationResult, stamp_ns: int, *,
                generation: int | None = None) -> None:
        """An estimate on the latched topics, /tf_static and the result parameters; not if
        a :meth:`clear` came since ``generation`` (the :attr:`generation` read before the
        estimate was: a reset in another thread must not be undone by an old estimate)."""
        base = self._cfg.base_frame
        lasers = self._lasers(result)
        with self._lock:
            if generation is not None and generation != self.generation:
                return
            self._calibration_pub.publish(calibration_array(result))
            self._pose_pub.publish(laser_pose_message(result.estimate, frame_id=base,
                                                      stamp_ns=stamp_ns,
                                                      upside_down=lasers[0][2]))
            if result.joint is not None:
                for frame, estimate, upside_down in lasers:
                    self._frame_pose_pub(frame).publish(laser_pose_message(
                        estimate, frame_id=base, stamp_ns=stamp_ns, upside_down=upside_down))
            if self._tf is not None:
                tf_type, pub = self._tf
                stamp = self._node.get_clock().now().to_msg()
                pub.publish(tf_type(transforms=[laser_transform(
                    estimate.params, parent=base, child=f'{frame}_calibrated', stamp=stamp,
                    upside_down=upside_down) for frame, estimate, upside_down in lasers]))
            p = result.estimate.params
            params = [Parameter(name, value=float(v)) for (name, _), v in
                      zip(RESULT_PARAMETERS[:6], p)]
            params.append(Parameter('calibration.covariance',
                                    value=[float(v) for v in result.estimate.covariance.ravel()]))
            params.append(Parameter('calibration.samples', value=int(result.n_inliers)))
            offset = result.time_offset
            if offset is not None:
                params.append(Parameter('calibration.time_offset', value=float(offset.value_s)))
                params.append(Parameter('calibration.time_offset_std',
                                        value=float(offset.std_s)))
            self._set_results(params)

    def _lasers(self, result: CalibrationResult) -> list[tuple[str, Estimate, bool]]:
        """(frame, estimate, upside down) of each laser the estimate has, the result's own
        first: with several, those in the joint estimate (``scan.upside_down``,
        ``scan.upside_down_lasers``)."""
        joint = result.joint
        if joint is None:
            return [(self._laser_frame(), result.estimate, self._upside_down)]
        return [(f, joint.laser_estimate(f), joint.outcome(f).upside_down) for f in joint.used]

    def _frame_pose_pub(self, frame: str) -> Any:
        """``~/laser_pose/<frame>`` (made when first needed; the frame as a topic name)."""
        pub = self._frame_pose_pubs.get(frame)
        if pub is None:
            pub = self._frame_pose_pubs[frame] = self._node.create_publisher(
                PoseWithCovarianceStamped, f'~/laser_pose/{topic_token(frame)}', LATCHED)
        return pub

    def clear(self, paths_frame: str) -> None:
        """After ~/reset: NaN on the latched topics (late subscribers must not get the old
        estimate), empty paths, the result parameters at their defaults, and a new
        /tf_static publisher: the old one's transient-local history (the old transform)
        goes with it, so that a late subscriber gets nothing until the next estimate."""
        node = self._node
        with self._lock:
            self.generation += 1
            if self._tf is not None:
                old, self._tf = self._tf[1], tf_static_publisher(node, LATCHED)
                node.destroy_publisher(old)
            self._calibration_pub.publish(calibration_array(None))
            nan_pose = laser_pose_message(None, frame_id=self._cfg.base_frame,
                                          stamp_ns=node.get_clock().now().nanoseconds)
            for pub in (self._pose_pub, *self._frame_pose_pubs.values()):
                pub.publish(nan_pose)
            stamp = node.get_clock().now().to_msg()
            for pub in self._path_pubs.values():
                pub.publish(path_message(np.zeros((0, 3)), frame_id=paths_frame, stamp=stamp))
            self._set_results([Parameter(name, value=result_default(name))
                               for name, _ in RESULT_PARAMETERS])
            self._paths_key, self._paths_published_s = None, -math.inf

    def paths_wanted(self, key: tuple[int, int, int]) -> bool:
        """Whether the paths of ``key`` (epoch, samples, estimate sequence) are due: they
        changed, the period passed, and someone subscribes."""
        return key[1] >= 1 and key != self._paths_key and \
            time.monotonic() - self._paths_published_s >= PATHS_PERIOD_S and \
            any(pub.get_subscription_count() for pub in self._path_pubs.values())

    def publish_paths(self, key: tuple[int, int, int], samples: list[MotionSample],
                      result: CalibrationResult | None, *, frame: str,
                      anchor: tuple[float, float, float] | None) -> None:
        """The three paths of ``samples`` (those of ``result`` when there is one); with
        several lasers, of one laser's samples: the result's, else the first with samples."""
        if samples and samples[0].laser:
            joint = None if result is None else result.joint
            laser = samples[0].laser if joint is None else joint.used[0]
            samples = [s for s in samples if s.laser == laser]
        if result is not None:
            if len(samples) < result.n_samples:
                return  # the copy of the samples is behind the estimate: next time
            samples = samples[:result.n_samples]
        if not samples:
            return
        self._paths_key, self._paths_published_s = key, time.monotonic()
        odo, guess = self._odom_cfg, self._initial
        before = (odo.nominal_wheel_radius_m, odo.nominal_wheel_radius_m,
                  odo.nominal_wheel_base_m, guess.laser_x_m, guess.laser_y_m,
                  guess.laser_yaw_rad)
        paths = laser_paths(MotionSamples.pack(samples, validate=False), before_params=before,
                            after_params=None if result is None else result.estimate.params,
                            inlier_mask=None if result is None else result.inlier_mask,
                            anchor_pose=anchor or (0.0, 0.0, 0.0))
        stamp = self._node.get_clock().now().to_msg()
        for name, poses in paths.items():
            if poses.shape[0] > PATH_MAX_POSES:
                keep = np.unique(np.append(np.linspace(0, poses.shape[0] - 1, PATH_MAX_POSES,
                                                       dtype=int), poses.shape[0] - 1))
                poses = poses[keep]
            self._path_pubs[name].publish(path_message(poses, frame_id=frame, stamp=stamp))

    def publish_cloud(self, result: CalibrationResult | None, scan: LaserScan | None) -> None:
        """The latest scan as points in base_frame at the estimated laser pose (only while
        someone subscribes), beside the scan RViz draws at the robot description's pose;
        again when a new scan or a new estimate (e.g. ~/save's) moves them."""
        last = self._cloud_of
        if result is None or scan is None or last is not None and last[0] is scan and \
                last[1] is result or self._cloud_pub.get_subscription_count() == 0:
            return
        pose = result.estimate.params[3:6]
        if result.joint is not None:  # the first scan topic's laser, if in the estimate
            frame = result.joint.lasers[0].frame
            if frame not in result.joint.used:
                return
            pose = result.joint.laser_estimate(frame).params[3:6]
        self._cloud_of = (scan, result)
        data = laser_scan_to_data(scan)
        if self._upside_down:
            data = mirrored_scan(data)
        points = se2.transform_points(pose, scan_points_m(data))
        self._cloud_pub.publish(cloud_message(points, frame_id=self._cfg.base_frame,
                                              stamp=ns_to_stamp(data.stamp_ns)))

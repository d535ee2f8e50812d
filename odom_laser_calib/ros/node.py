"""The ROS 2 calibration node: live calibration during teleop; freeze and save by service.

Subscriptions take the serialised bytes (read by :mod:`odom_laser_calib.ros.cdr`) and hand
them over to the :class:`~odom_laser_calib.pipeline.Frontend`
(keyframe selection, cheap); keyframes go through a bounded queue to the
:class:`~odom_laser_calib.worker.CalibrationWorker` thread (PL-ICP, estimator). A timer (wall
clock) publishes ``~/calibration``, ``~/laser_pose``, ``~/paths/*``, ``~/scan_calibrated``,
``/diagnostics`` and the read-only ``calibration.*`` parameters, watches the inputs and the
convergence; services ``~/save``, ``~/freeze`` and ``~/reset`` control it. All timing of the
calibration comes from message stamps.
"""
from __future__ import annotations

import dataclasses
import math
import os
import sys
import threading
import time
import traceback
from typing import Any, Callable

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry, Path
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import JointState, LaserScan, PointCloud2
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool, Trigger

from odom_laser_calib.config import ConvergenceConfig
from odom_laser_calib.core import se2
from odom_laser_calib.core.convergence import Convergence, assess_convergence
from odom_laser_calib.core.estimator import CalibrationResult
from odom_laser_calib.core.mounting import rotation_signs, upside_down_advice
from odom_laser_calib.core.samples import MotionSamples
from odom_laser_calib.errors import CalibrationError
from odom_laser_calib.io.diagnostics import calibration_status
from odom_laser_calib.io.input_watch import BEST_EFFORT, RELIABLE, describe_stream, stream_problem
from odom_laser_calib.io.outputs import check_output_directory, save_outputs
from odom_laser_calib.io.paths import AFTER, BEFORE, LASER, PoseHistory, laser_paths
from odom_laser_calib.parameters import (
    NODE_NAME,
    PARAMETERS,
    RESULT_PARAMETERS,
    STANDARD_PARAMETERS,
    ParamSpec,
    build_configs,
    unknown_parameters_message,
)
from odom_laser_calib.pipeline.calibrator import Calibrator, mirrored_scan
from odom_laser_calib.pipeline.losses import explain_losses
from odom_laser_calib.pipeline.messages import laser_scan_to_data
from odom_laser_calib.pipeline.worker import WorkerStatus
from odom_laser_calib.ros.cdr import CdrError, read_message
from odom_laser_calib.ros.conversions import (
    calibration_array,
    diagnostics_message,
    laser_pose_message,
    ns_to_stamp,
)
from odom_laser_calib.ros.inputs import stream_facts
from odom_laser_calib.ros.usage import calibration_usage
from odom_laser_calib.ros.util import descriptor, node_output_directory, run_node
from odom_laser_calib.ros.visuals import (
    cloud_message,
    laser_transform,
    path_message,
    scan_points_m,
    tf_static_publisher,
)

#: Parameters that may change while running, read at the time they are used: the output
#: ones by ~/save, convergence.* at every check of the estimate (each PUBLISH_PERIOD_S).
MUTABLE_PARAMETERS = frozenset({'output.directory', 'output.save_implausible'} |
                               {p.name for p in PARAMETERS if p.section == 'convergence'})
#: The result parameters, by name: declared writable so that the node updates them through
#: the public set_parameters; a set from outside is refused (:meth:`_on_set_parameters`).
RESULT_NAMES = tuple(name for name, _ in RESULT_PARAMETERS)
RESULT_CONSTRAINTS = ('read-only: a result the node sets with every estimate (NaN, or 0 '
                      'samples, before the first one and after ~/reset); a set from outside '
                      'is refused')
#: A value longer than this is shortened in messages [characters].
SHOWN_VALUE_CHARS = 120
#: How long ~/save waits for the ICP queue to drain [s].
SAVE_DRAIN_TIMEOUT_S = 30.0
#: Output timer period [s] (wall clock): new estimates are published this often at most.
PUBLISH_PERIOD_S = 0.5
#: Repeated warnings are logged at most this often [s].
LOG_THROTTLE_S = 5.0
#: Odometry messages the subscription buffers while the node is busy (10 s at 100 Hz).
ODOMETRY_QUEUE_DEPTH = 1000
#: Sensor-data QoS (best effort, so best-effort drivers are received) with room for a few
#: seconds of scans at 40 Hz while the node is busy; the default depth 5 loses scans then.
SCAN_QOS = QoSProfile(depth=100, reliability=qos_profile_sensor_data.reliability,
                      durability=qos_profile_sensor_data.durability,
                      history=qos_profile_sensor_data.history)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: The upside-down check looks at the first this many samples.
MOUNTING_CHECK_SAMPLES = 200
PATH_TOPICS = {LASER: '~/paths/laser', BEFORE: '~/paths/odometry_before',
               AFTER: '~/paths/odometry_after'}
#: The paths are published again at most this often [s] (wall clock) ...
PATHS_PERIOD_S = 2.0
#: ... with at most this many poses each (evenly thinned, the last one kept).
PATH_MAX_POSES = 5000
#: Frame of the paths with joint states, when paths.frame is '' (REP 105).
DEFAULT_ODOMETRY_FRAME = 'odom'


def _descriptor(spec: ParamSpec) -> ParameterDescriptor:
    unit = f' [{spec.unit}]' if spec.unit else ''
    choices = f" (one of {', '.join(spec.choices)})" if spec.choices else ''
    return descriptor(spec.name, spec.description + unit + choices, default=spec.default,
                      lo=spec.min_value, hi=spec.max_value,
                      read_only=spec.name not in MUTABLE_PARAMETERS)


def _result_descriptor(name: str, description: str) -> ParameterDescriptor:
    return ParameterDescriptor(name=name, description=f'{description} (read-only result, set '
                               'by the node)', additional_constraints=RESULT_CONSTRAINTS)


def _shown(value: str) -> str:
    """``repr(value)``, its middle cut out when it is long."""
    if len(value) <= SHOWN_VALUE_CHARS:
        return repr(value)
    half = SHOWN_VALUE_CHARS // 2
    return f'{value[:half]!r}…{value[-half:]!r} ({len(value)} characters)'


def _result_default(name: str) -> Any:
    """A result parameter's value before the first estimate."""
    return 0 if name.endswith('samples') else \
        [0.0] * 36 if name.endswith('covariance') else math.nan


class CalibrationNode(Node):
    """``odom_laser_calib``: see the module docstring and the README for the interface."""

    def __init__(self, **kwargs: Any) -> None:
        kwargs['automatically_declare_parameters_from_overrides'] = True  # see _given_names
        super().__init__(NODE_NAME, **kwargs)
        given = self._given_names()
        values = {s.name: self.declare_parameter(s.name, s.default, _descriptor(s)).value
                  for s in PARAMETERS}
        self._check_choices(values)
        # Results are never inputs: a params file of `ros2 param dump` must not show an old
        # estimate as if it were this run's.
        given_results = [n for n in RESULT_NAMES if n in given]
        for name, description in RESULT_PARAMETERS:
            self.declare_parameter(name, _result_default(name),
                                   _result_descriptor(name, description), ignore_override=True)
        self._own_update = threading.local()  # .active: this thread sets the results
        self._check_unknown_names(given)
        cfg = build_configs(values)
        self._odom_cfg, self._node_cfg = cfg['odometry'], cfg['node']
        self._check_output_directory(str(values['output.directory']))
        self._tf = tf_static_publisher(self, LATCHED) if self._node_cfg.publish_calibrated_tf \
            else None
        self.add_on_set_parameters_callback(self._on_set_parameters)

        # Guards the calibrator's input side. main() spins one thread, so it is uncontended
        # there; it keeps the node correct under a MultiThreadedExecutor (composition).
        self._lock = threading.Lock()
        self._calibrator = Calibrator(cfg, threaded=True, log=self._log)
        self._worker = self._calibrator.worker
        self._published_sequence = -1
        self._epoch = 0  # increases with every ~/reset
        self._last_save = ''
        self._save_froze = False  # the current freeze is that of the last save (not ~/freeze)
        self._auto_save_epoch = -1
        self._warned_at: dict[str, float] = {}
        self._started_s = time.monotonic()
        self._last_arrival_s: dict[str, float] = {}
        self._odom_frame = ''
        self._poses = PoseHistory()
        self._latest_scan: LaserScan | None = None
        self._cloud_scan: LaserScan | None = None
        self._paths_key: tuple[int, int, int] | None = None
        self._paths_published_s = -math.inf
        self._mounting: tuple[int, str] = (-1, '')

        self._inputs_group = MutuallyExclusiveCallbackGroup()
        services = MutuallyExclusiveCallbackGroup()
        outputs = MutuallyExclusiveCallbackGroup()
        mode = self._node_cfg.odometry_reliability
        self._odom_reliability = BEST_EFFORT if mode == 'best_effort' else RELIABLE
        self._odom_sub = self._subscribe_odometry()
        self._scan_sub = self.create_subscription(LaserScan, 'scan', self._on_scan_bytes, SCAN_QOS,
                                                  raw=True,
                                                  callback_group=self._inputs_group)
        self._calibration_pub = self.create_publisher(Float64MultiArray, '~/calibration', LATCHED)
        self._pose_pub = self.create_publisher(PoseWithCovarianceStamped, '~/laser_pose', LATCHED)
        self._path_pubs = {k: self.create_publisher(Path, topic, LATCHED)
                           for k, topic in PATH_TOPICS.items()}
        self._cloud_pub = self.create_publisher(PointCloud2, '~/scan_calibrated', 10)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_service(Trigger, '~/save', self._on_save, callback_group=services)
        self.create_service(SetBool, '~/freeze', self._on_freeze, callback_group=services)
        self.create_service(Trigger, '~/reset', self._on_reset, callback_group=services)
        # Wall clock: the diagnostics go on (and say what is missing) when no data and no
        # /clock arrive; they are stamped with the node's clock.
        self.create_timer(PUBLISH_PERIOD_S, self._on_timer, callback_group=outputs,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        if given_results:
            self.get_logger().warning(
                f'ignored the values given for {", ".join(given_results)}: they are results '
                'the node sets (a params file of ros2 param dump?), not inputs')
        self.get_logger().info(
            f'calibrating from {self._odom_cfg.source} on {self._odom_sub.topic_name} and '
            f'scans on {self._scan_sub.topic_name}; drive straight runs, turns in place and '
            f'arcs; call ~/save to freeze and write {self.output_directory()}')

    # -- set-up helpers --------------------------------------------------------------------
    @staticmethod
    def _check_choices(values: dict[str, Any]) -> None:
        for spec in PARAMETERS:
            if spec.choices and values[spec.name] not in spec.choices:
                raise ValueError(f'parameter {spec.name} is {values[spec.name]!r}; '
                                 f'expected one of {", ".join(spec.choices)}')

    def _given_names(self) -> set[str]:
        """The names given at start-up (params files, -p, parameter_overrides). rclpy (7.1)
        has no public accessor for them; the node is made with
        ``automatically_declare_parameters_from_overrides``, so they are the declared names
        (less rclpy's own), and are undeclared here to be declared with their descriptors
        (declare_parameter still takes the given value)."""
        given = set(self.list_parameters([], 0).names) - STANDARD_PARAMETERS
        for name in given:
            self.undeclare_parameter(name)
        return given

    def _check_unknown_names(self, given: set[str]) -> None:
        """A misspelt name must not start the node on a default: raise ValueError naming the
        closest valid ones."""
        known = {s.name for s in PARAMETERS} | set(RESULT_NAMES)
        message = unknown_parameters_message(given - known, known,
                                             node=self.get_fully_qualified_name())
        if message:
            raise ValueError(message)

    def output_directory(self, value: str | None = None) -> str:
        """Where ~/save writes: ``output.directory`` (or ``value``), '' being the node's own
        directory under $ROS_HOME."""
        text = str(self.get_parameter('output.directory').value) if value is None else value
        return text or str(node_output_directory(self.get_fully_qualified_name(), os.environ))

    def _check_output_directory(self, value: str) -> None:
        """ValueError saying why ~/save could not write into ``value``."""
        try:
            check_output_directory(self.output_directory(value))
        except CalibrationError as exc:  # OutputPathError: the reason, with the path
            raise ValueError(f'output.directory {_shown(value)}: {exc}') from exc
        except OSError as exc:
            raise ValueError(f'output.directory {_shown(value)}: cannot write there: '
                             f'{exc.strerror or exc}') from exc

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Refuse a set of a result from outside, and an output.directory that ~/save could
        not use, with the reason. Never raises: an exception here would end the node."""
        try:
            return self._check_set(params)
        except Exception as exc:  # noqa: BLE001 - a refusal, never a dead node
            self.get_logger().error(f'checking {", ".join(p.name for p in params)} failed: '
                                    f'{exc!r}\n{traceback.format_exc()}')
            return SetParametersResult(successful=False, reason=(
                f'not set: checking it failed ({type(exc).__name__}: {exc}); the log has '
                'the details'))

    def _check_set(self, params: list[Parameter]) -> SetParametersResult:
        results = [p.name for p in params if p.name in RESULT_NAMES]
        if results and not getattr(self._own_update, 'active', False):
            return SetParametersResult(successful=False, reason=(
                f'{", ".join(results)}: read-only, a result the node sets with every '
                'estimate (its inputs are the other parameters)'))
        for param in params:
            if param.name == 'output.directory':
                try:
                    self._check_output_directory(str(param.value))
                except ValueError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

    def _subscribe_odometry(self):
        qos = QoSProfile(depth=ODOMETRY_QUEUE_DEPTH, reliability=(
            ReliabilityPolicy.BEST_EFFORT if self._odom_reliability == BEST_EFFORT
            else ReliabilityPolicy.RELIABLE))
        if self._odom_cfg.source == 'odom':
            return self.create_subscription(Odometry, 'odom', self._on_odom_bytes, qos,
                                            callback_group=self._inputs_group, raw=True)
        return self.create_subscription(JointState, 'joint_states', self._on_joint_states_bytes,
                                        qos, callback_group=self._inputs_group, raw=True)

    def _log(self, level: str, message: str) -> None:
        """The pipeline's log: warnings throttled per message text (data can repeat a fault
        at the scan rate)."""
        logger = self.get_logger()
        if level == 'warn':
            logger.warning(message, throttle_duration_sec=LOG_THROTTLE_S)
        else:
            logger.info(message)

    def _warn_throttled(self, key: str, message: str) -> None:
        now = time.monotonic()
        if now - self._warned_at.get(key, -math.inf) >= LOG_THROTTLE_S:
            self._warned_at[key] = now
            self.get_logger().warning(message)

    def destroy_node(self) -> None:
        self._calibrator.stop()
        super().destroy_node()

    # -- inputs ----------------------------------------------------------------------------
    # The subscriptions deliver serialised bytes (raw=True), read by ros/cdr.py: rclpy's own
    # deserialisation cost more than all the calibration's work at 40 Hz x 1081 beams and
    # 100 Hz odometry (benchmarks/bench_node.py).
    def _on_bytes(self, data: bytes, msg_type: type, stream: str,
                  handle: Callable[[Any], None]) -> None:
        try:
            msg = read_message(data, msg_type)
        except CdrError as exc:
            with self._lock:
                self._calibrator.counts[f'{stream}_undecodable'] += 1
            self._warn(f'{exc}: message ignored')
            return
        handle(msg)

    def _on_odom_bytes(self, data: bytes) -> None:
        self._on_bytes(data, Odometry, 'odom', self._on_odom)

    def _on_joint_states_bytes(self, data: bytes) -> None:
        self._on_bytes(data, JointState, 'joint_states', self._on_joint_states)

    def _on_scan_bytes(self, data: bytes) -> None:
        self._on_bytes(data, LaserScan, 'scan', self._on_scan)

    def _on_odom(self, msg: Odometry) -> None:
        self._last_arrival_s['odometry'] = time.monotonic()
        with self._lock:
            problem = self._calibrator.add_odometry_message(msg)
            if not problem:  # the robot's poses place the paths where it drove
                self._odom_frame = self._odom_frame or str(msg.header.frame_id)
                self._poses.add(*self._calibrator.last_odometry_pose)
        self._warn(problem)

    def _on_joint_states(self, msg: JointState) -> None:
        self._last_arrival_s['odometry'] = time.monotonic()
        with self._lock:
            problem = self._calibrator.add_joint_state_message(msg)
        self._warn(problem)

    def _on_scan(self, msg: LaserScan) -> None:
        self._last_arrival_s['scan'] = time.monotonic()
        self._latest_scan = msg
        with self._lock:
            problem = self._calibrator.add_scan_message(msg)
        self._warn(problem)

    def _warn(self, problem: str) -> None:
        if problem:
            self.get_logger().warning(problem, throttle_duration_sec=LOG_THROTTLE_S)

    # -- outputs ---------------------------------------------------------------------------
    def _on_timer(self) -> None:
        status = self._worker.status()
        plausible = status.plausibility is None or status.plausibility.ok
        result = status.result if plausible else None
        if status.result is not None and status.sequence != self._published_sequence:
            self._published_sequence = status.sequence
            if result is not None:  # an implausible estimate is reported, never published
                self._publish_result(result, status.last_stamp_ns)
        convergence = None if result is None else assess_convergence(result, self._targets())
        self._publish_paths(status, result)
        self._publish_cloud(result)
        if convergence is not None and convergence.converged:
            self._auto_save()
        inputs, problems = self._watch_inputs()
        self._diagnostics_pub.publish(
            self._diagnostics(status, convergence, inputs, problems, self._mounting_advice(
                status, result)))

    def _targets(self) -> ConvergenceConfig:
        values = {p.name: self.get_parameter(p.name).value for p in PARAMETERS
                  if p.section == 'convergence'}
        return build_configs(values)['convergence']

    def _publish_result(self, result: CalibrationResult, stamp_ns: int) -> None:
        upside_down = self._node_cfg.upside_down
        self._calibration_pub.publish(calibration_array(result))
        self._pose_pub.publish(laser_pose_message(result, frame_id=self._node_cfg.base_frame,
                                                  stamp_ns=stamp_ns, upside_down=upside_down))
        if self._tf is not None:
            tf_type, pub = self._tf
            pub.publish(tf_type(transforms=[laser_transform(
                result.estimate.params, parent=self._node_cfg.base_frame,
                child=f'{self._calibrator.laser_frame}_calibrated',
                stamp=self.get_clock().now().to_msg(), upside_down=upside_down)]))
        p = result.estimate.params
        params = [Parameter(name, value=float(v)) for (name, _), v in
                  zip(RESULT_PARAMETERS[:6], p)]
        params.append(Parameter('calibration.covariance',
                                value=[float(v) for v in result.estimate.covariance.ravel()]))
        params.append(Parameter('calibration.samples', value=int(result.n_inliers)))
        offset = result.time_offset
        if offset is not None:
            params.append(Parameter('calibration.time_offset', value=float(offset.value_s)))
            params.append(Parameter('calibration.time_offset_std', value=float(offset.std_s)))
        self._set_result_parameters(params)

    def _set_result_parameters(self, params: list[Parameter]) -> None:
        """The node's own update of its result parameters: the public set_parameters, with
        this thread marked as the node's own (everyone else is refused)."""
        self._own_update.active = True
        try:
            result = self.set_parameters_atomically(params)
        finally:
            self._own_update.active = False
        if not result.successful:
            self.get_logger().error(f'cannot update the calibration.* parameters: '
                                    f'{result.reason}', throttle_duration_sec=LOG_THROTTLE_S)

    def _clear_results(self) -> None:
        """After ~/reset: NaN on the latched topics (late subscribers must not get the old
        estimate), empty paths, the result parameters at their defaults, and a new /tf_static
        publisher: the old one's transient-local history (the old transform) goes with it,
        so that a late subscriber gets nothing from this node until the next estimate."""
        if self._tf is not None:
            old, self._tf = self._tf[1], tf_static_publisher(self, LATCHED)
            self.destroy_publisher(old)
        self._calibration_pub.publish(calibration_array(None))
        self._pose_pub.publish(laser_pose_message(None, frame_id=self._node_cfg.base_frame,
                                                  stamp_ns=self.get_clock().now().nanoseconds))
        stamp = self.get_clock().now().to_msg()
        for pub in self._path_pubs.values():
            pub.publish(path_message(np.zeros((0, 3)), frame_id=self._paths_frame(),
                                     stamp=stamp))
        self._set_result_parameters(
            [Parameter(name, value=_result_default(name)) for name, _ in RESULT_PARAMETERS])

    # -- paths, the scan at the calibrated pose ----------------------------------------------
    def _paths_frame(self) -> str:
        return self._node_cfg.paths_frame or self._odom_frame or DEFAULT_ODOMETRY_FRAME

    def _publish_paths(self, status: WorkerStatus, result: CalibrationResult | None) -> None:
        """The three paths, again whenever the samples or the estimate changed, while someone
        subscribes (latched: a later subscriber gets them at the next period)."""
        key = (self._epoch, status.n_samples, status.sequence)
        now = time.monotonic()
        if status.n_samples < 1 or key == self._paths_key or \
                now - self._paths_published_s < PATHS_PERIOD_S or \
                not any(pub.get_subscription_count() for pub in self._path_pubs.values()):
            return
        samples = self._worker.samples()
        if not samples or (result is not None and result.n_samples != len(samples)):
            samples = samples if result is None else samples[:result.n_samples]
        if not samples:
            return
        self._paths_key, self._paths_published_s = key, now
        packed = MotionSamples.pack(samples, validate=False)
        frame = self._paths_frame()
        with self._lock:
            anchor = self._poses.at(samples[0].start_ns) if frame == self._odom_frame and \
                samples[0].start_ns is not None else None
        odo, node = self._odom_cfg, self._node_cfg
        before = (odo.nominal_wheel_radius_m, odo.nominal_wheel_radius_m,
                  odo.nominal_wheel_base_m, node.initial_laser_x_m, node.initial_laser_y_m,
                  node.initial_laser_yaw_rad)
        paths = laser_paths(packed, before_params=before,
                            after_params=None if result is None else result.estimate.params,
                            inlier_mask=None if result is None else result.inlier_mask,
                            anchor_pose=anchor or (0.0, 0.0, 0.0))
        stamp = self.get_clock().now().to_msg()
        for name, poses in paths.items():
            if poses.shape[0] > PATH_MAX_POSES:
                keep = np.unique(np.append(np.linspace(0, poses.shape[0] - 1, PATH_MAX_POSES,
                                                       dtype=int), poses.shape[0] - 1))
                poses = poses[keep]
            self._path_pubs[name].publish(path_message(poses, frame_id=frame, stamp=stamp))

    def _publish_cloud(self, result: CalibrationResult | None) -> None:
        """The latest scan as points in base_frame at the estimated laser pose (only while
        someone subscribes), beside the scan RViz draws at the robot description's pose."""
        scan = self._latest_scan
        if result is None or scan is None or scan is self._cloud_scan or \
                self._cloud_pub.get_subscription_count() == 0:
            return
        self._cloud_scan = scan
        data = laser_scan_to_data(scan)
        if self._node_cfg.upside_down:
            data = mirrored_scan(data)
        points = se2.transform_points(result.estimate.params[3:6], scan_points_m(data))
        self._cloud_pub.publish(cloud_message(points, frame_id=self._node_cfg.base_frame,
                                              stamp=ns_to_stamp(data.stamp_ns)))

    # -- watching the inputs, the mounting, the convergence -----------------------------------
    def _watch_inputs(self) -> tuple[dict[str, str], list[str]]:
        """Status lines and problems of the needed inputs; warns (throttled) about each
        missing one, and with odometry.reliability 'auto' subscribes best effort when a
        best-effort odometry publisher appears."""
        with self._lock:
            received = dict(self._calibrator.received)
            frozen = self._calibrator.frozen
        now = time.monotonic()
        timeout = self._node_cfg.input_timeout_s
        descriptions, problems = {}, []
        source = self._odom_cfg.source
        for stream, kind, sub in (('odometry', source, self._odom_sub),
                                  ('scan', 'scan', self._scan_sub)):
            silent = now - self._last_arrival_s.get(stream, self._started_s)
            reliability = self._odom_reliability if stream == 'odometry' else BEST_EFFORT
            count = received.get('joint_states' if kind == 'joint_states' else stream, 0)
            facts = stream_facts(self, kind_key=kind, topic=sub.topic_name,
                                 reliability=reliability, received=count, silent_s=silent,
                                 with_graph=silent >= timeout)
            if stream == 'odometry' and self._maybe_accept_best_effort(facts):
                continue
            descriptions[stream] = describe_stream(facts)
            problem = '' if frozen else stream_problem(facts, timeout_s=timeout)
            if problem:
                problems.append(problem)
                self._warn_throttled(f'input.{stream}', problem)
        return descriptions, problems

    def _maybe_accept_best_effort(self, facts) -> bool:
        """odometry.reliability 'auto': a reliable subscription never receives from a
        best-effort publisher, so subscribe best effort (it receives from both)."""
        if self._node_cfg.odometry_reliability != 'auto' or self._odom_reliability != RELIABLE \
                or not any(p.reliability == BEST_EFFORT for p in facts.publishers):
            return False
        nodes = ', '.join(sorted({p.node for p in facts.publishers
                                  if p.reliability == BEST_EFFORT}))
        self.destroy_subscription(self._odom_sub)
        self._odom_reliability = BEST_EFFORT
        self._odom_sub = self._subscribe_odometry()
        self.get_logger().info(f'{facts.topic} has a best-effort publisher ({nodes}): '
                               'subscribed best effort (odometry.reliability auto)')
        return True

    def _mounting_advice(self, status: WorkerStatus, result: CalibrationResult | None) -> str:
        """The upside-down diagnosis from the first samples ('' when the laser turns with the
        wheels, or a plausible estimate exists)."""
        if result is not None:
            return ''
        n = min(status.n_samples, MOUNTING_CHECK_SAMPLES)
        if n != self._mounting[0]:
            samples = self._worker.samples()[:MOUNTING_CHECK_SAMPLES]
            signs = rotation_signs(MotionSamples.pack(samples, validate=False),
                                   wheel_radius_m=self._odom_cfg.nominal_wheel_radius_m,
                                   wheel_base_m=self._odom_cfg.nominal_wheel_base_m) \
                if samples else None
            advice = '' if signs is None else upside_down_advice(
                signs, upside_down=self._node_cfg.upside_down, source=self._odom_cfg.source)
            if advice and advice != self._mounting[1]:
                self.get_logger().warning(advice)
            self._mounting = (n, advice)
        return self._mounting[1]

    def _auto_save(self) -> None:
        """convergence.auto_save: ~/save once per run (again after ~/reset)."""
        if not self.get_parameter('convergence.auto_save').value or \
                self._auto_save_epoch == self._epoch or self._calibrator.frozen:
            return
        self._auto_save_epoch = self._epoch
        response = self._on_save(Trigger.Request(), Trigger.Response())
        if response.success:
            self.get_logger().info(f'converged: saved {response.message} (convergence.auto_save)')
        else:  # the failed save collects again, as it found the node
            self.get_logger().warning(f'converged, but the automatic ~/save failed: '
                                      f'{response.message}')

    def _diagnostics(self, status: WorkerStatus, convergence: Convergence | None,
                     inputs: dict[str, str], problems: list[str],
                     mounting: str) -> DiagnosticArray:
        with self._lock:
            c = self._calibrator
            counts = c.all_counts()
            # "saved <file>" only for the freeze of that save, not for a later ~/freeze.
            last_save = self._last_save if self._save_froze or not c.frozen else ''
            report = calibration_status(
                status, frozen=c.frozen, counts=counts, received=dict(c.received),
                missing=c.frontend.missing, ignored=dict(c.ignored),
                worker_alive=self._worker.alive, inputs=inputs, input_problems=problems,
                convergence=convergence, mounting=mounting,
                output_directory=self.output_directory(), last_save=last_save,
                losses=explain_losses(counts, scans_received=c.received['scan']).sentences)
        if self._last_save and not last_save:
            report = dataclasses.replace(report, values=report.values + (
                ('last_save', self._last_save),))
        fqn = self.get_fully_qualified_name()
        return diagnostics_message(name=f'{fqn}: calibration', hardware_id=fqn,
                                   stamp=self.get_clock().now().to_msg(), report=report)

    # -- services --------------------------------------------------------------------------
    def _on_freeze(self, request: SetBool.Request, response: SetBool.Response
                   ) -> SetBool.Response:
        with self._lock:
            if not (request.data and self._calibrator.frozen):
                self._save_froze = False
            self._calibrator.freeze(bool(request.data))
        response.success = True
        response.message = 'frozen: collecting stopped' if request.data else 'collecting'
        return response

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        del request
        with self._lock:
            self._calibrator.reset()  # waits for a keyframe in progress, then drops all
            self._epoch += 1
            self._mounting = (-1, '')
            self._save_froze = False
        self._clear_results()
        self._published_sequence = -1
        self._paths_key, self._paths_published_s = None, -math.inf
        response.success = True
        response.message = 'all samples dropped; collecting again'
        return response

    def _on_save(self, request: Trigger.Request, response: Trigger.Response
                 ) -> Trigger.Response:
        """Freeze, final estimate, files. Never raises: a failure, expected or not, is
        answered with success false and what to do; the samples stay for the next call, and
        the node is frozen or collects as it was before the call."""
        del request
        with self._lock:
            before = (self._calibrator.frozen, self._save_froze)
            self._calibrator.freeze(True)
        try:
            self._save(response)
        except Exception as exc:  # noqa: BLE001 - a service must answer, and keep the samples
            self.get_logger().error(f'~/save failed: {exc!r}\n{traceback.format_exc()}')
            response.success = False
            response.message = (f'not saved: internal error {type(exc).__name__}: {exc}. The '
                                f'{self._worker.status().n_samples} samples are kept; the '
                                'log has the details; call ~/save again.')
        if not response.success:
            with self._lock:
                self._calibrator.freeze(before[0])
                self._save_froze = before[1]
            response.message += (' The node stays frozen, as before this call (~/freeze '
                                 'false collects again).' if before[0] else
                                 ' The node collects again, as before this call.')
        return response

    def _save(self, response: Trigger.Response) -> None:
        """The save proper, the node frozen: fills ``response``."""
        response.success = False
        if not self._worker.wait_idle(SAVE_DRAIN_TIMEOUT_S):
            response.message = (f'not saved: the ICP worker still has '
                                f'{self._worker.status().queued} keyframes queued after '
                                f'{SAVE_DRAIN_TIMEOUT_S:.0f} s; call ~/save again.')
            return
        samples = self._worker.samples()
        try:
            result = self._calibrator.final_estimate(samples,
                                                     refine=self._node_cfg.refine_on_save)
        except CalibrationError as exc:
            response.message = (f'not saved: {exc} The {len(samples)} samples are kept: keep '
                                'driving, then call ~/save again.')
            return
        plausibility = self._calibrator.plausibility(result)
        if not plausibility.ok and not self.get_parameter('output.save_implausible').value:
            response.message = (f'not saved: the result is {plausibility.summary()}. The '
                                f'{len(samples)} samples are kept. To save it anyway: ros2 '
                                f'param set {self.get_fully_qualified_name()} '
                                'output.save_implausible true, then ~/save again.')
            return
        directory = self.output_directory()
        status = self._worker.status()
        with self._lock:
            context = self._calibrator.context(source=f'{self.get_fully_qualified_name()} ~/save')
        try:
            paths = save_outputs(directory, result, samples, context)
        except (CalibrationError, OSError) as exc:  # OutputPathError; a disk that filled up
            reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else exc
            response.message = (f'not saved: {reason}. Set a writable output.directory '
                                f'(ros2 param set {self.get_fully_qualified_name()} '
                                'output.directory /some/dir) and call ~/save again; the '
                                f'{len(samples)} samples are kept.')
            return
        self._last_save = str(paths['calibration'])
        self._save_froze = True
        response.success = True
        response.message = str(paths['calibration'])
        self.get_logger().info(f'saved {paths["calibration"]} and {paths["samples"]} '
                               f'({result.n_inliers} of {result.n_samples} samples used)')
        try:
            self._publish_result(result, status.last_stamp_ns)
        except Exception as exc:  # noqa: BLE001 - saved all the same: say so, and why not
            self.get_logger().error(f'saved, but publishing the saved estimate failed: '
                                    f'{exc!r}\n{traceback.format_exc()}')


def main(args: list[str] | None = None) -> int:
    """``ros2 run odom_laser_calib calibration_node``.

    One thread spins the callbacks, which are cheap (matching and solving run in the worker
    thread), on the executor the ``executor`` parameter names: by default rclpy's
    EventsExecutor, which dispatches a message for well under half the CPU of the
    SingleThreadedExecutor (benchmarks/bench_node.py); rclpy 7.1's MultiThreadedExecutor
    fell behind 120 messages/s here. ~/save blocks the inputs while it solves; it has frozen
    collection first, and the subscriptions' queues hold what arrives meanwhile.
    """
    return run_node(CalibrationNode, name=NODE_NAME, args=args, usage=calibration_usage)


if __name__ == '__main__':
    sys.exit(main())


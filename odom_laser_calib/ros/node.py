"""The ROS 2 calibration node: live calibration during teleop; freeze and save by service.

Subscriptions convert and hand over to the :class:`~odom_laser_calib.pipeline.Frontend`
(keyframe selection, cheap); keyframes go through a bounded queue to the
:class:`~odom_laser_calib.worker.CalibrationWorker` thread (PL-ICP, estimator). A timer
publishes ``~/calibration``, ``~/laser_pose``, ``/diagnostics`` and the read-only
``calibration.*`` parameters; services ``~/save``, ``~/freeze`` and ``~/reset`` control it.
All timing inside comes from message stamps.
"""
from __future__ import annotations

import math
import sys
import threading
import traceback
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseWithCovarianceStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import JointState, LaserScan
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool, Trigger

from odom_laser_calib.core.estimator import CalibrationResult
from odom_laser_calib.errors import CalibrationError
from odom_laser_calib.io.atomic import OutputPathError
from odom_laser_calib.io.diagnostics import calibration_status
from odom_laser_calib.io.outputs import save_outputs
from odom_laser_calib.parameters import (
    NODE_NAME,
    PARAMETERS,
    RESULT_PARAMETERS,
    ParamSpec,
    build_configs,
)
from odom_laser_calib.pipeline.calibrator import Calibrator
from odom_laser_calib.pipeline.worker import WorkerStatus
from odom_laser_calib.ros.conversions import (
    calibration_array,
    diagnostics_message,
    laser_pose_message,
)
from odom_laser_calib.ros.util import descriptor, run_node

#: Parameters that may change while running (read at the time they are used).
MUTABLE_PARAMETERS = frozenset({'output.directory', 'output.save_implausible'})
#: How long ~/save waits for the ICP queue to drain [s].
SAVE_DRAIN_TIMEOUT_S = 30.0
#: Output timer period [s]: new estimates are published this often at most.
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


def _descriptor(spec: ParamSpec) -> ParameterDescriptor:
    unit = f' [{spec.unit}]' if spec.unit else ''
    choices = f" (one of {', '.join(spec.choices)})" if spec.choices else ''
    return descriptor(spec.name, spec.description + unit + choices, default=spec.default,
                      lo=spec.min_value, hi=spec.max_value,
                      read_only=spec.name not in MUTABLE_PARAMETERS)


def _result_default(name: str) -> Any:
    """A result parameter's value before the first estimate."""
    return 0 if name.endswith('samples') else \
        [0.0] * 36 if name.endswith('covariance') else math.nan


class CalibrationNode(Node):
    """``odom_laser_calib``: see the module docstring and the README for the interface."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(NODE_NAME, **kwargs)
        values = {s.name: self.declare_parameter(s.name, s.default, _descriptor(s)).value
                  for s in PARAMETERS}
        self._check_choices(values)
        cfg = build_configs(values)
        self._odom_cfg, self._node_cfg = cfg['odometry'], cfg['node']
        for name, description in RESULT_PARAMETERS:
            default: Any = _result_default(name)
            self.declare_parameter(name, default, ParameterDescriptor(
                name=name, description=description + ' (read-only, set by the node)',
                read_only=True))

        # Guards the calibrator's input side. main() spins one thread, so it is uncontended
        # there; it keeps the node correct under a MultiThreadedExecutor (composition).
        self._lock = threading.Lock()
        self._calibrator = Calibrator(cfg, threaded=True, log=self._log)
        self._worker = self._calibrator.worker
        self._published_sequence = -1

        inputs = MutuallyExclusiveCallbackGroup()
        services = MutuallyExclusiveCallbackGroup()
        outputs = MutuallyExclusiveCallbackGroup()
        if self._odom_cfg.source == 'odom':
            self.create_subscription(Odometry, 'odom', self._on_odom, ODOMETRY_QUEUE_DEPTH,
                                     callback_group=inputs)
        else:
            self.create_subscription(JointState, 'joint_states', self._on_joint_states,
                                     ODOMETRY_QUEUE_DEPTH, callback_group=inputs)
        self.create_subscription(LaserScan, 'scan', self._on_scan, SCAN_QOS,
                                 callback_group=inputs)
        latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self._calibration_pub = self.create_publisher(Float64MultiArray, '~/calibration', latched)
        self._pose_pub = self.create_publisher(PoseWithCovarianceStamped, '~/laser_pose', latched)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_service(Trigger, '~/save', self._on_save, callback_group=services)
        self.create_service(SetBool, '~/freeze', self._on_freeze, callback_group=services)
        self.create_service(Trigger, '~/reset', self._on_reset, callback_group=services)
        self.create_timer(PUBLISH_PERIOD_S, self._on_timer, callback_group=outputs)
        self.get_logger().info(
            f'calibrating from {self._odom_cfg.source} and scan; drive straight runs, turns in '
            f'place and arcs; call ~/save to freeze and write {self._node_cfg.output_directory}')

    # -- set-up helpers --------------------------------------------------------------------
    @staticmethod
    def _check_choices(values: dict[str, Any]) -> None:
        for spec in PARAMETERS:
            if spec.choices and values[spec.name] not in spec.choices:
                raise ValueError(f'parameter {spec.name} is {values[spec.name]!r}; '
                                 f'expected one of {", ".join(spec.choices)}')

    def _log(self, level: str, message: str) -> None:
        """The pipeline's log: warnings throttled per message text (data can repeat a fault
        at the scan rate)."""
        logger = self.get_logger()
        if level == 'warn':
            logger.warning(message, throttle_duration_sec=LOG_THROTTLE_S)
        else:
            logger.info(message)

    def destroy_node(self) -> None:
        self._calibrator.stop()
        super().destroy_node()

    # -- inputs ----------------------------------------------------------------------------
    def _on_odom(self, msg: Odometry) -> None:
        with self._lock:
            problem = self._calibrator.add_odometry_message(msg)
        self._warn(problem)

    def _on_joint_states(self, msg: JointState) -> None:
        with self._lock:
            problem = self._calibrator.add_joint_state_message(msg)
        self._warn(problem)

    def _on_scan(self, msg: LaserScan) -> None:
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
        if status.result is not None and status.sequence != self._published_sequence:
            self._published_sequence = status.sequence
            if plausible:  # an implausible estimate is reported, never published
                self._publish_result(status.result, status.last_stamp_ns)
        self._diagnostics_pub.publish(self._diagnostics(status))

    def _publish_result(self, result: CalibrationResult, stamp_ns: int) -> None:
        self._calibration_pub.publish(calibration_array(result))
        self._pose_pub.publish(laser_pose_message(result, frame_id=self._node_cfg.base_frame,
                                                  stamp_ns=stamp_ns))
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
        """The node's own update of its read-only result parameters: set with their
        descriptors given, which is how rclpy (7.1) applies values without the read-only
        check that keeps everyone else from setting them."""
        result = self._set_parameters_atomically_common(
            params, {q.name: self.describe_parameter(q.name) for q in params})
        if not result.successful:
            self.get_logger().error(f'cannot update the calibration.* parameters: '
                                    f'{result.reason}', throttle_duration_sec=LOG_THROTTLE_S)

    def _clear_result_parameters(self) -> None:
        self._set_result_parameters(
            [Parameter(name, value=_result_default(name)) for name, _ in RESULT_PARAMETERS])

    def _diagnostics(self, status: WorkerStatus) -> DiagnosticArray:
        with self._lock:
            c = self._calibrator
            report = calibration_status(
                status, frozen=c.frozen, counts=c.all_counts(), received=dict(c.received),
                missing=c.frontend.missing, ignored=dict(c.ignored),
                worker_alive=self._worker.alive)
        return diagnostics_message(name=f'{NODE_NAME}: calibration',
                                   stamp=self.get_clock().now().to_msg(), report=report)

    # -- services --------------------------------------------------------------------------
    def _on_freeze(self, request: SetBool.Request, response: SetBool.Response
                   ) -> SetBool.Response:
        with self._lock:
            self._calibrator.freeze(bool(request.data))
        response.success = True
        response.message = 'frozen: collecting stopped' if request.data else 'collecting'
        return response

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        del request
        with self._lock:
            self._calibrator.reset()  # waits for a keyframe in progress, then drops all
        self._clear_result_parameters()
        self._published_sequence = -1
        response.success = True
        response.message = 'all samples dropped; collecting again'
        return response

    def _on_save(self, request: Trigger.Request, response: Trigger.Response
                 ) -> Trigger.Response:
        """Freeze, final estimate, files. Never raises: an unexpected failure is answered
        with success false, and the samples stay for the next call."""
        del request
        try:
            return self._save(response)
        except Exception as exc:  # noqa: BLE001 - a service must answer, and keep the samples
            self.get_logger().error(f'~/save failed: {exc!r}\n{traceback.format_exc()}')
            response.success = False
            response.message = (f'not saved: internal error {type(exc).__name__}: {exc}. The '
                                f'samples are kept ({self._worker.status().n_samples}); the '
                                'log has the details.')
            return response

    def _save(self, response: Trigger.Response) -> Trigger.Response:
        with self._lock:
            self._calibrator.freeze(True)
        if not self._worker.wait_idle(SAVE_DRAIN_TIMEOUT_S):
            response.success = False
            response.message = (f'not saved: the ICP worker still has '
                                f'{self._worker.status().queued} keyframes queued after '
                                f'{SAVE_DRAIN_TIMEOUT_S:.0f} s; call ~/save again.')
            return response
        samples = self._worker.samples()
        try:
            result = self._calibrator.final_estimate(samples,
                                                     refine=self._node_cfg.refine_on_save)
        except CalibrationError as exc:
            response.success = False
            response.message = (f'not saved: {exc} The {len(samples)} samples are kept: call '
                                '~/freeze false, keep driving, then ~/save again.')
            return response
        plausibility = self._calibrator.plausibility(result)
        if not plausibility.ok and not self.get_parameter('output.save_implausible').value:
            response.success = False
            response.message = (f'not saved: the result is {plausibility.summary()}. The '
                                f'{len(samples)} samples are kept. To save it anyway: ros2 '
                                f'param set {self.get_fully_qualified_name()} '
                                'output.save_implausible true, then ~/save again.')
            return response
        directory = str(self.get_parameter('output.directory').value)
        status = self._worker.status()
        with self._lock:
            context = self._calibrator.context(source=f'{NODE_NAME} ~/save')
        try:
            paths = save_outputs(directory, result, samples, context)
        except OutputPathError as exc:
            response.success = False
            response.message = (f'not saved: {exc}. Set a writable output.directory '
                                f'(ros2 param set {self.get_fully_qualified_name()} '
                                'output.directory /some/dir) and call ~/save again; the '
                                f'{len(samples)} samples are kept.')
            return response
        self._publish_result(result, status.last_stamp_ns)
        response.success = True
        response.message = str(paths['calibration'])
        self.get_logger().info(f'saved {paths["calibration"]} and {paths["samples"]} '
                               f'({result.n_inliers} of {result.n_samples} samples used)')
        return response


def main(args: list[str] | None = None) -> int:
    """``ros2 run odom_laser_calib calibration_node``.

    One thread spins the callbacks, which are cheap (matching and solving run in the worker
    thread), on the executor the ``executor`` parameter names: by default rclpy's
    EventsExecutor, which dispatches a message for well under half the CPU of the
    SingleThreadedExecutor (benchmarks/bench_node.py); rclpy 7.1's MultiThreadedExecutor
    fell behind 120 messages/s here. ~/save blocks the inputs while it solves; it has frozen
    collection first, and the subscriptions' queues hold what arrives meanwhile.
    """
    return run_node(CalibrationNode, name=NODE_NAME, args=args)


if __name__ == '__main__':
    sys.exit(main())


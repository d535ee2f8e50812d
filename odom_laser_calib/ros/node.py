"""The ROS 2 calibration node: live calibration during teleop; freeze and save by service.

A thin adapter over a :class:`~odom_laser_calib.session.live.LiveSession`, which owns the
calibration. The subscriptions (:mod:`odom_laser_calib.ros.inputs`) hand the messages to the
session (keyframe selection, cheap); matching and solving run in its threads. A timer (wall
clock) publishes ``~/calibration``, ``~/laser_pose``, ``~/paths/*``, ``~/scan_calibrated``,
``/diagnostics`` and the read-only ``calibration.*`` parameters
(:mod:`odom_laser_calib.ros.results`), watches the inputs and the convergence; services
``~/save``, ``~/freeze`` and ``~/reset`` control it. ``~/save`` and ``convergence.auto_save``
run in the session's thread: the executor goes on meanwhile, and ``~/save`` answers when the
files are written (:mod:`odom_laser_calib.ros.deferred`).
"""
from __future__ import annotations

import sys
import threading
from typing import Any, Callable

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_srvs.srv import SetBool, Trigger

from odom_laser_calib.config import ConvergenceConfig
from odom_laser_calib.core.convergence import assess_convergence
from odom_laser_calib.parameters import NODE_NAME, PARAMETERS, build_configs
from odom_laser_calib.ros.conversions import diagnostics_message
from odom_laser_calib.ros.deferred import Deferred, create_deferred_service
from odom_laser_calib.ros.inputs import LOG_THROTTLE_S, NodeInputs, log_to
from odom_laser_calib.ros.node_parameters import NodeParameters
from odom_laser_calib.ros.results import ResultPublisher
from odom_laser_calib.ros.usage import calibration_usage
from odom_laser_calib.ros.util import run_node
from odom_laser_calib.session.live import LiveSaveResult, LiveSession, SaveRequest
from odom_laser_calib.session.paths import PoseHistory

#: Output timer period [s] (wall clock): new estimates are published this often at most.
PUBLISH_PERIOD_S = 0.5
#: Frame of the paths with joint states, when paths.frame is '' (REP 105).
DEFAULT_ODOMETRY_FRAME = 'odom'


class CalibrationNode(Node):
    """``odom_laser_calib``: see the module docstring and the README for the interface."""

    def __init__(self, **kwargs: Any) -> None:
        kwargs['automatically_declare_parameters_from_overrides'] = True  # see NodeParameters
        super().__init__(NODE_NAME, **kwargs)
        self._params = NodeParameters(self)
        cfg = build_configs(self._params.values)
        self._odom_cfg, self._cfg = cfg['odometry'], cfg
        self._session = LiveSession(cfg, log=self._log)
        self._results = ResultPublisher(self, cfg,
                                        set_results=self._params.set_results,
                                        laser_frame=lambda: self._session.pipeline.laser_frame)
        self._published_sequence = -1
        self._odom_frame = ''
        self._poses = PoseHistory()
        self._poses_lock = threading.Lock()  # input callbacks add, the timer reads

        services = MutuallyExclusiveCallbackGroup()
        self._inputs = NodeInputs(
            self, self._session, source=self._odom_cfg.source,
            mode=self._odom_cfg.reliability, timeout_s=cfg['input'].timeout_s,
            on_pose=self._on_pose, scan_topics=cfg['scan'].topics)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        create_deferred_service(self, Trigger, '~/save', self._on_save, callback_group=services)
        self.create_service(SetBool, '~/freeze', self._on_freeze, callback_group=services)
        create_deferred_service(self, Trigger, '~/reset', self._on_reset, callback_group=services)
        # Wall clock: the diagnostics go on (and say what is missing) when no data and no
        # /clock arrive; they are stamped with the node's clock.
        self.create_timer(PUBLISH_PERIOD_S, self._on_timer,
                          callback_group=MutuallyExclusiveCallbackGroup(),
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        if self._params.given_results:
            self.get_logger().warning(
                f'ignored the values given for {", ".join(self._params.given_results)}: they '
                'are results the node sets (a params file of ros2 param dump?), not inputs')
        self.get_logger().info(
            f'calibrating from {self._odom_cfg.source} on {self._odom_sub.topic_name} and '
            f'scans on {", ".join(s.topic_name for s in self._inputs.scan_subscriptions)}; '
            'drive straight runs, turns in place and arcs; call ~/save to freeze and write '
            f'{self.output_directory()}')

    @property
    def session(self) -> LiveSession:
        """The calibration this node adapts (for tests and tools: counts, worker status)."""
        return self._session

    _odom_sub = property(lambda self: self._inputs.odometry_subscription)
    _scan_sub = property(lambda self: self._inputs.scan_subscription)

    def output_directory(self) -> str:
        """Where ~/save writes (``output.directory``, '' being the node's own directory)."""
        return self._params.output_directory()

    def _log(self, level: str, message: str) -> None:
        log_to(self, level, message)

    def destroy_node(self) -> None:
        self._session.stop()
        super().destroy_node()

    def _on_pose(self, frame: str, pose: tuple) -> None:
        """An accepted odometry pose: the robot's poses place the paths where it drove."""
        self._odom_frame = self._odom_frame or frame
        with self._poses_lock:
            self._poses.add(*pose)

    # -- outputs: reads snapshots only, never waits for a match ------------------------------
    def _on_timer(self) -> None:
        session, generation = self._session, self._results.generation  # before the status
        status = session.pipeline.status()
        plausible = status.plausibility is None or status.plausibility.ok
        result = status.result if plausible else None
        if status.result is not None and status.sequence != self._published_sequence:
            self._published_sequence = status.sequence
            if result is not None:  # an implausible estimate is reported, never published
                self._results.publish(result, status.last_stamp_ns, generation=generation)
        convergence = None if result is None else assess_convergence(result, self._targets())
        key = (session.epoch, status.n_samples, status.sequence)
        if self._results.paths_wanted(key):
            samples = session.samples_snapshot()
            frame = self._paths_frame()
            with self._poses_lock:
                anchor = self._poses.at(samples[0].start_ns) if samples and \
                    frame == self._odom_frame and samples[0].start_ns is not None else None
            self._results.publish_paths(key, samples, result, frame=frame, anchor=anchor)
        self._results.publish_cloud(result, self._inputs.latest_scan)
        if convergence is not None and convergence.converged and session.auto_save_due(
                bool(self.get_parameter('convergence.auto_save').value)):
            self._request_save(self._auto_saved)
        inputs, problems = self._inputs.watch(frozen=session.pipeline.frozen,
                                              throttle_s=LOG_THROTTLE_S)
        mounting, new = session.mounting_advice(result)
        if new:
            self.get_logger().warning(mounting)
        report = session.report(convergence=convergence, inputs=inputs, problems=problems,
                                mounting=mounting, output_directory=self.output_directory())
        fqn = self.get_fully_qualified_name()
        self._diagnostics_pub.publish(diagnostics_message(
            hardware_id=fqn, stamp=self.get_clock().now().to_msg(),
            reports=[(f'{fqn}: calibration', report)]))

    def _targets(self) -> ConvergenceConfig:
        values = {p.name: self.get_parameter(p.name).value for p in PARAMETERS
                  if p.section == 'convergence'}
        return build_configs(values)['convergence']

    def _paths_frame(self) -> str:
        return self._cfg['paths'].frame or self._odom_frame or DEFAULT_ODOMETRY_FRAME

    # -- services --------------------------------------------------------------------------
    def _on_freeze(self, request: SetBool.Request, response: SetBool.Response
                   ) -> SetBool.Response:
        self._session.freeze(bool(request.data))
        response.success = True
        response.message = 'frozen: collecting stopped' if request.data else 'collecting'
        return response

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Deferred:
        """Drop all, in the session's thread (a match in progress ends first); answered then."""
        answer = Deferred()

        def done() -> None:
            self._results.clear(self._paths_frame())
            self._published_sequence = -1
            response.success, response.message = True, 'all samples dropped; collecting again'
            answer.complete(response)
        self._session.reset(done)
        return answer

    def _on_save(self, request: Trigger.Request, response: Trigger.Response) -> Deferred:
        """Freeze, final estimate, files, in the session's thread; answered when done, with
        the calibration.yaml written or why not (see :meth:`LiveSession.request_save`)."""
        del request
        answer = Deferred()

        def done(saved: LiveSaveResult) -> None:
            response.success, response.message = saved.success, saved.message
            answer.complete(response)

        self._request_save(done)
        return answer

    def _request_save(self, done: Callable[[LiveSaveResult], None]) -> None:
        fqn = self.get_fully_qualified_name()
        request = SaveRequest(
            directory=self.output_directory(), name=fqn, source=f'{fqn} ~/save',
            refine=self._cfg['estimator'].refine_on_save,
            save_implausible=bool(self.get_parameter('output.save_implausible').value))

        def published(saved: LiveSaveResult) -> None:
            if saved.result is not None and saved.plausible:  # a forced save: files only
                try:
                    self._results.publish(saved.result, saved.stamp_ns)
                except Exception as exc:  # noqa: BLE001 - saved all the same: say why not
                    self.get_logger().error(f'saved, but publishing the saved estimate '
                                            f'failed: {exc!r}')
            done(saved)

        self._session.request_save(request, published)

    def _auto_saved(self, saved: LiveSaveResult) -> None:
        """convergence.auto_save: ~/save once per run (again after ~/reset)."""
        if saved.success:
            self.get_logger().info(f'converged: saved {saved.message} (convergence.auto_save)')
        else:  # the failed save collects again, as it found the node
            self.get_logger().warning(f'converged, but the automatic ~/save failed: '
                                      f'{saved.message}')


def main(args: list[str] | None = None) -> int:
    """``ros2 run odom_laser_calib calibration_node``.

    One thread spins the callbacks, which are cheap (matching and solving run in the worker
    thread, saves in the session's thread), on the executor the ``executor`` parameter
    names: by default rclpy's EventsExecutor, which dispatches a message for well under half
    the CPU of the SingleThreadedExecutor (benchmarks/bench_node.py); rclpy 7.1's
    MultiThreadedExecutor fell behind 120 messages/s here.
    """
    return run_node(CalibrationNode, name=NODE_NAME, args=args, usage=calibration_usage)


if __name__ == '__main__':
    sys.exit(main())

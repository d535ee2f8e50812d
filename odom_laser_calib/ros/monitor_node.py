"""The ROS 2 drift monitor node: watches a saved calibration during ordinary driving.

A thin adapter over a :class:`~odom_laser_calib.session.monitor.MonitorSession`, which runs
the pipeline with the reference calibration (``monitor.reference``) and tests each block of
samples against it. The inputs are those of :mod:`odom_laser_calib.ros.node`
(:class:`~odom_laser_calib.ros.inputs.NodeInputs`). A timer (steady
clock) publishes ``/diagnostics`` and, with each new drift state, ``~/drift``
(:mod:`odom_laser_calib.ros.monitor_results`), and logs each new alarm once; ``~/accept``
writes the monitor's estimate as a new calibration set (the old one stays), in the session's
thread and answered when done (:mod:`odom_laser_calib.ros.deferred`), and ``~/reset`` starts
the test afresh. A few seconds after start-up it warns when other nodes have its name.

With several ``scan.topics`` and a reference of several lasers, a
:class:`~odom_laser_calib.session.monitor.MonitorSet` watches each laser against its entry:
a DiagnosticStatus per laser (``<node>: drift monitor <frame>``), ``~/drift/<frame>`` per
laser (``~/drift`` stays the first's), ``~/reset`` resets every laser's test, and
``~/accept`` is refused (one drive with calibration_node calibrates every laser).
"""
from __future__ import annotations

import sys
from pathlib import Path
from typing import Any, Iterable

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from odom_laser_calib.core.drift import DriftState, Reference
from odom_laser_calib.errors import CalibrationError
from odom_laser_calib.io.atomic import check_file_set_targets
from odom_laser_calib.io.reference_file import ReferenceFileError, read_reference
from odom_laser_calib.parameters import (
    CALIBRATION_ONLY_PARAMETERS,
    MONITOR_INPUT_PARAMETERS,
    MONITOR_NODE_NAME,
    MONITOR_PARAMETERS,
    build_monitor_configs,
)
from odom_laser_calib.ros.conversions import diagnostics_message
from odom_laser_calib.ros.deferred import Deferred, create_deferred_service
from odom_laser_calib.ros.inputs import LOG_THROTTLE_S, NodeInputs, log_to
from odom_laser_calib.ros.monitor_results import DRIFT_QOS, AlarmLog, drift_array
from odom_laser_calib.ros.node import PUBLISH_PERIOD_S
from odom_laser_calib.ros.node_parameters import RESULT_NAMES, NodeParameters, shown
from odom_laser_calib.ros.results import topic_token
from odom_laser_calib.ros.usage import monitor_usage
from odom_laser_calib.ros.util import run_node
from odom_laser_calib.session.monitor import AcceptResult, MonitorSession, MonitorSet

#: The monitor node's parameters: the inputs' (as the calibration node has them) and its own.
MONITOR_SPECS = MONITOR_INPUT_PARAMETERS + MONITOR_PARAMETERS
#: The calibration node's parameters the monitor does not use (and its results): accepted in a
#: params file shared by both nodes, and ignored.
CALIBRATION_ONLY = tuple(p.name for p in CALIBRATION_ONLY_PARAMETERS) + RESULT_NAMES
#: What monitor.reference must be.
WHAT_TO_GIVE = ("give the calibration.yaml (or its directory) that calibration_node's ~/save "
                "or 'odom-laser-calib bag' wrote: -p monitor.reference:=PATH, or "
                'reference:=PATH with the launch file\'s mode:=monitor')
#: The ignored names the start-up message shows at most.
SHOWN_IGNORED = 3
#: ~/accept's answer with several lasers.
ACCEPT_SEVERAL = ('~/accept writes one laser\'s calibration set; with several lasers the '
                  'wheels they share would move for one of them only: recalibrate with '
                  'calibration_node instead (one drive calibrates every laser)')
#: The graph is looked up for another node of the same name this long after start-up (once
#: discovery has seen it) [s].
DUPLICATE_CHECK_S = 3.0


def same_name_count(graph: Iterable[tuple[str, str]], name: str, namespace: str) -> int:
    """How many of ``graph``'s nodes ((name, namespace), as
    ``Node.get_node_names_and_namespaces`` gives them) are ``namespace``/``name``."""
    return sum(1 for n, ns in graph if n == name and ns.rstrip('/') == namespace.rstrip('/'))


def load_reference(path: str) -> tuple[Reference, dict[str, Any]]:
    """The reference calibration and its whole document; ValueError naming
    ``monitor.reference`` and what to give when it is '' or cannot be read or used."""
    if not path.strip():
        raise ValueError(f"monitor.reference is '': the monitor needs a calibration to "
                         f'compare with; {WHAT_TO_GIVE}')
    try:
        return read_reference(path)
    except ReferenceFileError as exc:
        text = str(exc)
        if 'odom-laser-calib bag' not in text:
            text += f'; {WHAT_TO_GIVE}'
        raise ValueError(f'monitor.reference {shown(path)}: {text}') from exc


class MonitorNode(Node):
    """``odom_laser_calib_monitor``: see the module docstring and the README's "The monitor
    node" for the interface."""

    def __init__(self, **kwargs: Any) -> None:
        kwargs['automatically_declare_parameters_from_overrides'] = True  # see NodeParameters
        super().__init__(MONITOR_NODE_NAME, **kwargs)
        self._params = NodeParameters(self, MONITOR_SPECS, results=(), ignored=CALIBRATION_ONLY,
                                      hint='monitor_node --help lists them all')
        configs, monitor = build_monitor_configs(self._params.values)
        reference, document = load_reference(monitor.reference)
        self._odom_cfg = configs['odometry']
        topics = configs['scan'].topics
        self._session: MonitorSession | MonitorSet
        if len(topics) == 1:
            self._session = MonitorSession(configs, monitor, reference, document,
                                           threaded=True, log=self._log)
            #: Each laser's session by the frame its outputs are named with ('': one laser).
            self._monitors: dict[str, MonitorSession] = {'': self._session}
            try:
                self._check_accept_directory(bool(monitor.output_directory))
            except ValueError:
                self._session.stop()
                raise
        else:
            self._session = MonitorSet(configs, monitor, document, Path(reference.source),
                                       topics=topics, threaded=True, log=self._log)
            self._monitors = dict(self._session.sessions)
        self._topics = dict(zip(self._monitors, topics))
        self._published: dict[str, DriftState | None] = dict.fromkeys(self._monitors)
        self._alarms = {frame: AlarmLog() for frame in self._monitors}

        services = MutuallyExclusiveCallbackGroup()
        self._inputs = NodeInputs(
            self, self._session, source=self._odom_cfg.source,
            mode=self._odom_cfg.reliability, timeout_s=configs['input'].timeout_s,
            scan_topics=topics)
        self._diagnostics_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self._drift_pub = self.create_publisher(Float64MultiArray, '~/drift', DRIFT_QOS)
        #: ``~/drift/<frame>`` of each laser, with several.
        self._frame_drift_pubs = {frame: self.create_publisher(
            Float64MultiArray, f'~/drift/{topic_token(frame)}', DRIFT_QOS)
            for frame in self._monitors if frame}
        create_deferred_service(self, Trigger, '~/accept', self._on_accept,
                                callback_group=services)
        self.create_service(Trigger, '~/reset', self._on_reset, callback_group=services)
        # Steady clock: the diagnostics go on (and say what is missing) when no data and no
        # /clock arrive; they are stamped with the node's clock.
        self.create_timer(PUBLISH_PERIOD_S, self._on_timer,
                          callback_group=MutuallyExclusiveCallbackGroup(),
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        #: Nodes named as this one, itself included (0 until looked up).
        self.same_name_nodes = 0
        self._duplicate_timer = self.create_timer(
            DUPLICATE_CHECK_S, self._check_duplicate_name,
            clock=Clock(clock_type=ClockType.STEADY_TIME))
        ignored = self._params.given_ignored
        if ignored:
            more = ', …' if len(ignored) > SHOWN_IGNORED else ''
            self.get_logger().info(
                f'ignored {len(ignored)} parameters the calibration node uses and the monitor '
                f'does not ({", ".join(ignored[:SHOWN_IGNORED])}{more})')
        made = reference.made or 'at an unknown time'
        scans = ', '.join(f'{sub.topic_name} (laser {frame})' if frame else sub.topic_name
                          for frame, sub in zip(self._monitors, self._inputs.scan_subscriptions))
        accepts = f'~/accept writes into {self._session.output_directory()}' \
            if isinstance(self._session, MonitorSession) else '~/accept is refused'
        self.get_logger().info(
            f'monitoring against {reference.source} (made {made}) from {self._odom_cfg.source} '
            f'on {self._odom_sub.topic_name} and scans on {scans}; {accepts}')

    @property
    def session(self) -> MonitorSession | MonitorSet:
        """The monitor this node adapts (for tests and tools): a MonitorSet with several
        lasers."""
        return self._session

    _odom_sub = property(lambda self: self._inputs.odometry_subscription)
    _scan_sub = property(lambda self: self._inputs.scan_subscription)

    def _check_accept_directory(self, given: bool) -> None:
        """Where ~/accept writes: a ``monitor.output_directory`` it cannot use is refused
        (ValueError); the reference's directory, when unwritable, is a warning."""
        directory = self._session.output_directory()
        try:
            check_file_set_targets(directory, ())
        except CalibrationError as exc:  # OutputPathError: the reason, with the path
            if given:
                raise ValueError(f'monitor.output_directory {shown(str(directory))}: '
                                 f'{exc}') from exc
            self.get_logger().warning(f'~/accept could not write beside the reference: {exc}; '
                                      'set monitor.output_directory')

    def _log(self, level: str, message: str) -> None:
        log_to(self, level, message)

    def destroy_node(self) -> None:
        self._session.stop()
        super().destroy_node()

    def _check_duplicate_name(self) -> None:
        """Once: warn when other nodes have this one's name (both would carry out every
        ~/accept and share one /diagnostics name), as ROS does for a duplicate name."""
        self._duplicate_timer.cancel()
        self.same_name_nodes = same_name_count(self.get_node_names_and_namespaces(),
                                               self.get_name(), self.get_namespace())
        if self.same_name_nodes > 1:
            self.get_logger().warning(
                f'{self.same_name_nodes} nodes are named {self.get_fully_qualified_name()}: '
                'each carries out every ~/accept and ~/reset, and their /diagnostics share one '
                'name; give each its own name (--ros-args -r __node:=NAME) or namespace')

    # -- outputs ---------------------------------------------------------------------------
    def _on_timer(self) -> None:
        # The states before the reports: each report is of its state or newer.
        states = {frame: s.state() for frame, s in self._monitors.items()}
        inputs, problems = self._inputs.watch(frozen=False, throttle_s=LOG_THROTTLE_S)
        fqn = self.get_fully_qualified_name()
        reports = {frame: session.report(**self._laser_inputs(frame, inputs, problems))
                   for frame, session in self._monitors.items()}
        self._diagnostics_pub.publish(diagnostics_message(
            hardware_id=fqn, stamp=self.get_clock().now().to_msg(),
            reports=[(f'{fqn}: drift monitor {frame}'.rstrip(), report)
                     for frame, report in reports.items()]))
        first = next(iter(self._monitors))
        for frame, state in states.items():
            if state is not self._published[frame]:
                self._published[frame] = state
                msg = drift_array(state)
                if frame == first:
                    self._drift_pub.publish(msg)
                if frame:
                    self._frame_drift_pubs[frame].publish(msg)
            if self._alarms[frame].new(state):
                said = reports[frame].summary
                self.get_logger().warning(f'laser {frame}: {said}' if frame else said)

    def _laser_inputs(self, frame: str, inputs: dict[str, str],
                      problems: list[str]) -> dict[str, Any]:
        """A laser's report's inputs: all with one laser; with several, the odometry's and
        its own scan topic's."""
        if not frame:
            return {'inputs': inputs, 'problems': problems}
        mine = ('odometry', f'scan.{self._topics[frame]}')
        return {'inputs': {k: v for k, v in inputs.items() if k in mine},
                'problems': [p for k, p in self._inputs.problems.items() if k in mine]}

    # -- services --------------------------------------------------------------------------
    def _on_accept(self, request: Trigger.Request, response: Trigger.Response
                   ) -> Deferred | Trigger.Response:
        """Write the reference moved by the drift as a new set, in the session's thread (not
        the executor's); answered when done (see :meth:`MonitorSession.accept`)."""
        del request
        if isinstance(self._session, MonitorSet):
            response.success, response.message = False, ACCEPT_SEVERAL
            return response
        answer = Deferred()

        def done(result: AcceptResult) -> None:
            response.success, response.message = result.success, result.message
            if result.success:
                self.get_logger().info(f'~/accept: {result.message}')
            answer.complete(response)

        self._session.request_accept(done)
        return answer

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        """Start the test afresh (blocks, CUSUMs, alarms) against the current reference
        (every laser's)."""
        del request
        self._session.reset()
        response.success = True
        response.message = (f'the test starts afresh against '
                            f'{self._session.reference.source}')
        return response


def main(args: list[str] | None = None) -> int:
    """``ros2 run odom_laser_calib monitor_node``: spun as the calibration node is
    (:func:`~odom_laser_calib.ros.util.run_node`: the ``executor`` parameter, SIGINT and
    SIGTERM end it cleanly; bad parameters or a missing reference exit 2)."""
    return run_node(MonitorNode, name=MONITOR_NODE_NAME, args=args, usage=monitor_usage)


if __name__ == '__main__':
    sys.exit(main())

"""Test harness: the calibration node and a driver node in one private rclpy Context, over
real DDS. The driver publishes a simulated stream, paced at ``rate`` × real time."""
from __future__ import annotations

import contextlib
import os
import threading
import time
from typing import Any, Iterable, Iterator

import rclpy
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from std_srvs.srv import SetBool, Trigger

from dds_domain import claim_domain_id
from odom_laser_calib.ros.node import CalibrationNode
from odom_laser_calib.sim.node import StreamPublisher
from odom_laser_calib.sim.stream import ScanEvent

#: One DDS domain per test process, claimed: no other test process on the machine has it.
DOMAIN_ID = claim_domain_id()
#: Published messages the node may have not yet taken in before :meth:`Harness.play` waits.
LAG_MESSAGES = 50
#: Deadlines for discovery and for an answer or a state a test waits for [s]: generous, as
#: they cost nothing when things go fast, and a 2-core machine running two other suites can
#: take seconds for what takes milliseconds alone.
DISCOVERY_S, ANSWER_S = 60.0, 30.0
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


#: What a sourced ROS 2 install (/opt/ros/jazzy/setup.bash, colcon's install/setup.bash) puts
#: in the environment for rclpy and its libraries to load.
ROS_INSTALL_VARIABLES = ('PATH', 'PYTHONPATH', 'LD_LIBRARY_PATH', 'AMENT_PREFIX_PATH',
                         'COLCON_PREFIX_PATH', 'CMAKE_PREFIX_PATH', 'RMW_IMPLEMENTATION',
                         'ROS_DISTRO', 'ROS_VERSION', 'ROS_PYTHON_VERSION')


def node_process_env(home) -> dict[str, str]:
    """The environment of a node process: the ROS install's variables and nothing else of
    the caller's, this test process's DDS domain (localhost only), HOME and ROS_HOME under
    ``home``."""
    env = {k: os.environ[k] for k in ROS_INSTALL_VARIABLES if k in os.environ}
    env.update({'ROS_DOMAIN_ID': str(DOMAIN_ID), 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
                'HOME': str(home), 'ROS_HOME': str(home / 'ros')})
    return env

@contextlib.contextmanager
def node_from_params_file(tmp_path, replacements: dict[str, str]) -> Iterator[CalibrationNode]:
    """A CalibrationNode started as ``ros2 run … --ros-args --params-file FILE`` does, FILE
    the package's config/calibration.yaml with each ``old: new`` text replaced."""
    from repo import ROOT

    text = (ROOT / 'config' / 'calibration.yaml').read_text()
    for old, new in replacements.items():
        text = text.replace(old, new)
    params = tmp_path / 'params.yaml'
    params.write_text(text)
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID,
               args=['--ros-args', '--params-file', str(params)])
    try:
        node = CalibrationNode(context=context)
        try:
            yield node
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def node_overrides(stream, directory=None, **extra: Any) -> dict[str, Any]:
    """The node's parameters for a simulated ``stream``: its nominal wheel radius and base,
    an estimate every 2 s, ``output.directory`` when given, then ``extra``."""
    values: dict[str, Any] = {'odometry.nominal_wheel_radius': stream.nominal['wheel_radius'],
                              'odometry.nominal_wheel_base': stream.nominal['wheel_base'],
                              'estimator.update_period': 2.0}
    if directory is not None:
        values['output.directory'] = str(directory)
    values.update(extra)
    return values

class Harness:
    """``with Harness(overrides) as h: h.play(stream); h.save()`` …

    ``ros_args``: the node's own command line (``['-r', '__ns:=/robot1']``);
    ``odom_qos``: the driver's odometry QoS (a depth or a profile); ``odom_topic`` (its
    odometry or joint states, by default 'odom' or 'joint_states') and ``scan_topic``: where
    the driver publishes; ``wait_for``: the driver topics the node must have subscribed before the test
    goes on (default: the odometry and scan topics)."""

    def __init__(self, overrides: dict[str, Any], *, odometry_source: str = 'odom',
                 scan_qos: QoSProfile | None = None, publish_clock: bool = False,
                 ros_args: list[str] | None = None, odom_qos: QoSProfile | int | None = None,
                 odom_topic: str | None = None, scan_topic: str = 'scan',
                 wait_for: list[str] | None = None, node_class: type = CalibrationNode) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=DOMAIN_ID)
        self.node = node_class(
            context=self.context,
            cli_args=None if ros_args is None else ['--ros-args', *ros_args],
            parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
        self.fqn = self.node.get_fully_qualified_name()
        #: What :meth:`play` reads of the node's progress: received(), queue_capacity and
        #: worker_status().queued, as a LiveSession has them.
        self.session = self.node.session
        self.driver = Node('test_driver', context=self.context)
        kw: dict[str, Any] = {} if scan_qos is None else {'scan_qos': scan_qos}
        if odom_qos is not None:
            kw['odom_qos'] = odom_qos
        if odom_topic is not None:  # where the driver publishes its odometry source
            kw['joint_states_topic' if odometry_source == 'joint_states' else 'odom_topic'] = \
                odom_topic
        self.publisher = StreamPublisher(self.driver, odometry_source=odometry_source,
                                         publish_clock=publish_clock, scan_topic=scan_topic,
                                         **kw)
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PoseWithCovarianceStamped
        from std_msgs.msg import Float64MultiArray
        self.received: dict[str, list] = {
            'calibration': self.subscribe(Float64MultiArray, f'{self.fqn}/calibration'),
            'laser_pose': self.subscribe(PoseWithCovarianceStamped, f'{self.fqn}/laser_pose'),
            'diagnostics': self.subscribe(DiagnosticArray, '/diagnostics', 10)}
        self.params = AsyncParameterClient(self.driver, self.fqn)
        self._lost = 0  # published messages a stall of play() showed lost
        # As in main(): the node on its own SingleThreadedExecutor; the driver on another.
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.driver_executor = SingleThreadedExecutor(context=self.context)
        self.driver_executor.add_node(self.driver)
        self._spins = [threading.Thread(target=self._spin, args=(e,), daemon=True)
                       for e in (self.executor, self.driver_executor)]
        for t in self._spins:
            t.start()
        if wait_for is None:
            wait_for = [self.node._odom_sub.topic_name, self.node._scan_sub.topic_name]
        self._wait_for_discovery(wait_for)

    def subscribe(self, msg_type: type, topic: str, qos: QoSProfile | int = LATCHED) -> list:
        """Messages on ``topic`` (by the driver), collected in the returned list."""
        got: list = []
        self.driver.create_subscription(msg_type, topic, got.append, qos)
        return got

    def status(self, name: str | None = None):
        """The node's last DiagnosticStatus (or None), found by its name."""
        name = name or f'{self.fqn}: calibration'
        for msg in reversed(list(self.received['diagnostics'])):
            for status in msg.status:
                if status.name == name:
                    return status
        return None

    def values(self) -> dict[str, str]:
        status = self.status()
        return {} if status is None else {kv.key: kv.value for kv in status.values}

    def _spin(self, executor) -> None:
        try:
            executor.spin()
        except ExternalShutdownException:
            pass

    def _wait_for_discovery(self, topics: list[str], timeout_s: float = DISCOVERY_S) -> None:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if all(self.driver.count_subscribers(t) for t in topics):
                return
            time.sleep(0.05)
        raise TimeoutError(f'the calibration node never subscribed {topics}')

    def __enter__(self) -> 'Harness':
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        # The spin threads end before the nodes are destroyed: a callback still running
        # (the node's timer under load) must not publish on a destroyed publisher.
        self.executor.shutdown(timeout_sec=10.0)
        self.driver_executor.shutdown(timeout_sec=10.0)
        for t in self._spins:
            t.join(timeout=10.0)
        self.node.destroy_node()
        self.driver.destroy_node()
        rclpy.try_shutdown(context=self.context)

    # -- driving ---------------------------------------------------------------------------
    def play(self, events: Iterable, *, rate: float, keep_up: bool = True) -> int:
        """Publish events paced at ``rate`` × real time by their availability; returns count.

        ``keep_up``: before each scan, wait (a bounded time) while the node is behind: its
        ICP queue over half full, or more than ``LAG_MESSAGES`` published messages not yet
        through its callbacks. The tests check results, not the machine's speed (a loaded
        2-core machine cannot run the node at 10× real time; benchmarks/bench_node.py
        measures that): without this, a slow machine drops keyframes and fails them."""
        t0_wall = time.monotonic()
        t0_sim: int | None = None
        n = 0
        start = self._progress()
        self._lost = 0
        for event in events:
            if t0_sim is None:
                t0_sim = event.available_ns
            if keep_up and isinstance(event, ScanEvent):
                t0_wall += self._wait_for_the_node(start)
            due = t0_wall + (event.available_ns - t0_sim) * 1e-9 / rate
            delay = due - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            self.publisher.publish(event)
            n += 1
        return n

    def _progress(self) -> tuple[int, int]:
        """(messages the driver published, messages through the node's input callbacks)."""
        published = sum(v for k, v in self.publisher.counts.items() if k != 'clock')
        return published, sum(self.session.pipeline.received_counts().values())

    def _wait_for_the_node(self, start: tuple[int, int], stall_s: float = 0.5) -> float:
        """Wait while the node is behind (see :meth:`play`), counting from ``start``, and
        while it makes progress (none for ``stall_s``: messages lost, or sent where the node
        does not listen); returns the seconds waited. Messages that a stall shows lost are
        counted as such (``self._lost``), so that later scans do not wait for them again."""
        session = self.session
        half = max(1, session.pipeline.configs['worker'].queue_size // 2)
        began = last_change = time.monotonic()
        last = None
        while True:
            now = (*self._progress(), session.pipeline.status().queued)
            lag = (now[0] - start[0]) - (now[1] - start[1]) - self._lost
            if now[2] <= half and lag <= LAG_MESSAGES:
                break
            if now != last:
                last, last_change = now, time.monotonic()
            elif time.monotonic() - last_change > stall_s:
                self._lost += max(lag, 0)
                break
            time.sleep(0.002)
        return time.monotonic() - began

    # -- services and parameters -----------------------------------------------------------
    def call(self, name: str, srv_type: type, request: Any, timeout_s: float = 60.0) -> Any:
        client = self.driver.create_client(srv_type, f'{self.fqn}/{name}')
        try:
            if not client.wait_for_service(timeout_sec=DISCOVERY_S):
                raise TimeoutError(f'service {name} not available')
            future = client.call_async(request)
            return self.wait(future, timeout_s)
        finally:
            self.driver.destroy_client(client)

    def save(self) -> Trigger.Response:
        return self.call('save', Trigger, Trigger.Request())

    def freeze(self, on: bool) -> SetBool.Response:
        return self.call('freeze', SetBool, SetBool.Request(data=on))

    def reset(self) -> Trigger.Response:
        return self.call('reset', Trigger, Trigger.Request())

    def get_parameters(self, names: list[str]) -> dict[str, Any]:
        assert self.params.wait_for_services(timeout_sec=DISCOVERY_S)
        response = self.wait(self.params.get_parameters(names), ANSWER_S)
        return {n: Parameter.from_parameter_msg(
            _named(n, v)).value for n, v in zip(names, response.values)}

    def set_parameter(self, name: str, value: Any) -> bool:
        assert self.params.wait_for_services(timeout_sec=DISCOVERY_S)
        response = self.wait(self.params.set_parameters([Parameter(name, value=value)]), ANSWER_S)
        return bool(response.results[0].successful)

    @staticmethod
    def wait(future, timeout_s: float) -> Any:
        deadline = time.monotonic() + timeout_s
        while not future.done():
            if time.monotonic() > deadline:
                raise TimeoutError('no answer')
            time.sleep(0.01)
        return future.result()

    def wait_for(self, predicate, timeout_s: float = ANSWER_S) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if predicate():
                return True
            time.sleep(0.05)
        return False


def _named(name: str, value):
    from rcl_interfaces.msg import Parameter as ParameterMsg
    return ParameterMsg(name=name, value=value)

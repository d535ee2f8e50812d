"""The simulated_robot ROS 2 node with real rclpy: in-process and as a separate process.

Every test has its own rclpy Context, and this test process its own ROS_DOMAIN_ID (claimed:
test/dds_domain.py; also passed to the subprocess), so concurrent test runs do not hear each
other.
"""
from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from collections import defaultdict

from dds_domain import claim_domain_id  # noqa: E402

os.environ['ROS_DOMAIN_ID'] = str(claim_domain_id())

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import rclpy  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.exceptions import InvalidParameterValueException  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from repo import ROOT, installed_executable, param_docs
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState, LaserScan  # noqa: E402

from odom_laser_calib.sim import DEFAULT_START_NS  # noqa: E402
from odom_laser_calib.sim.node import SimulatedRobotNode  # noqa: E402

#: Share of the messages on reliable topics a subscriber must get (discovery may miss the first).
RELIABLE_SHARE = 0.9
#: Share of the best-effort scans a subscriber must get.
BEST_EFFORT_SHARE = 0.7
#: Wall-clock limit of any spin loop [s] ...
SPIN_DEADLINE_S = 8.0
#: ... and of one that waits for a process of its own to start, drive and exit [s].
SUBPROCESS_DEADLINE_S = 60.0


@pytest.fixture
def context():
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


class Listener:
    """A second node that records every message of the simulator's topics with its arrival time."""

    def __init__(self, context: Context, scans: tuple[str, ...] = ('scan',),
                 namespace: str = '') -> None:
        self.node = rclpy.create_node('sim_listener', context=context, namespace=namespace)
        self.messages: dict[str, list] = defaultdict(list)
        self.arrival_s: dict[str, list] = defaultdict(list)
        best_effort = QoSProfile(depth=200, reliability=ReliabilityPolicy.BEST_EFFORT)
        for topic, kind, qos in (('odom', Odometry, 200), ('joint_states', JointState, 200),
                                 *((scan, LaserScan, best_effort) for scan in scans),
                                 ('/clock', Clock, 200)):
            self.node.create_subscription(kind, topic, self._recorder(topic), qos)

    def _recorder(self, topic: str):
        def record(msg) -> None:
            self.messages[topic].append(msg)
            self.arrival_s[topic].append(time.monotonic())
        return record


def _stamp_ns(msg) -> int:
    stamp = msg.header.stamp if hasattr(msg, 'header') else msg.clock
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _spin(executor: SingleThreadedExecutor, done, *, drain_s: float = 0.3,
          deadline_s: float = SPIN_DEADLINE_S) -> None:
    deadline = time.monotonic() + deadline_s
    while time.monotonic() < deadline and not done():
        executor.spin_once(timeout_sec=0.02)
    drain = time.monotonic() + drain_s
    while time.monotonic() < drain:
        executor.spin_once(timeout_sec=0.02)


def _run_in_process(context: Context, overrides: dict):
    listener = Listener(context)
    sim = SimulatedRobotNode(context=context, parameter_overrides=[
        Parameter(name, value=value) for name, value in overrides.items()])
    executor = SingleThreadedExecutor(context=context)
    try:
        executor.add_node(sim)
        executor.add_node(listener.node)
        _spin(executor, lambda: sim.finished)
        return sim, listener
    finally:
        executor.shutdown()
        sim.destroy_node()
        listener.node.destroy_node()


def test_node_publishes_odometry_joint_states_scans_and_clock_at_the_requested_pace(context):
    sim, listener = _run_in_process(context, {'duration_s': 3.0, 'rate_factor': 10.0,
                                              'publish_clock': True, 'start_delay_s': 0.2, 'wait_for_subscribers': True})
    assert sim.finished
    published = sim.publisher.counts
    assert published['odom'] == published['joint_states'] == 3 * 50 + 1
    assert published['scan'] == 29
    got = listener.messages
    assert len(got['odom']) >= RELIABLE_SHARE * published['odom']
    assert len(got['joint_states']) >= RELIABLE_SHARE * published['joint_states']
    assert len(got['scan']) >= BEST_EFFORT_SHARE * published['scan']
    assert len(got['/clock']) >= RELIABLE_SHARE * published['clock']
    for topic in ('odom', 'joint_states', 'scan', '/clock'):
        stamps = np.array([_stamp_ns(m) for m in got[topic]])
        assert np.all(np.diff(stamps) > 0), topic
        assert DEFAULT_START_NS <= stamps[0] < DEFAULT_START_NS + 4_000_000_000
    odom = got['odom'][-1]
    assert (odom.header.frame_id, odom.child_frame_id) == ('odom', 'base_link')
    q = odom.pose.pose.orientation
    assert math.hypot(q.z, q.w) == pytest.approx(1.0) and q.x == q.y == 0.0
    assert list(got['joint_states'][-1].name) == ['left_wheel_joint', 'right_wheel_joint']
    scan = got['scan'][0]
    assert scan.header.frame_id == 'laser' and len(scan.ranges) == 360
    assert scan.angle_increment == pytest.approx(2 * math.pi / 360, rel=1e-6)
    assert scan.time_increment == pytest.approx(0.1 / 360, rel=1e-6)
    assert scan.angle_max == pytest.approx(scan.angle_min + 359 * scan.angle_increment, rel=1e-6)
    ranges = np.concatenate([np.asarray(m.ranges) for m in got['scan']])
    assert np.isnan(ranges).any() and np.isinf(ranges).any() and (ranges == 0.0).any()
    # The clock runs ahead of (or with) every stamp, so sim-time consumers can use the data.
    assert _stamp_ns(got['/clock'][-1]) >= _stamp_ns(got['scan'][-1])
    # 3 s of simulated time at 10x: about 0.3 s of wall time between first and last odometry.
    wall_s = listener.arrival_s['odom'][-1] - listener.arrival_s['odom'][0]
    assert 0.2 < wall_s < 1.0


def test_three_lasers_publish_on_their_topics_namespaced_and_remapped(context):
    """lasers 3: scan, scan_rear and scan_top, relative names (here in namespace /r1, scan_top
    remapped to top/scan), each in its frame with its beams; the drive waits for all three."""
    listener = Listener(context, scans=('scan', 'scan_rear', 'top/scan'), namespace='r1')
    sim = SimulatedRobotNode(context=context, namespace='r1', cli_args=[
        '--ros-args', '-r', 'scan_top:=top/scan'], parameter_overrides=[
        Parameter('duration_s', value=2.0), Parameter('rate_factor', value=10.0),
        Parameter('start_delay_s', value=0.0), Parameter('wait_for_subscribers', value=True),
        Parameter('lasers', value=3)])
    executor = SingleThreadedExecutor(context=context)
    try:
        executor.add_node(sim)
        executor.add_node(listener.node)
        _spin(executor, lambda: sim.finished)
    finally:
        executor.shutdown()
        sim.destroy_node()
        listener.node.destroy_node()
    assert sim.finished
    published = sim.publisher.counts
    # Sweeps whose last beam fired within 2 s: 10 Hz, 15 Hz (811 beams), 12 Hz (720).
    assert (published['scan'], published['scan_rear'], published['scan_top']) == (19, 29, 23)
    for topic, key, frame, beams in (('scan', 'scan', 'laser', 360),
                                     ('scan_rear', 'scan_rear', 'laser_rear', 811),
                                     ('top/scan', 'scan_top', 'laser_top', 720)):
        got = listener.messages[topic]
        assert len(got) >= BEST_EFFORT_SHARE * published[key], topic
        assert {(m.header.frame_id, len(m.ranges)) for m in got} == {(frame, beams)}, topic


def test_the_drive_waits_for_its_subscribers(context):
    """wait_for_subscribers: nothing is published, and the drive's time does not run, until
    every topic has a subscriber; then the whole drive comes out."""
    sim = SimulatedRobotNode(context=context, parameter_overrides=[
        Parameter('duration_s', value=1.0), Parameter('rate_factor', value=10.0),
        Parameter('start_delay_s', value=0.0), Parameter('wait_for_subscribers', value=True),
        Parameter('odometry_source', value='odom')])
    executor = SingleThreadedExecutor(context=context)
    listener = None
    try:
        executor.add_node(sim)
        _spin(executor, lambda: False, drain_s=0.0, deadline_s=0.5)  # 5 drives' worth of time
        assert sum(sim.publisher.counts.values()) == 0 and not sim.finished
        listener = Listener(context)
        executor.add_node(listener.node)
        _spin(executor, lambda: sim.finished)
        assert sim.finished and sim.publisher.counts['odom'] == 51
        assert len(listener.messages['odom']) >= RELIABLE_SHARE * 51
    finally:
        executor.shutdown()
        sim.destroy_node()
        if listener is not None:
            listener.node.destroy_node()


def test_joint_states_only_reliable_scans_as_fast_as_possible(context):
    sim, listener = _run_in_process(context, {
        'duration_s': 2.0, 'rate_factor': 0.0, 'odometry_source': 'joint_states',
        'scan_reliable': True, 'start_delay_s': 0.2, 'wait_for_subscribers': True, 'seed': 7, 'scan_beams': 720})
    published = sim.publisher.counts
    assert published['odom'] == 0 and published['clock'] == 0
    assert not listener.messages['odom'] and not listener.messages['/clock']
    assert len(listener.messages['joint_states']) >= RELIABLE_SHARE * published['joint_states']
    assert len(listener.messages['scan']) >= RELIABLE_SHARE * published['scan']
    assert len(listener.messages['scan'][0].ranges) == 720


@pytest.mark.parametrize('name, value, error', [
    ('odometry_source', 'wheels', ValueError),
    ('scan_beams', 1, InvalidParameterValueException),
    ('rate_factor', -1.0, InvalidParameterValueException),
    ('command_min_s', 5.0, ValueError),
    ('lasers', 4, InvalidParameterValueException),
])
def test_bad_parameters_are_rejected_with_the_parameter_named(context, name, value, error):
    with pytest.raises(error, match=name):
        SimulatedRobotNode(context=context, parameter_overrides=[Parameter(name, value=value)])


@pytest.mark.parametrize('name, value, expected', [
    ('true_wheel_base', 0.3, r'true_wheel_base \(did you mean true_wheel_base_m'),
    ('duration', 2.0, r'duration \(did you mean duration_s'),
    ('duration_s', 'long', r'duration_s must be a number'),
    ('scan_beams', 360.0, r'scan_beams must be an integer'),
    ('publish_clock', 1, r'publish_clock must be true or false'),
])
def test_unknown_names_and_wrong_types_are_refused_as_the_calibration_node_does(
        context, name, value, expected):
    """The same messages as build_configs and the calibration node: rclpy alone starts on
    the default for an unknown name, and refuses an int for a float."""
    with pytest.raises(ValueError, match=expected):
        SimulatedRobotNode(context=context, parameter_overrides=[Parameter(name, value=value)])


def test_an_int_is_taken_for_a_float_parameter(context):
    sim = SimulatedRobotNode(context=context, parameter_overrides=[
        Parameter('duration_s', value=2), Parameter('true_wheel_base_m', value=1)])
    try:
        assert sim.get_parameter('duration_s').value == 2.0 and sim.duration_s == 2.0
        assert type(sim.get_parameter('duration_s').value) is float
        assert sim.config.true_wheel_base_m == 1.0
        assert type(sim.config.true_wheel_base_m) is float
    finally:
        sim.destroy_node()


def test_the_docs_table_of_the_simulated_robot_is_what_the_generator_writes():
    """doc/simulator.md's table, from the specs (scripts/gen_param_docs.py write)."""
    path, text = next(iter(param_docs().expected(('sim',)).items()))
    assert (ROOT / path).read_text() == text, \
        f'{path} is not what scripts/gen_param_docs.py writes: run it with "write"'


def _simulated_robot_command() -> list[str]:
    installed = installed_executable('simulated_robot')
    if installed is not None:
        return [str(installed)]
    return [sys.executable, '-m', 'odom_laser_calib.sim.node']


def test_executable_publishes_and_exits(context, tmp_path):
    listener = Listener(context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(listener.node)
    env = dict(os.environ, ROS_LOG_DIR=str(tmp_path), PYTHONUNBUFFERED='1')
    proc = subprocess.Popen(_simulated_robot_command() + [
        '--ros-args', '-p', 'duration_s:=2.0', '-p', 'rate_factor:=4.0',
        '-p', 'wait_for_subscribers:=true'],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        # A process of its own: its start-up (imports, DDS discovery) takes seconds on a
        # loaded machine; it starts driving once this listener is connected.
        _spin(executor, lambda: proc.poll() is not None, deadline_s=SUBPROCESS_DEADLINE_S)
        output, _ = proc.communicate(timeout=5.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        executor.shutdown()
        listener.node.destroy_node()
    assert proc.returncode == 0, output
    assert 'finished 2.0 s' in output
    got = listener.messages
    assert len(got['odom']) >= RELIABLE_SHARE * 101
    assert len(got['joint_states']) >= RELIABLE_SHARE * 101
    assert len(got['scan']) >= BEST_EFFORT_SHARE * 19
    assert got['scan'][0].header.frame_id == 'laser'

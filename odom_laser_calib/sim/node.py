"""ROS 2 node ``simulated_robot``: publishes a simulated teleop drive with known ground truth.

Topics (stamps are simulated time, starting at ``start_ns``, not the wall clock):

- ``odom`` (nav_msgs/Odometry, ``odom`` → ``base_link``): the robot's own odometry, integrated
  with the *nominal* wheel radius and base from quantised encoders (with wheel slip);
- ``joint_states`` (sensor_msgs/JointState): the same encoder readings as wheel angles;
- ``scan`` (sensor_msgs/LaserScan, sensor-data QoS unless ``scan_reliable``), each published
  when its last beam has fired; with ``lasers`` 2 or 3 also ``scan_rear`` and ``scan_top``
  (the presets of :func:`~odom_laser_calib.sim.config.with_lasers`; the same QoS), each in its
  laser's frame;
- ``/clock`` (rosgraph_msgs/Clock) when ``publish_clock`` is true.

Events are paced by the wall clock: ``rate_factor`` simulated seconds per wall second (0 = as
fast as possible). Every :class:`~odom_laser_calib.sim.SimConfig` field is a read-only
parameter of the same name, with its description, unit and range (:data:`SIM_PARAMETERS`),
besides the node's own (:data:`NODE_PARAMETERS`); unknown names and wrong types are refused
as the calibration node refuses them. :class:`StreamPublisher` publishes single events from
any node (tests pace it themselves); the ``*_message`` functions build the messages.
"""
from __future__ import annotations

import array
import math
import sys
import time
from typing import Any, Iterator, Sequence

import numpy as np
from builtin_interfaces.msg import Time
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState, LaserScan

from odom_laser_calib.matching.scan import LaserScanData
from odom_laser_calib.ros.util import descriptor, run_node
from odom_laser_calib.sim import (
    DEFAULT_START_NS,
    Event,
    JointEvent,
    OdomEvent,
    ScanEvent,
    SimConfig,
    iter_events,
)
from odom_laser_calib.parameters import STANDARD_PARAMETERS, ParamSpec, check_values
from odom_laser_calib.sim.config import (
    MAIN_SCAN_TOPIC,
    POSE_COVARIANCE_DIAG,
    PRESET_LASERS,
    SIM_PARAMETERS,
    TWIST_COVARIANCE_DIAG,
    with_lasers,
)

NODE_NAME = 'simulated_robot'
ODOMETRY_SOURCES = ('odom', 'joint_states', 'both')
#: Period of the pacing timer [s] (steady clock).
PACING_PERIOD_S = 0.005
#: Wall time one timer callback may spend publishing before yielding to the executor [s].
CALLBACK_BUDGET_S = 0.02
#: Depth of the reliable odometry and joint-state publishers.
ODOM_QOS_DEPTH = 100
#: Odometry pose covariance diagonal (x, y, z, roll, pitch, yaw): planar, z/roll/pitch unused.

#: The node's own parameters (besides SimConfig's, :data:`SIM_PARAMETERS`), all read-only.
NODE_PARAMETERS: tuple[ParamSpec, ...] = (
    ParamSpec('duration_s', 60.0, 'Simulated time to publish', 's', 0.01, 1.0e7),
    ParamSpec('rate_factor', 1.0, 'Simulated seconds per wall second (1 = real time, 0 = as '
              'fast as possible)', '', 0.0, 1000.0),
    ParamSpec('odometry_source', 'both', 'Which odometry to publish', choices=ODOMETRY_SOURCES),
    ParamSpec('publish_clock', False, 'Publish the simulated time on /clock'),
    ParamSpec('scan_reliable', False, 'Publish scans with reliable QoS (default: sensor-data, '
              'best effort)'),
    ParamSpec('odom_best_effort', False, 'Publish odometry and joint states best effort (as '
              'some drivers do; default: reliable)'),
    ParamSpec('start_delay_s', 1.0, 'Wall time to wait before the first message, for '
              'subscribers to connect', 's', 0.0, 600.0),
    ParamSpec('wait_for_subscribers', False, 'After start_delay_s, start the drive only once '
              'every topic published has a subscriber'),
    ParamSpec('keep_alive', False, 'Keep the node running after the last message (default: '
              'exit)'),
    ParamSpec('start_ns', DEFAULT_START_NS, 'Stamp of the first odometry message', 'ns', 0,
              2**63 - 1),
    ParamSpec('lasers', 1, 'Lasers on the robot: 1 the main one (scan); 2 adds a rear 270° '
              'scanner at 15 Hz (scan_rear, frame laser_rear); 3 also a 360° one at 12 Hz '
              '(scan_top, frame laser_top)', '', 1, 1 + len(PRESET_LASERS)),
)
#: Where the unknown-name message sends a user for the valid names.
PARAMETERS_HINT = 'doc/simulator.md lists them all'


# --- messages ---
def time_message(stamp_ns: int) -> Time:
    """builtin_interfaces/Time of an integer-nanosecond stamp."""
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def odometry_message(event: OdomEvent, *, frame_id: str = 'odom',
                     child_frame_id: str = 'base_link') -> Odometry:
    """nav_msgs/Odometry: planar pose (yaw as a quaternion about z) and twist (v, ω) in the child frame."""
    msg = Odometry()
    msg.header.stamp = time_message(event.stamp_ns)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    x, y, yaw = event.pose
    msg.pose.pose.position.x, msg.pose.pose.position.y = float(x), float(y)
    msg.pose.pose.orientation.z = math.sin(0.5 * yaw)
    msg.pose.pose.orientation.w = math.cos(0.5 * yaw)
    msg.pose.covariance = np.diag(POSE_COVARIANCE_DIAG).reshape(-1)
    msg.twist.twist.linear.x, msg.twist.twist.angular.z = float(event.twist[0]), float(event.twist[1])
    msg.twist.covariance = np.diag(TWIST_COVARIANCE_DIAG).reshape(-1)
    return msg


def joint_state_message(event: JointEvent, *, joint_names: Sequence[str] = ('left_wheel_joint',
                                                                             'right_wheel_joint')
                        ) -> JointState:
    """sensor_msgs/JointState of the two wheels (left, right): angle [rad] and speed [rad/s]."""
    msg = JointState()
    msg.header.stamp = time_message(event.stamp_ns)
    msg.name = list(joint_names)
    msg.position = [float(v) for v in event.positions_rad]
    msg.velocity = [float(v) for v in event.velocities_rad_s]
    return msg


def laser_scan_message(scan: LaserScanData) -> LaserScan:
    """sensor_msgs/LaserScan with the fields of ``scan`` (ranges as float32, no intensities)."""
    msg = LaserScan()
    msg.header.stamp = time_message(scan.stamp_ns)
    msg.header.frame_id = scan.frame_id
    msg.angle_min = float(scan.angle_min_rad)
    msg.angle_increment = float(scan.angle_increment_rad)
    msg.angle_max = float(scan.angle_min_rad + (scan.n_beams - 1) * scan.angle_increment_rad)
    msg.time_increment = float(scan.time_increment_s)
    msg.scan_time = float(scan.scan_time_s)
    msg.range_min = float(scan.range_min_m)
    msg.range_max = float(scan.range_max_m)
    msg.ranges = array.array('f', scan.ranges_m.astype(np.float32).tobytes())
    return msg


def clock_message(stamp_ns: int) -> ClockMsg:
    return ClockMsg(clock=time_message(stamp_ns))


class StreamPublisher:
    """Publishes simulator events on a node's topics; the caller decides when (pacing).

    ``odometry_source`` selects 'odom', 'joint_states' or 'both'. ``scan_qos`` defaults to the
    sensor-data profile (best effort). The main laser's scans go to ``scan_topic``, those of
    each of ``names.extra_lasers`` to its SimLaser.topic made relative (no leading '/'), so
    remapping and namespaces apply to them as to ``scan``. With ``publish_clock`` each event
    whose availability time is later than the last clock published is preceded by a /clock
    message at that time.
    """

    def __init__(self, node: Node, *, odometry_source: str = 'both',
                 scan_qos: QoSProfile = qos_profile_sensor_data,
                 odom_qos: QoSProfile | int = ODOM_QOS_DEPTH, publish_clock: bool = False,
                 names: SimConfig = SimConfig(), odom_topic: str = 'odom',
                 joint_states_topic: str = 'joint_states', scan_topic: str = 'scan') -> None:
        if odometry_source not in ODOMETRY_SOURCES:
            raise ValueError(f'odometry_source must be one of {ODOMETRY_SOURCES}, got {odometry_source!r}')
        self._names = names
        self._odom = (node.create_publisher(Odometry, odom_topic, odom_qos)
                      if odometry_source in ('odom', 'both') else None)
        self._joints = (node.create_publisher(JointState, joint_states_topic, odom_qos)
                        if odometry_source in ('joint_states', 'both') else None)
        #: Event topic -> (LaserScan publisher, key of counts).
        self._scans = {MAIN_SCAN_TOPIC: (node.create_publisher(LaserScan, scan_topic, scan_qos),
                                         'scan')}
        for extra in names.extra_lasers:
            relative = extra.topic.lstrip('/')
            self._scans[extra.topic] = (node.create_publisher(LaserScan, relative, scan_qos),
                                        relative)
        self._clock = node.create_publisher(ClockMsg, '/clock', 10) if publish_clock else None
        self._last_clock_ns = -1
        #: Messages published per topic kind (an extra laser's: by its relative topic).
        self.counts = {'odom': 0, 'joint_states': 0, 'scan': 0, 'clock': 0,
                       **{key: 0 for _, key in self._scans.values()}}

    def publish(self, event: Event) -> None:
        """Publish one event (and the clock before it, if enabled)."""
        if self._clock is not None and event.available_ns > self._last_clock_ns:
            self._clock.publish(clock_message(event.available_ns))
            self._last_clock_ns = event.available_ns
            self.counts['clock'] += 1
        if isinstance(event, OdomEvent):
            if self._odom is not None:
                self._odom.publish(odometry_message(event, frame_id=self._names.odom_frame_id,
                                                    child_frame_id=self._names.base_frame_id))
                self.counts['odom'] += 1
        elif isinstance(event, JointEvent):
            if self._joints is not None:
                self._joints.publish(joint_state_message(
                    event, joint_names=(self._names.left_wheel_joint, self._names.right_wheel_joint)))
                self.counts['joint_states'] += 1
        elif isinstance(event, ScanEvent):
            if event.topic not in self._scans:
                raise ValueError(f'a scan on {event.topic}, the topic of no laser of names '
                                 f'(SimConfig.extra_lasers)')
            publisher, key = self._scans[event.topic]
            publisher.publish(laser_scan_message(event.scan))
            self.counts[key] += 1
        else:
            raise TypeError(f'not a simulator event: {event!r}')

    def _publishers(self) -> list[Any]:
        return [pub for pub in (self._odom, self._joints, self._clock) if pub is not None] + \
            [pub for pub, _ in self._scans.values()]

    def subscribed(self) -> bool:
        """Whether every topic published (odometry, scans, /clock) has a subscriber."""
        return all(pub.get_subscription_count() > 0 for pub in self._publishers())

    def destroy(self, node: Node) -> None:
        for pub in self._publishers():
            node.destroy_publisher(pub)


# --- the node ---
class SimulatedRobotNode(Node):
    """Publishes :func:`odom_laser_calib.sim.iter_events` paced by the wall clock.

    ``finished`` becomes true after the last event (then the node exits unless ``keep_alive``).
    Keyword arguments go to ``rclpy.node.Node`` (e.g. ``context``, ``parameter_overrides``).
    """

    def __init__(self, **node_kwargs: Any) -> None:
        node_kwargs['automatically_declare_parameters_from_overrides'] = True  # _declare()
        super().__init__(NODE_NAME, **node_kwargs)
        p = self._declare()
        self.config = with_lasers(SimConfig(**{s.name: p[s.name] for s in SIM_PARAMETERS}),
                                  int(p['lasers']))
        self.duration_s = float(p['duration_s'])
        self.rate_factor = float(p['rate_factor'])
        self.keep_alive = bool(p['keep_alive'])
        self.wait_for_subscribers = bool(p['wait_for_subscribers'])
        self.start_ns = int(p['start_ns'])
        scan_qos = QoSProfile(depth=10) if p['scan_reliable'] else qos_profile_sensor_data
        odom_qos = qos_profile_sensor_data if p['odom_best_effort'] else ODOM_QOS_DEPTH
        self.publisher = StreamPublisher(self, odometry_source=p['odometry_source'], scan_qos=scan_qos,
                                         odom_qos=odom_qos, publish_clock=bool(p['publish_clock']),
                                         names=self.config)
        self._events: Iterator[Event] = iter_events(self.duration_s, self.config, start_ns=self.start_ns)
        self._pending: Event | None = None
        self._wall_start_s = time.monotonic() + float(p['start_delay_s'])
        self.finished = False
        self._timer = self.create_timer(PACING_PERIOD_S, self._on_timer,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        truth = ', '.join(f'{k}={v:.4f}' for k, v in self.config.truth().items())
        self.get_logger().info(
            f'simulating {self.duration_s:.1f} s at rate_factor {self.rate_factor:g} '
            f'(seed {self.config.seed}); truth: {truth}; nominal: r={self.config.nominal_wheel_radius_m}, '
            f'b={self.config.nominal_wheel_base_m}')
        if self.config.extra_lasers:
            self.get_logger().info('lasers: ' + '; '.join(
                f'{frame} on {pose["topic"].lstrip("/")}: x={pose["laser_x"]:.4f}, '
                f'y={pose["laser_y"]:.4f}, yaw={pose["laser_yaw"]:.4f}'
                for frame, pose in self.config.laser_truths().items()))

    def _declare(self) -> dict[str, Any]:
        """Declare every parameter with its spec's descriptor; their values by name. Given
        values (params files, -p, parameter_overrides) are checked first as build_configs
        checks the calibration node's: ValueError for an unknown name (naming the closest
        valid ones) or a wrong type (an int is taken for a float); rclpy checks the ranges.
        rclpy (7.1) has no public accessor for the given values: the node is made with
        ``automatically_declare_parameters_from_overrides``, so they are the declared ones
        (less rclpy's own), undeclared here to be declared with their descriptors."""
        given = {name: self.get_parameter(name).value
                 for name in set(self.list_parameters([], 0).names) - STANDARD_PARAMETERS}
        for name in given:
            self.undeclare_parameter(name)
        specs = SIM_PARAMETERS + NODE_PARAMETERS
        checked = check_values(given, specs, node=self.get_fully_qualified_name(),
                               hint=PARAMETERS_HINT, ranges=False)
        return {s.name: self.declare_parameter(s.name, checked.get(s.name, s.default),
                                               descriptor(s), ignore_override=True).value
                for s in specs}

    def _on_timer(self) -> None:
        if self.finished:
            return
        now_s = time.monotonic()
        if now_s < self._wall_start_s:
            return
        if self.wait_for_subscribers:
            if not self.publisher.subscribed():
                self._wall_start_s = now_s  # the drive's time starts when they are there
                return
            self.wait_for_subscribers = False
            self.get_logger().info('subscribers connected: the drive starts')
        if self.rate_factor > 0.0:
            sim_now_ns = self.start_ns + int((now_s - self._wall_start_s) * self.rate_factor * 1e9)
        else:
            sim_now_ns = 2**63 - 1
        deadline_s = now_s + CALLBACK_BUDGET_S  # the rest waits for the next tick
        while True:
            if self._pending is None:
                self._pending = next(self._events, None)
                if self._pending is None:
                    self._finish()
                    return
            if self._pending.available_ns > sim_now_ns:
                return
            self.publisher.publish(self._pending)
            self._pending = None
            if time.monotonic() > deadline_s:
                return

    def _finish(self) -> None:
        self.finished = True
        self._timer.cancel()
        counts = ', '.join(f'{k} {v}' for k, v in self.publisher.counts.items())
        self.get_logger().info(f'finished {self.duration_s:.1f} s of simulated driving; published {counts}'
                               + ('; keeping alive' if self.keep_alive else ''))


def main(args: list[str] | None = None) -> int:
    """Run the node until the drive is published (or forever with ``keep_alive``)."""
    return run_node(SimulatedRobotNode, name=NODE_NAME, args=args,
                    done=lambda node: not node.keep_alive and node.finished)


if __name__ == '__main__':
    sys.exit(main())

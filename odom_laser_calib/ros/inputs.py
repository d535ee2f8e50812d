"""Both nodes' inputs (:class:`NodeInputs`): the scan and odometry (or joint states)
subscriptions, each message handed to the session, and the watch over them (the facts of each
stream read from the ROS graph, for :mod:`odom_laser_calib.ros.input_watch`); and the log the
pipeline writes to (warnings throttled per text).

The subscriptions take rclpy's messages: at 40 Hz x 1081-beam scans and 100 Hz odometry the
node takes 0.7 % of a core more than when it read the serialised bytes itself (4.1 % against
3.4 %, medians of seven 60 s runs each, benchmarks/bench_node.py --dds-seconds 60): not worth
a CDR reader of its own. A message the rmw cannot deserialise never reaches a callback: it is
dropped unseen, so it cannot be counted; a stream of only such messages shows as silent.
"""
from __future__ import annotations

import dataclasses
import math
import time
from collections import Counter
from dataclasses import dataclass
from typing import Any, Callable, Sequence

from nav_msgs.msg import Odometry
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import JointState, LaserScan

from odom_laser_calib.ros.input_watch import (
    BEST_EFFORT,
    RELIABLE,
    Publisher,
    StreamFacts,
    describe_stream,
    stream_problem,
)

#: Odometry messages the subscription buffers while the node is busy (10 s at 100 Hz).
ODOMETRY_QUEUE_DEPTH = 1000
#: Sensor-data QoS (best effort, so best-effort drivers are received) with room for a few
#: seconds of scans at 40 Hz while the node is busy; the default depth 5 loses scans then.
SCAN_QOS = QoSProfile(depth=100, reliability=qos_profile_sensor_data.reliability,
                      durability=qos_profile_sensor_data.durability,
                      history=qos_profile_sensor_data.history)
#: Repeated warnings are logged at most this often [s].
LOG_THROTTLE_S = 5.0


def log_to(node: Node, level: str, message: str) -> None:
    """The pipeline's and the session's log: warnings throttled per message text (data
    can repeat a fault at the scan rate)."""
    logger = node.get_logger()
    if level == 'warn':
        logger.warning(message, throttle_duration_sec=LOG_THROTTLE_S)
    elif level == 'error':
        logger.error(message)
    else:
        logger.info(message)


@dataclass(frozen=True)
class StreamKind:
    """``what``: how the user calls it; ``type_name``: the ROS message type; ``name``: the
    node's own topic name; ``launch_argument``: the launch file's argument for it."""

    what: str
    type_name: str
    name: str
    launch_argument: str


KINDS = {
    'odom': StreamKind('odometry', 'nav_msgs/msg/Odometry', 'odom', 'odom_topic'),
    'joint_states': StreamKind('joint states', 'sensor_msgs/msg/JointState', 'joint_states',
                               'joint_states_topic'),
    'scan': StreamKind('scans', 'sensor_msgs/msg/LaserScan', 'scan', 'scan_topic'),
}
#: The other odometry source, and the odometry.source value that reads it.
ALTERNATIVE_SOURCE = {'odom': 'joint_states', 'joint_states': 'odom'}


def reliability_name(policy: ReliabilityPolicy) -> str:
    """'reliable' or 'best_effort' (input_watch's RELIABLE, BEST_EFFORT), as rclpy names them."""
    return str(policy.name).lower()


def publishers(node: Node, topic: str) -> tuple[Publisher, ...]:
    """The publishers on a resolved topic with their reliability."""
    out = []
    for info in node.get_publishers_info_by_topic(topic):
        ns = info.node_namespace.rstrip('/')
        out.append(Publisher(node=f'{ns}/{info.node_name}',
                             reliability=reliability_name(info.qos_profile.reliability)))
    return tuple(out)


def topics_of_type(topics: list[tuple[str, list[str]]], type_name: str) -> tuple[str, ...]:
    """The names among ``topics`` (``node.get_topic_names_and_types()``) of that type."""
    return tuple(sorted(name for name, types in topics if type_name in types))


def stream_facts(node: Node, *, kind_key: str, topic: str, reliability: str, received: int,
                 silent_s: float, with_graph: bool) -> StreamFacts:
    """What is known of one stream; ``with_graph`` also looks up the topics of the same type
    and the other odometry source (only worth it when the stream is missing)."""
    kind = KINDS[kind_key]
    same: tuple[str, ...] = ()
    alternative = ''
    if with_graph:
        topics = node.get_topic_names_and_types()
        same = topics_of_type(topics, kind.type_name)
        other = ALTERNATIVE_SOURCE.get(kind_key)
        if other is not None:
            found = topics_of_type(topics, KINDS[other].type_name)
            if found:
                alternative = (f'set odometry.source {other} to read '
                               f'{KINDS[other].type_name} ({", ".join(found[:3])})')
    return StreamFacts(what=kind.what,
                       topic=topic, type_name=kind.type_name, remap_from=kind.name,
                       launch_argument=kind.launch_argument,
                       subscription_reliability=reliability,
                       publishers=publishers(node, topic), received=received,
                       silent_s=silent_s, same_type_topics=same, alternative=alternative)


class NodeInputs:
    """The inputs of both nodes, in one callback group: scans on each of ``scan_topics``
    (relative names, remappable; ``scan`` by default), each scan handed on with its
    configured topic name when there are several; odometry on
    ``odom`` (nav_msgs/Odometry) or ``joint_states`` (sensor_msgs/JointState) as ``source``
    (odometry.source) says, reliable or best effort as ``mode`` (odometry.reliability; 'auto'
    subscribes best effort once a best-effort odometry publisher appears: a reliable
    subscription never receives from one). Each message goes to ``session``'s
    ``add_odometry_message``, ``add_joint_state_message`` or ``add_scan_message``, a problem
    it reports to a throttled warning; ``on_pose(frame_id, pose)`` gets each odometry pose
    the session accepted. :meth:`watch` says whether each input arrives;
    :attr:`latest_scan` is the first scan topic's last scan."""

    def __init__(self, node: Node, session: Any, *, source: str, mode: str, timeout_s: float,
                 on_pose: Callable[[str, tuple], None] | None = None,
                 scan_topics: Sequence[str] = ('scan',)) -> None:
        self._node, self._session, self._on_pose = node, session, on_pose
        self._source, self._mode, self._timeout_s = source, mode, timeout_s
        self._group = MutuallyExclusiveCallbackGroup()
        self.latest_scan: LaserScan | None = None
        self.scan_topics = tuple(scan_topics)
        #: Scans through each topic's callback (several topics; the pipeline counts one).
        self._scans_received: Counter[str] = Counter()
        self.scan_subscriptions = [node.create_subscription(
            LaserScan, topic, self._scan_callback(topic), SCAN_QOS, callback_group=self._group)
            for topic in self.scan_topics]
        self.reliability = BEST_EFFORT if mode == 'best_effort' else RELIABLE
        self.odometry_subscription = self._subscribe_odometry(self.reliability)
        self._started_s = time.monotonic()
        self._last_arrival_s: dict[str, float] = {}
        self._warned_at: dict[str, float] = {}
        #: The last :meth:`watch`'s problem of each input that has one, by stream
        #: ('odometry', 'scan' or 'scan.<topic>').
        self.problems: dict[str, str] = {}

    @property
    def scan_subscription(self) -> Any:
        """The first scan topic's subscription."""
        return self.scan_subscriptions[0]

    def _scan_callback(self, topic: str) -> Callable[[LaserScan], None]:
        if len(self.scan_topics) == 1:
            return self.take_scan
        return lambda msg: self.take_scan(msg, topic)

    def _subscribe_odometry(self, reliability: str) -> Any:
        qos = QoSProfile(depth=ODOMETRY_QUEUE_DEPTH, reliability=(
            ReliabilityPolicy.BEST_EFFORT if reliability == BEST_EFFORT
            else ReliabilityPolicy.RELIABLE))
        if self._source == 'odom':
            return self._node.create_subscription(Odometry, 'odom', self.take_odometry, qos,
                                                  callback_group=self._group)
        return self._node.create_subscription(JointState, 'joint_states',
                                              self.take_joint_states, qos,
                                              callback_group=self._group)

    def take_odometry(self, msg: Odometry) -> None:
        self._last_arrival_s['odometry'] = time.monotonic()
        problem, pose = self._session.add_odometry_message(msg)
        if pose is not None and self._on_pose is not None:
            self._on_pose(str(msg.header.frame_id), pose)
        self._warn(problem)

    def take_joint_states(self, msg: JointState) -> None:
        self._last_arrival_s['odometry'] = time.monotonic()
        self._warn(self._session.add_joint_state_message(msg))

    def take_scan(self, msg: LaserScan, topic: str = '') -> None:
        """A scan of the one scan topic, or of ``topic`` (one of several)."""
        if not topic:
            self._last_arrival_s['scan'] = time.monotonic()
            self.latest_scan = msg
            self._warn(self._session.add_scan_message(msg))
            return
        self._last_arrival_s[f'scan.{topic}'] = time.monotonic()
        self._scans_received[topic] += 1
        if topic == self.scan_topics[0]:
            self.latest_scan = msg
        self._warn(self._session.add_scan_message(msg, topic))

    def _warn(self, problem: str) -> None:
        if problem:
            self._node.get_logger().warning(problem, throttle_duration_sec=LOG_THROTTLE_S)

    def warn_throttled(self, key: str, message: str, period_s: float) -> None:
        now = time.monotonic()
        if now - self._warned_at.get(key, -math.inf) >= period_s:
            self._warned_at[key] = now
            self._node.get_logger().warning(message)

    def watch(self, *, frozen: bool, throttle_s: float) -> tuple[dict[str, str], list[str]]:
        """Status lines and problems of the needed inputs ('' problems while ``frozen``);
        warns (throttled) about each missing one."""
        received = self._session.pipeline.received_counts()
        now = time.monotonic()
        descriptions, problems, by_stream = {}, [], {}
        for stream, kind, subscription, count, name in self._streams(received):
            silent = now - self._last_arrival_s.get(stream, self._started_s)
            reliability = self.reliability if stream == 'odometry' else BEST_EFFORT
            facts = stream_facts(self._node, kind_key=kind, topic=subscription.topic_name,
                                 reliability=reliability, received=count, silent_s=silent,
                                 with_graph=silent >= self._timeout_s)
            if stream == 'odometry' and self._maybe_accept_best_effort(facts):
                continue
            if name != kind:  # a scan topic of another name: remapped by it, not launched
                facts = dataclasses.replace(facts, remap_from=name, launch_argument='')
            if kind == 'scan' and len(self.scan_topics) > 1:  # not the other lasers' topics
                mine = {sub.topic_name for sub in self.scan_subscriptions}
                facts = dataclasses.replace(facts, same_type_topics=tuple(
                    t for t in facts.same_type_topics if t not in mine))
            descriptions[stream] = describe_stream(facts)
            problem = '' if frozen else stream_problem(facts, timeout_s=self._timeout_s)
            if problem:
                problems.append(problem)
                by_stream[stream] = problem
                self.warn_throttled(f'input.{stream}', problem, throttle_s)
        self.problems = by_stream
        return descriptions, problems

    def _streams(self, received: dict[str, int]) -> list[tuple[str, str, Any, int, str]]:
        """(stream, kind, subscription, messages received, the node's topic name) of each
        input: 'odometry', then 'scan', or 'scan.<topic>' for each of several scan topics."""
        kind = self._source
        out = [('odometry', kind, self.odometry_subscription,
                received.get('joint_states' if kind == 'joint_states' else 'odometry', 0), kind)]
        if len(self.scan_topics) == 1:
            return out + [('scan', 'scan', self.scan_subscription, received.get('scan', 0),
                           self.scan_topics[0])]
        return out + [(f'scan.{t}', 'scan', sub, self._scans_received[t], t)
                      for t, sub in zip(self.scan_topics, self.scan_subscriptions)]

    def _maybe_accept_best_effort(self, facts: StreamFacts) -> bool:
        if self._mode != 'auto' or self.reliability != RELIABLE \
                or not any(p.reliability == BEST_EFFORT for p in facts.publishers):
            return False
        nodes = ', '.join(sorted({p.node for p in facts.publishers
                                  if p.reliability == BEST_EFFORT}))
        self._node.destroy_subscription(self.odometry_subscription)
        self.reliability = BEST_EFFORT
        self.odometry_subscription = self._subscribe_odometry(BEST_EFFORT)
        self._node.get_logger().info(f'{facts.topic} has a best-effort publisher ({nodes}): '
                                     'subscribed best effort (odometry.reliability auto)')
        return True

"""The facts of the node's input streams, read from the ROS graph, for
:mod:`odom_laser_calib.ros.input_watch`, and the node's watch over them
(:class:`InputMonitor`)."""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Callable

from rclpy.node import Node
from rclpy.qos import ReliabilityPolicy

from odom_laser_calib.ros.input_watch import (
    BEST_EFFORT,
    RELIABLE,
    Publisher,
    StreamFacts,
    describe_stream,
    stream_problem,
)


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


class InputMonitor:
    """Is each needed input arriving? ``source`` is odometry.source; ``mode`` is
    odometry.reliability ('auto' subscribes best effort once a best-effort odometry
    publisher appears: a reliable subscription never receives from one);
    ``subscribe_odometry(reliability)`` makes the odometry subscription; ``scan_topic()``
    the scan subscription's topic; ``received()`` the messages per stream;
    ``warn(key, message)`` a throttled warning."""

    def __init__(self, node: Node, *, source: str, mode: str, timeout_s: float,
                 subscribe_odometry: Callable[[str], object], scan_topic: Callable[[], str],
                 received: Callable[[], dict[str, int]]) -> None:
        self._node, self._source, self._mode, self._timeout_s = node, source, mode, timeout_s
        self._subscribe, self._scan_topic, self._received = subscribe_odometry, scan_topic, \
            received
        self.reliability = BEST_EFFORT if mode == 'best_effort' else RELIABLE
        self.odometry_subscription = subscribe_odometry(self.reliability)
        self._started_s = time.monotonic()
        self._last_arrival_s: dict[str, float] = {}
        self._warned_at: dict[str, float] = {}

    def arrived(self, stream: str) -> None:
        """A message of ``stream`` ('odometry' or 'scan') arrived now."""
        self._last_arrival_s[stream] = time.monotonic()

    def warn_throttled(self, key: str, message: str, period_s: float) -> None:
        now = time.monotonic()
        if now - self._warned_at.get(key, -math.inf) >= period_s:
            self._warned_at[key] = now
            self._node.get_logger().warning(message)

    def watch(self, *, frozen: bool, throttle_s: float) -> tuple[dict[str, str], list[str]]:
        """Status lines and problems of the needed inputs ('' problems while ``frozen``);
        warns (throttled) about each missing one."""
        received = self._received()
        now = time.monotonic()
        descriptions, problems = {}, []
        for stream, kind in (('odometry', self._source), ('scan', 'scan')):
            topic = self.odometry_subscription.topic_name if stream == 'odometry' else \
                self._scan_topic()
            silent = now - self._last_arrival_s.get(stream, self._started_s)
            reliability = self.reliability if stream == 'odometry' else BEST_EFFORT
            count = received.get('joint_states' if kind == 'joint_states' else stream, 0)
            facts = stream_facts(self._node, kind_key=kind, topic=topic,
                                 reliability=reliability, received=count, silent_s=silent,
                                 with_graph=silent >= self._timeout_s)
            if stream == 'odometry' and self._maybe_accept_best_effort(facts):
                continue
            descriptions[stream] = describe_stream(facts)
            problem = '' if frozen else stream_problem(facts, timeout_s=self._timeout_s)
            if problem:
                problems.append(problem)
                self.warn_throttled(f'input.{stream}', problem, throttle_s)
        return descriptions, problems

    def _maybe_accept_best_effort(self, facts: StreamFacts) -> bool:
        if self._mode != 'auto' or self.reliability != RELIABLE \
                or not any(p.reliability == BEST_EFFORT for p in facts.publishers):
            return False
        nodes = ', '.join(sorted({p.node for p in facts.publishers
                                  if p.reliability == BEST_EFFORT}))
        self._node.destroy_subscription(self.odometry_subscription)
        self.reliability = BEST_EFFORT
        self.odometry_subscription = self._subscribe(BEST_EFFORT)
        self._node.get_logger().info(f'{facts.topic} has a best-effort publisher ({nodes}): '
                                     'subscribed best effort (odometry.reliability auto)')
        return True

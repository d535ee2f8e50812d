"""The facts of the node's input streams, read from the ROS graph, for
:mod:`odom_laser_calib.io.input_watch`."""
from __future__ import annotations

from dataclasses import dataclass

from rclpy.node import Node
from rclpy.qos import ReliabilityPolicy

from odom_laser_calib.io.input_watch import Publisher, StreamFacts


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

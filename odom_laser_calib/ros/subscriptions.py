"""The inputs both nodes share: the odometry subscription (raw bytes, reliable or best effort,
Odometry or JointState), reading the bytes with a count of the undecodable, and the log the
pipeline writes to (warnings throttled per text)."""
from __future__ import annotations

from typing import Any, Callable

from nav_msgs.msg import Odometry
from rclpy.callback_groups import CallbackGroup
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from odom_laser_calib.ros.cdr import CdrError, read_message
from odom_laser_calib.ros.input_watch import BEST_EFFORT

#: Odometry messages the subscription buffers while the node is busy (10 s at 100 Hz).
ODOMETRY_QUEUE_DEPTH = 1000
#: Repeated warnings are logged at most this often [s].
LOG_THROTTLE_S = 5.0


def subscribe_odometry(node: Node, *, source: str, reliability: str,
                       on_odometry: Callable[[bytes], None],
                       on_joint_states: Callable[[bytes], None],
                       group: CallbackGroup) -> Any:
    """``odom`` (nav_msgs/Odometry) or ``joint_states`` (sensor_msgs/JointState) as
    serialised bytes, ``reliability`` 'best_effort' or reliable."""
    qos = QoSProfile(depth=ODOMETRY_QUEUE_DEPTH, reliability=(
        ReliabilityPolicy.BEST_EFFORT if reliability == BEST_EFFORT
        else ReliabilityPolicy.RELIABLE))
    if source == 'odom':
        return node.create_subscription(Odometry, 'odom', on_odometry, qos,
                                        callback_group=group, raw=True)
    return node.create_subscription(JointState, 'joint_states', on_joint_states, qos,
                                    callback_group=group, raw=True)


def read_bytes(data: bytes, msg_type: type, *, stream: str, count: Callable[[str], None],
               warn: Callable[[str], None]) -> Any | None:
    """The message in ``data``, or None after counting ``<stream>_undecodable`` and
    warning."""
    try:
        return read_message(data, msg_type)
    except CdrError as exc:
        count(f'{stream}_undecodable')
        warn(f'{exc}: message ignored')
        return None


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

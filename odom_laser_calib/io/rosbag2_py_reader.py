"""A rosbag2 bag read with ROS 2's own ``rosbag2_py`` and rclpy's deserialisation: the bag
reader where rosbags is not installed (a stock ROS 2 install has it);
:func:`odom_laser_calib.io.bag.open_bag_reader` picks it. Importing this module raises
ImportError where rosbag2_py or rclpy is missing."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Iterator

import rosbag2_py
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState, LaserScan

from odom_laser_calib.io.bag import JOINT_STATE_TYPE, LASER_SCAN_TYPE, ODOMETRY_TYPE, TopicInfo

#: rclpy's class of each message type the calibration reads.
MESSAGE_CLASSES = {LASER_SCAN_TYPE: LaserScan, ODOMETRY_TYPE: Odometry,
                   JOINT_STATE_TYPE: JointState}


class Rosbag2PyReader:
    """The interface of :class:`odom_laser_calib.io.bag._RosbagsReader`: ``topics``,
    ``messages(names)`` (of the three input types), ``close()``. Raises RuntimeError."""

    def __init__(self, path: Path) -> None:
        self._reader = rosbag2_py.SequentialReader()
        # storage_id '': sqlite3 or mcap, as the bag's metadata.yaml says.
        self._reader.open(rosbag2_py.StorageOptions(uri=str(path), storage_id=''),
                          rosbag2_py.ConverterOptions('cdr', 'cdr'))
        self.topics = {t.topic_metadata.name: TopicInfo(frozenset({t.topic_metadata.type}),
                                                        t.message_count)
                       for t in self._reader.get_metadata().topics_with_message_count}

    def messages(self, names: list[str]) -> Iterator[tuple[str, Any]]:
        classes = {name: MESSAGE_CLASSES[next(iter(self.topics[name].types))]
                   for name in names}
        self._reader.set_filter(rosbag2_py.StorageFilter(topics=list(names)))
        while self._reader.has_next():
            topic, data, _log_ns = self._reader.read_next()
            yield topic, deserialize_message(data, classes[topic])

    def close(self) -> None:
        self._reader = None  # its destructor closes the bag (Jazzy's reader has no close())

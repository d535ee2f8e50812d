"""The inputs both nodes share (ros/inputs.py) over real rclpy and DDS: rclpy's typed
subscriptions; bytes the rmw cannot deserialise never reach the node (they cannot be
counted), and the node goes on reading."""
from __future__ import annotations

import numpy as np
from rclpy.serialization import serialize_message
from ros_harness import Harness
from sensor_msgs.msg import LaserScan

WAIT_S = 10.0


def _scan(frame_id: str, n_beams: int) -> LaserScan:
    msg = LaserScan()
    msg.header.frame_id = frame_id
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1_700_000_123, 987_654_321
    msg.angle_min, msg.angle_max, msg.angle_increment = -2.35619, 2.35619, 0.004363323
    msg.scan_time, msg.range_min, msg.range_max = 0.025, 0.05, 30.0
    msg.ranges = np.linspace(0.5, 5.0, n_beams, dtype=np.float32).tolist()
    return msg


def test_bytes_the_rmw_cannot_read_are_dropped_and_the_node_goes_on(tmp_path):
    with Harness({'output.directory': str(tmp_path)}) as h:
        garbage = h.driver.create_publisher(LaserScan, '/scan', 10)
        garbage.publish(b'\x00\x01\x00\x00' + b'\xff' * 40)  # serialised bytes, published as is
        garbage.publish(serialize_message(_scan('laser', 20))[:-6])  # truncated
        garbage.publish(serialize_message(_scan('laser', 20)))  # well-formed: read
        assert h.wait_for(lambda: h.node._inputs.latest_scan is not None, WAIT_S)
        assert len(h.node._inputs.latest_scan.ranges) == 20  # the last one sent
        pipeline = h.node.session.pipeline
        assert pipeline.received['scan'] == 1, pipeline.received_counts()

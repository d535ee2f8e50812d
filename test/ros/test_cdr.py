"""io/cdr.py (and ros/cdr.py's read_message) against rclpy's own serialisation: every field the calibration reads, for frame
names of every length (each shifts the alignment of what follows), both byte orders, and
bytes it cannot read (the fallback to rclpy, then a counted rejection in the node)."""
from __future__ import annotations

import dataclasses
import math
import struct

import numpy as np
import pytest
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from ros_harness import Harness
from sensor_msgs.msg import JointState, LaserScan

from odom_laser_calib.io.cdr import CdrError, parse_joint_state, parse_laser_scan, parse_odometry
from odom_laser_calib.pipeline.messages import joint_state_wheels, laser_scan_to_data, odometry_pose
from odom_laser_calib.ros.cdr import read_message

#: Frame names of 0 to 8 bytes and a multi-byte UTF-8 one: every alignment after the string.
FRAME_IDS = ['', 'l', 'la', 'las', 'lase', 'laser', 'laser_', 'laser_l', 'laser_li', 'lidar_ü']


def _scan(frame_id: str, n_beams: int) -> LaserScan:
    rng = np.random.default_rng(len(frame_id) + n_beams)
    msg = LaserScan()
    msg.header.frame_id = frame_id
    msg.header.stamp.sec, msg.header.stamp.nanosec = 1_700_000_123, 987_654_321
    msg.angle_min, msg.angle_max, msg.angle_increment = -2.35619, 2.35619, 0.004363323
    msg.time_increment, msg.scan_time = 2.3e-5, 0.025
    msg.range_min, msg.range_max = 0.02, 30.0
    ranges = rng.uniform(0.1, 30.0, n_beams).astype(np.float32)
    if n_beams >= 3:
        ranges[:3] = [np.nan, np.inf, 0.0]
    msg.ranges = ranges.tolist()
    msg.intensities = rng.uniform(0, 1000, n_beams // 2).astype(np.float32).tolist()
    return msg


@pytest.mark.parametrize('frame_id', FRAME_IDS)
@pytest.mark.parametrize('n_beams', [0, 1, 1081])
def test_laser_scan_reads_as_rclpy_writes_it(frame_id, n_beams):
    msg = _scan(frame_id, n_beams)
    data = serialize_message(msg)
    got = parse_laser_scan(data)
    assert got.header.frame_id == frame_id
    assert (got.header.stamp.sec, got.header.stamp.nanosec) == (1_700_000_123, 987_654_321)
    for name in ('angle_min', 'angle_max', 'angle_increment', 'time_increment', 'scan_time',
                 'range_min', 'range_max'):
        assert getattr(got, name) == pytest.approx(getattr(msg, name), rel=1e-7), name
    np.testing.assert_array_equal(got.ranges, np.asarray(msg.ranges, dtype=np.float32))
    np.testing.assert_array_equal(got.intensities, np.asarray(msg.intensities, dtype=np.float32))
    # What the pipeline makes of it is what it makes of rclpy's reading of the same bytes.
    a, b = laser_scan_to_data(got), laser_scan_to_data(deserialize_message(data, LaserScan))
    np.testing.assert_array_equal(a.ranges_m, b.ranges_m)
    for field in dataclasses.fields(a):
        if field.name != 'ranges_m':
            assert getattr(a, field.name) == getattr(b, field.name), field.name


@pytest.mark.parametrize('frame_id', FRAME_IDS)
def test_odometry_reads_as_rclpy_writes_it(frame_id):
    msg = Odometry()
    msg.header.frame_id, msg.child_frame_id = 'odom' + frame_id, frame_id
    msg.header.stamp.sec, msg.header.stamp.nanosec = 42, 7
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    p.x, p.y, p.z = 1.25, -3.5, 0.125
    q.x, q.y, q.z, q.w = 0.0, 0.0, math.sin(0.35), math.cos(0.35)
    msg.pose.covariance[0] = 9.0  # after the pose: not read, must not shift it
    msg.twist.twist.linear.x = 0.5
    got = parse_odometry(serialize_message(msg))
    assert (got.header.frame_id, got.child_frame_id) == ('odom' + frame_id, frame_id)
    assert tuple(got.pose.pose.position) == (1.25, -3.5, 0.125)
    assert tuple(got.pose.pose.orientation) == (0.0, 0.0, math.sin(0.35), math.cos(0.35))
    assert odometry_pose(got) == odometry_pose(msg)


@pytest.mark.parametrize('frame_id', FRAME_IDS[:5])
@pytest.mark.parametrize('names', [[], ['left_wheel_joint', 'right_wheel_joint'],
                                   ['caster', 'right_wheel_joint', 'l', 'left_wheel_joint']])
def test_joint_state_reads_as_rclpy_writes_it(frame_id, names):
    msg = JointState()
    msg.header.frame_id, msg.name = frame_id, names
    msg.position = [float(i) + 0.5 for i in range(len(names))]
    msg.velocity = [9.0] * len(names)
    got = parse_joint_state(serialize_message(msg))
    assert got.header.frame_id == frame_id and got.name == names
    assert got.position.tolist() == list(msg.position)
    if names and 'left_wheel_joint' in names:
        assert joint_state_wheels(got, 'left_wheel_joint', 'right_wheel_joint') == \
            joint_state_wheels(msg, 'left_wheel_joint', 'right_wheel_joint')


def test_big_endian_scan():
    """Another DDS may write big-endian CDR (encapsulation 0x0000): the same fields come out."""
    frame = b'laser\x00'
    body = struct.pack('>iII', 5, 6, len(frame)) + frame + b'\x00\x00'  # to 4-byte alignment
    body += struct.pack('>7f', -1.0, 1.0, 0.5, 0.001, 0.1, 0.05, 20.0)
    body += struct.pack('>I3f', 3, 1.5, float('nan'), 2.5) + struct.pack('>I', 0)
    got = parse_laser_scan(b'\x00\x00\x00\x00' + body)
    assert got.header == ((5, 6), 'laser') and got.angle_increment == 0.5
    assert got.ranges[0] == 1.5 and math.isnan(got.ranges[1]) and got.ranges[2] == 2.5
    assert laser_scan_to_data(got).ranges_m.tolist()[2] == 2.5


def test_what_it_cannot_read_goes_to_rclpy_or_is_refused():
    data = serialize_message(_scan('laser', 10))
    other_encapsulation = b'\x00\x07' + data[2:]
    with pytest.raises(CdrError, match='not plain CDR'):
        parse_laser_scan(other_encapsulation)
    assert read_message(other_encapsulation, LaserScan).header.frame_id == 'laser'  # by rclpy
    for broken in (data[:-6], data[:10], b'', b'\x00\x01\x00\x00' + b'\xff' * 40):
        with pytest.raises(CdrError):
            parse_laser_scan(broken)
        with pytest.raises(CdrError, match='not a LaserScan'):
            read_message(broken, LaserScan)
    with pytest.raises(CdrError):
        parse_odometry(serialize_message(Odometry())[:40])
    with pytest.raises(CdrError):
        parse_joint_state(b'\x00\x01\x00\x00' + struct.pack('<iII', 0, 0, 1) + b'\x00\x00\x00\x00'
                          + struct.pack('<I', 10 ** 9))


def test_the_node_counts_a_message_it_cannot_read(tmp_path):
    with Harness({'output.directory': str(tmp_path)}) as h:
        garbage = h.driver.create_publisher(LaserScan, '/scan', 10)
        garbage.publish(b'\x00\x01\x00\x00' + b'\xff' * 40)  # serialised bytes, published as is
        garbage.publish(serialize_message(_scan('laser', 20)))  # well-formed: read
        assert h.wait_for(lambda: h.node.session.all_counts().get('scan_undecodable') == 1
                          and h.node.session.received('scan') == 1, 10.0), \
            (h.node.session.all_counts(), h.node.session.received_counts())

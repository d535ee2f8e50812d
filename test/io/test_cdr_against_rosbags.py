"""io/cdr.py against rosbags' own CDR serialisation (no rclpy): the bag command's reader of
LaserScan, Odometry and JointState, in both byte orders and for frame names of every
alignment; what the pipeline makes of either reading is the same."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from odom_laser_calib.io.cdr import CdrError, parse_joint_state, parse_laser_scan, parse_odometry
from odom_laser_calib.pipeline.messages import joint_state_wheels, laser_scan_to_data, odometry_pose

TYPES = get_typestore(Stores.ROS2_JAZZY)
T = TYPES.types
#: Frame names of 0 to 8 bytes and a multi-byte UTF-8 one: every alignment after the string.
FRAME_IDS = ['', 'l', 'la', 'las', 'lase', 'laser', 'laser_', 'laser_l', 'laser_li', 'lidar_ü']
BYTE_ORDERS = {'little': True, 'big': False}


def _header(frame_id: str):
    return T['std_msgs/msg/Header'](stamp=T['builtin_interfaces/msg/Time'](sec=1_700_000_123,
                                                                          nanosec=987_654_321),
                                    frame_id=frame_id)


def _vector(x: float, y: float, z: float):
    return T['geometry_msgs/msg/Vector3'](x=x, y=y, z=z)


def _bytes(msg, typename: str, order: str) -> bytes:
    return bytes(TYPES.serialize_cdr(msg, typename, little_endian=BYTE_ORDERS[order]))


@pytest.mark.parametrize('order', BYTE_ORDERS)
@pytest.mark.parametrize('frame_id', FRAME_IDS)
def test_laser_scan_reads_as_rosbags_writes_it(frame_id, order):
    rng = np.random.default_rng(len(frame_id))
    ranges = rng.uniform(0.1, 30.0, 1081).astype(np.float32)
    ranges[:3] = [np.nan, np.inf, 0.0]
    msg = T['sensor_msgs/msg/LaserScan'](
        header=_header(frame_id), angle_min=-2.35619, angle_max=2.35619,
        angle_increment=0.004363323, time_increment=2.3e-5, scan_time=0.025, range_min=0.02,
        range_max=30.0, ranges=ranges, intensities=rng.uniform(0, 1, 540).astype(np.float32))
    data = _bytes(msg, 'sensor_msgs/msg/LaserScan', order)
    got = parse_laser_scan(data)
    assert got.header.frame_id == frame_id
    assert (got.header.stamp.sec, got.header.stamp.nanosec) == (1_700_000_123, 987_654_321)
    np.testing.assert_array_equal(got.ranges, ranges)
    np.testing.assert_array_equal(got.intensities, msg.intensities)
    theirs = TYPES.deserialize_cdr(data, 'sensor_msgs/msg/LaserScan')
    a, b = laser_scan_to_data(got), laser_scan_to_data(theirs)
    np.testing.assert_array_equal(a.ranges_m, b.ranges_m)
    for field in dataclasses.fields(a):
        if field.name != 'ranges_m':
            assert getattr(a, field.name) == getattr(b, field.name), field.name


@pytest.mark.parametrize('order', BYTE_ORDERS)
@pytest.mark.parametrize('frame_id', FRAME_IDS)
def test_odometry_reads_as_rosbags_writes_it(frame_id, order):
    covariance = np.arange(36, dtype=np.float64)  # after the pose: not read, must not shift it
    msg = T['nav_msgs/msg/Odometry'](
        header=_header('odom' + frame_id), child_frame_id=frame_id,
        pose=T['geometry_msgs/msg/PoseWithCovariance'](
            pose=T['geometry_msgs/msg/Pose'](
                position=T['geometry_msgs/msg/Point'](x=1.25, y=-3.5, z=0.125),
                orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=math.sin(0.35),
                                                             w=math.cos(0.35))),
            covariance=covariance),
        twist=T['geometry_msgs/msg/TwistWithCovariance'](
            twist=T['geometry_msgs/msg/Twist'](linear=_vector(0.5, 0.0, 0.0),
                                               angular=_vector(0.0, 0.0, 0.1)),
            covariance=covariance))
    data = _bytes(msg, 'nav_msgs/msg/Odometry', order)
    got = parse_odometry(data)
    assert (got.header.frame_id, got.child_frame_id) == ('odom' + frame_id, frame_id)
    assert tuple(got.pose.pose.position) == (1.25, -3.5, 0.125)
    assert odometry_pose(got) == odometry_pose(TYPES.deserialize_cdr(data, 'nav_msgs/msg/Odometry'))


@pytest.mark.parametrize('order', BYTE_ORDERS)
@pytest.mark.parametrize('names', [[], ['left_wheel_joint', 'right_wheel_joint'],
                                   ['caster', 'right_wheel_joint', 'l', 'left_wheel_joint']])
def test_joint_state_reads_as_rosbags_writes_it(names, order):
    n = len(names)
    msg = T['sensor_msgs/msg/JointState'](
        header=_header('base'), name=names, position=np.arange(n, dtype=np.float64) + 0.5,
        velocity=np.full(n, 9.0), effort=np.zeros(n))
    data = _bytes(msg, 'sensor_msgs/msg/JointState', order)
    got = parse_joint_state(data)
    assert got.name == names and got.position.tolist() == msg.position.tolist()
    if 'left_wheel_joint' in names:
        theirs = TYPES.deserialize_cdr(data, 'sensor_msgs/msg/JointState')
        assert joint_state_wheels(got, 'left_wheel_joint', 'right_wheel_joint') == \
            joint_state_wheels(theirs, 'left_wheel_joint', 'right_wheel_joint')


def test_truncated_bytes_are_refused():
    msg = T['sensor_msgs/msg/LaserScan'](
        header=_header('laser'), angle_min=-1.0, angle_max=1.0, angle_increment=0.1,
        time_increment=0.0, scan_time=0.1, range_min=0.1, range_max=10.0,
        ranges=np.ones(21, dtype=np.float32), intensities=np.zeros(0, dtype=np.float32))
    data = _bytes(msg, 'sensor_msgs/msg/LaserScan', 'little')
    for broken in (data[:-6], data[:10], b'', b'\x00\x07' + data[2:]):
        with pytest.raises(CdrError):
            parse_laser_scan(broken)

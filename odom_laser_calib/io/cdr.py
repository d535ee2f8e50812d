"""The three input messages read straight from their serialised CDR bytes.

rclpy turns every message into Python objects field by field: for 40 Hz × 1081-beam scans and
100 Hz odometry that costs about 4 % of a core before any callback runs (a node that does
nothing with them: 8.8 % with the deserialisation, 4.5 % without; benchmarks/bench_node.py).
The node subscribes with ``raw=True`` and reads only the fields the calibration uses, the
ranges as one numpy view; the bag command reads rosbag2 messages the same way (rosbags'
deserialiser, like rclpy's, builds every field: 2-3 s of a 20-minute bag). The result has
the attribute paths of the message (``msg.header.stamp.sec``, ``msg.pose.pose.orientation.w``,
``msg.ranges``), so the pipeline's duck-typed readers (:mod:`odom_laser_calib.pipeline.messages`)
take either.

The layout is the OMG CDR of ROS 2's rmw implementations (XCDR1, plain, either byte order):
a 4-byte encapsulation header, then the fields in order, each primitive aligned to its size
counted from the end of that header; a string is a uint32 length (with its NUL) and the
bytes; a sequence a uint32 count and the elements. Anything else (another encapsulation, a
truncated buffer) raises :class:`CdrError`: the node then falls back to rclpy's own
deserialisation (:func:`odom_laser_calib.ros.cdr.read_message`), the bag reader to
rosbags', so a message is never misread.
"""
from __future__ import annotations

import struct
from typing import Any, Callable, NamedTuple

import numpy as np
from numpy.typing import NDArray

#: Encapsulation identifiers of plain CDR (XCDR1): big- and little-endian.
_BYTE_ORDER = {b'\x00\x00': '>', b'\x00\x01': '<'}
_BODY = 4  # alignment counts from the end of the encapsulation header


class CdrError(ValueError):
    """The bytes are not a message of the expected type in plain CDR."""


class Time(NamedTuple):
    sec: int
    nanosec: int


class Header(NamedTuple):
    stamp: Time
    frame_id: str


class LaserScanFields(NamedTuple):
    """sensor_msgs/LaserScan: every field (``ranges``, ``intensities`` float32 arrays)."""

    header: Header
    angle_min: float
    angle_max: float
    angle_increment: float
    time_increment: float
    scan_time: float
    range_min: float
    range_max: float
    ranges: NDArray[np.float32]
    intensities: NDArray[np.float32]


class Point(NamedTuple):
    x: float
    y: float
    z: float


class Quaternion(NamedTuple):
    x: float
    y: float
    z: float
    w: float


class Pose(NamedTuple):
    position: Point
    orientation: Quaternion


class PoseWithCovariance(NamedTuple):
    """The pose only: the covariance (and the twist after it) are not read."""

    pose: Pose


class OdometryFields(NamedTuple):
    """nav_msgs/Odometry: header, child_frame_id and pose.pose."""

    header: Header
    child_frame_id: str
    pose: PoseWithCovariance


class JointStateFields(NamedTuple):
    """sensor_msgs/JointState: header, name and position (velocity and effort not read)."""

    header: Header
    name: list[str]
    position: NDArray[np.float64]


def _start(data: bytes) -> str:
    """The struct byte-order character of the buffer's encapsulation."""
    order = _BYTE_ORDER.get(bytes(data[:2]))
    if order is None:
        raise CdrError(f'encapsulation {bytes(data[:4])!r} is not plain CDR')
    return order


def _align(offset: int, size: int) -> int:
    return offset + (-(offset - _BODY) % size)


def _string(data: bytes, offset: int, order: str) -> tuple[str, int]:
    offset = _align(offset, 4)
    (length,) = struct.unpack_from(order + 'I', data, offset)
    offset += 4
    end = offset + length
    if end > len(data):
        raise CdrError('string runs past the end of the message')
    text = bytes(data[offset:end - 1]).decode('utf-8', 'replace') if length else ''
    return text, end


def _header(data: bytes, offset: int, order: str) -> tuple[Header, int]:
    sec, nanosec = struct.unpack_from(order + 'iI', data, offset)
    frame_id, offset = _string(data, offset + 8, order)
    return Header(Time(sec, nanosec), frame_id), offset


def _array(data: bytes, offset: int, order: str, kind: str, size: int
           ) -> tuple[np.ndarray, int]:
    offset = _align(offset, 4)
    (count,) = struct.unpack_from(order + 'I', data, offset)
    offset = _align(offset + 4, size) if count else offset + 4
    end = offset + count * size
    if end > len(data):
        raise CdrError('sequence runs past the end of the message')
    values = np.frombuffer(data, dtype=np.dtype(kind).newbyteorder(order), count=count,
                           offset=offset)
    return values, end


def parse_laser_scan(data: bytes) -> LaserScanFields:
    """A serialised sensor_msgs/LaserScan. Raises CdrError."""
    try:
        order = _start(data)
        header, offset = _header(data, _BODY, order)
        offset = _align(offset, 4)
        scalars = struct.unpack_from(order + '7f', data, offset)
        ranges, offset = _array(data, offset + 28, order, 'f4', 4)
        intensities, _ = _array(data, offset, order, 'f4', 4)
    except (struct.error, ValueError) as exc:
        raise CdrError(f'not a LaserScan in plain CDR: {exc}') from exc
    return LaserScanFields(header, *scalars, ranges, intensities)


def parse_odometry(data: bytes) -> OdometryFields:
    """A serialised nav_msgs/Odometry (header, child_frame_id, pose.pose). Raises CdrError."""
    try:
        order = _start(data)
        header, offset = _header(data, _BODY, order)
        child, offset = _string(data, offset, order)
        px, py, pz, qx, qy, qz, qw = struct.unpack_from(order + '7d', data, _align(offset, 8))
    except (struct.error, ValueError) as exc:
        raise CdrError(f'not an Odometry in plain CDR: {exc}') from exc
    pose = Pose(Point(px, py, pz), Quaternion(qx, qy, qz, qw))
    return OdometryFields(header, child, PoseWithCovariance(pose))


def parse_joint_state(data: bytes) -> JointStateFields:
    """A serialised sensor_msgs/JointState (header, name, position). Raises CdrError."""
    try:
        order = _start(data)
        header, offset = _header(data, _BODY, order)
        (count,) = struct.unpack_from(order + 'I', data, _align(offset, 4))
        offset = _align(offset, 4) + 4
        if count > len(data):
            raise CdrError(f'{count} joint names in a {len(data)}-byte message')
        names = []
        for _ in range(count):
            name, offset = _string(data, offset, order)
            names.append(name)
        position, _ = _array(data, offset, order, 'f8', 8)
    except (struct.error, ValueError) as exc:
        raise CdrError(f'not a JointState in plain CDR: {exc}') from exc
    return JointStateFields(header, names, position)


LASER_SCAN_TYPE = 'sensor_msgs/msg/LaserScan'
ODOMETRY_TYPE = 'nav_msgs/msg/Odometry'
JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'
#: The parser of each message type this module reads, by its full ROS type name.
PARSERS: dict[str, Callable[[bytes], Any]] = {
    LASER_SCAN_TYPE: parse_laser_scan, ODOMETRY_TYPE: parse_odometry,
    JOINT_STATE_TYPE: parse_joint_state}

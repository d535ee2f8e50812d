"""Record the simulated robot into a bag: rosbag2 (sqlite3 or mcap) or ROS 1.

No rclpy: messages are built and serialised with the ``rosbags`` typestores (ROS 2 Jazzy for
rosbag2, ROS 1 Noetic for ROS 1), with the same content as ``sim_node`` publishes:

- ``/odom`` (nav_msgs/msg/Odometry, ``odom_frame_id`` → ``base_frame_id``): the robot's own
  odometry, integrated with the *nominal* wheel radius and base;
- ``/joint_states`` (sensor_msgs/msg/JointState): the same encoder readings as wheel angles;
- ``/scan`` (sensor_msgs/msg/LaserScan, ``laser_frame_id``), stamped with its first beam;
  each of ``extra_lasers`` on its own topic (its SimLaser.topic and frame_id).

Every message's log time is the time it became available (a scan's last beam), as a recorder
would have received it; header stamps are the simulated sensor times.

The ground truth travels with the bag as :mod:`odom_laser_calib.io.bag_truth` describes
(rosbag2: ``metadata.yaml``'s ``custom_data``; ROS 1: a ``<name>.truth.yaml`` beside the bag);
:func:`~odom_laser_calib.io.bag_truth.read_truth` finds either.
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Literal

import numpy as np
import yaml

from odom_laser_calib.errors import CalibrationError
from odom_laser_calib.io.bag_truth import TRUTH_KEY, truth_sidecar_path
from odom_laser_calib.io.bag import (
    GET_ROSBAGS,
    JOINT_STATE_TYPE,
    LASER_SCAN_TYPE,
    ODOMETRY_TYPE,
)
from odom_laser_calib.sim import Event, JointEvent, OdomEvent, ScanEvent, SimConfig, SimStream
from odom_laser_calib.sim.config import POSE_COVARIANCE_DIAG, TWIST_COVARIANCE_DIAG

BagFormat = Literal['sqlite3', 'mcap', 'ros1']
BAG_FORMATS: tuple[str, ...] = ('sqlite3', 'mcap', 'ros1')
ODOMETRY_SOURCES: tuple[str, ...] = ('odom', 'joint_states', 'both')
ODOM_TOPIC, JOINT_STATES_TOPIC, SCAN_TOPIC = '/odom', '/joint_states', '/scan'


class SimBagError(CalibrationError):
    """The simulated bag cannot be written (path exists, bad format or path)."""


@dataclass(frozen=True)
class SimBagInfo:
    """What :func:`write_sim_bag` wrote."""

    path: Path
    fmt: str
    #: Messages written per topic.
    counts: dict[str, int]
    #: Where the ground truth is: the bag's metadata.yaml (rosbag2) or the sidecar (ROS 1).
    truth_path: Path
    truth: dict[str, float] = field(default_factory=dict)


def truth_document(config: SimConfig) -> dict[str, Any]:
    """The ground truth of a simulated drive: the six true values (SI, radians), the nominal
    values its odometry uses, and the seed; with extra lasers also ``lasers``, every laser's
    pose (:meth:`SimConfig.laser_truths`, main first)."""
    doc = {'truth': config.truth(), 'nominal': config.nominal(), 'seed': int(config.seed)}
    if config.extra_lasers:
        doc['lasers'] = config.laser_truths()
    return doc


class _Messages:
    """Builds the three message types in one typestore (ROS 2 or ROS 1 Header)."""

    def __init__(self, typestore: Any, config: SimConfig, *, ros1: bool) -> None:
        t = typestore.types
        self._t, self._ros1, self._config = t, ros1, config
        self._time = t['builtin_interfaces/msg/Time']
        self._header = t['std_msgs/msg/Header']
        self._seq: dict[str, int] = {}  # ROS 1 header seq, per topic
        self._pose_cov = np.diag(POSE_COVARIANCE_DIAG).reshape(-1).astype(np.float64)
        self._twist_cov = np.diag(TWIST_COVARIANCE_DIAG).reshape(-1).astype(np.float64)
        self._empty32 = np.zeros(0, dtype=np.float32)
        self._empty64 = np.zeros(0, dtype=np.float64)

    def header(self, stamp_ns: int, frame_id: str, topic: str) -> Any:
        sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
        stamp = self._time(sec=sec, nanosec=nanosec)
        if self._ros1:
            self._seq[topic] = self._seq.get(topic, 0) + 1
            return self._header(seq=self._seq[topic], stamp=stamp, frame_id=frame_id)
        return self._header(stamp=stamp, frame_id=frame_id)

    def odometry(self, ev: OdomEvent) -> Any:
        t, c = self._t, self._config
        x, y, yaw = ev.pose
        pose = t['geometry_msgs/msg/Pose'](
            position=t['geometry_msgs/msg/Point'](x=float(x), y=float(y), z=0.0),
            orientation=t['geometry_msgs/msg/Quaternion'](
                x=0.0, y=0.0, z=math.sin(0.5 * yaw), w=math.cos(0.5 * yaw)))
        vec = t['geometry_msgs/msg/Vector3']
        twist = t['geometry_msgs/msg/Twist'](linear=vec(x=float(ev.twist[0]), y=0.0, z=0.0),
                                             angular=vec(x=0.0, y=0.0, z=float(ev.twist[1])))
        return t[ODOMETRY_TYPE](
            header=self.header(ev.stamp_ns, c.odom_frame_id, ODOM_TOPIC),
            child_frame_id=c.base_frame_id,
            pose=t['geometry_msgs/msg/PoseWithCovariance'](pose=pose, covariance=self._pose_cov),
            twist=t['geometry_msgs/msg/TwistWithCovariance'](twist=twist,
                                                            covariance=self._twist_cov))

    def joint_state(self, ev: JointEvent) -> Any:
        c = self._config
        return self._t[JOINT_STATE_TYPE](
            header=self.header(ev.stamp_ns, '', JOINT_STATES_TOPIC),
            name=[c.left_wheel_joint, c.right_wheel_joint],
            position=np.asarray(ev.positions_rad, dtype=np.float64),
            velocity=np.asarray(ev.velocities_rad_s, dtype=np.float64), effort=self._empty64)

    def laser_scan(self, ev: ScanEvent) -> Any:
        s = ev.scan
        return self._t[LASER_SCAN_TYPE](
            header=self.header(s.stamp_ns, s.frame_id or self._config.laser_frame_id, ev.topic),
            angle_min=float(s.angle_min_rad),
            angle_max=float(s.angle_min_rad + (s.n_beams - 1) * s.angle_increment_rad),
            angle_increment=float(s.angle_increment_rad), time_increment=float(s.time_increment_s),
            scan_time=float(s.scan_time_s), range_min=float(s.range_min_m),
            range_max=float(s.range_max_m), ranges=s.ranges_m.astype(np.float32),
            intensities=self._empty32)


def _check_path(path: Path, fmt: str) -> None:
    if fmt not in BAG_FORMATS:
        raise SimBagError(f'bag format must be one of {", ".join(BAG_FORMATS)}, got {fmt!r}')
    if path.exists():
        raise SimBagError(f'{path} exists already; the bag writer does not overwrite')
    if fmt == 'ros1' and path.suffix != '.bag':
        raise SimBagError(f'a ROS 1 bag path must end in .bag (readers tell the formats apart '
                          f'by it), got {path}')
    if fmt != 'ros1' and path.suffix == '.bag':
        raise SimBagError(f'a rosbag2 bag is a directory; {path} ends in .bag, which readers '
                          f'take for ROS 1')
    if not path.parent.is_dir():
        raise SimBagError(f'cannot write {path}: directory {path.parent} does not exist')


def write_sim_bag(path: str | os.PathLike[str], events_or_stream: SimStream | Iterable[Event], *,
                  fmt: BagFormat = 'sqlite3', odometry_source: str = 'both',
                  config: SimConfig | None = None) -> SimBagInfo:
    """Record simulator events into a new bag at ``path``.

    ``events_or_stream`` is a :class:`~odom_laser_calib.sim.SimStream` (its config is used
    unless ``config`` is given) or any iterable of events in availability order, e.g.
    :func:`~odom_laser_calib.sim.iter_events` for long drives in bounded memory; then
    ``config`` must be the one that generated them (frames, joint names and the truth come from
    it; default ``SimConfig()``). ``odometry_source`` ('odom', 'joint_states' or 'both')
    selects the odometry topics written. ``fmt``: 'sqlite3' or 'mcap' write a rosbag2
    directory, 'ros1' a ``.bag`` file. Raises SimBagError.
    """
    try:
        from rosbags.rosbag1 import Writer as Writer1
        from rosbags.rosbag1 import WriterError as WriterError1
        from rosbags.rosbag2 import StoragePlugin
        from rosbags.rosbag2 import Writer as Writer2
        from rosbags.rosbag2 import WriterError as WriterError2
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:
        raise SimBagError(f'writing bags needs rosbags ({GET_ROSBAGS})') from exc

    p = Path(path)
    _check_path(p, fmt)
    if odometry_source not in ODOMETRY_SOURCES:
        raise SimBagError(f'odometry_source must be one of {", ".join(ODOMETRY_SOURCES)}, '
                          f'got {odometry_source!r}')
    if config is None:
        config = events_or_stream.config if isinstance(events_or_stream, SimStream) \
            else SimConfig()
    ros1 = fmt == 'ros1'
    typestore = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_JAZZY)
    serialize = typestore.serialize_ros1 if ros1 else typestore.serialize_cdr
    build = _Messages(typestore, config, ros1=ros1)
    topics = [(truth['topic'], LASER_SCAN_TYPE) for truth in config.laser_truths().values()]
    if odometry_source in ('joint_states', 'both'):
        topics.insert(0, (JOINT_STATES_TOPIC, JOINT_STATE_TYPE))
    if odometry_source in ('odom', 'both'):
        topics.insert(0, (ODOM_TOPIC, ODOMETRY_TYPE))
    truth = truth_document(config)
    counts = {topic: 0 for topic, _ in topics}
    writer: Any
    if ros1:
        writer = Writer1(p)
    else:
        writer = Writer2(p, version=Writer2.VERSION_LATEST,
                         storage_plugin=StoragePlugin.MCAP if fmt == 'mcap'
                         else StoragePlugin.SQLITE3)
        writer.set_custom_data(TRUTH_KEY, json.dumps(truth))
    try:
        with writer:
            conns = {topic: writer.add_connection(topic, msgtype, typestore=typestore)
                     for topic, msgtype in topics}
            odom, joints = conns.get(ODOM_TOPIC), conns.get(JOINT_STATES_TOPIC)
            for ev in events_or_stream:
                if isinstance(ev, OdomEvent):
                    if odom is None:
                        continue
                    conn, msg, msgtype = odom, build.odometry(ev), ODOMETRY_TYPE
                elif isinstance(ev, JointEvent):
                    if joints is None:
                        continue
                    conn, msg, msgtype = joints, build.joint_state(ev), JOINT_STATE_TYPE
                elif isinstance(ev, ScanEvent):
                    if ev.topic not in conns:
                        raise SimBagError(f'a scan on {ev.topic}, the topic of no laser of the '
                                          f'config given')
                    conn, msg, msgtype = conns[ev.topic], build.laser_scan(ev), LASER_SCAN_TYPE
                else:
                    raise SimBagError(f'not a simulator event: {ev!r}')
                writer.write(conn, int(ev.available_ns), serialize(msg, msgtype))
                counts[conn.topic] += 1
    except (WriterError1, WriterError2, OSError) as exc:
        raise SimBagError(f'cannot write {p}: {exc}') from exc
    if ros1:
        truth_path = truth_sidecar_path(p)
        try:
            truth_path.write_text(
                '# Ground truth of the simulated drive recorded in '
                f'{p.name} (SI units, radians)\n' + yaml.safe_dump(truth, sort_keys=False))
        except OSError as exc:
            raise SimBagError(f'cannot write {truth_path}: {exc.strerror}') from exc
    else:
        truth_path = p / 'metadata.yaml'
    return SimBagInfo(path=p, fmt=fmt, counts=counts, truth_path=truth_path,
                      truth=dict(truth['truth']))

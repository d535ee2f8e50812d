"""Reading a recorded bag's calibration inputs: rosbag2 (sqlite3, mcap) or ROS 1.

:class:`InputBag` resolves the odometry (or joint states) and scan topics and yields their
messages in bag order (log time), read by ``rosbags`` where it can be imported (a venv; no
rclpy), else by ROS 2's own ``rosbag2_py`` (:mod:`odom_laser_calib.io.rosbag2_py_reader`,
rosbag2 bags only); the messages have rclpy's field names either way. Running the
calibration over them is :func:`odom_laser_calib.session.bag.calibrate_bag`'s. Every failure
is a :class:`BagError` (a CalibrationError) saying what is wrong.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Mapping, Sequence

from odom_laser_calib.errors import CalibrationError

#: The message types the calibration reads, by their full ROS 2 names.
LASER_SCAN_TYPE = 'sensor_msgs/msg/LaserScan'
ODOMETRY_TYPE = 'nav_msgs/msg/Odometry'
JOINT_STATE_TYPE = 'sensor_msgs/msg/JointState'
#: How to get rosbags, the bag library of the venv (reads and writes every format), and ROS
#: 2's own reader (rosbag2 bags).
GET_ROSBAGS = 'pip install rosbags==0.11.9 in a venv'
GET_ROSBAG2_PY = 'sudo apt install ros-jazzy-rosbag2-py, then source /opt/ros/jazzy/setup.bash'


class BagError(CalibrationError):
    """Base class of the errors of calibrating from a bag."""


class BagReadError(BagError):
    """The path is not a readable bag."""


class MissingTopicError(BagError):
    """A topic the calibration needs is not in the bag; the message lists what is."""


class WrongMessageTypeError(BagError):
    """A topic holds another message type than the calibration needs."""


class EmptyBagError(BagError):
    """The bag, or a topic the calibration needs, has no messages."""


class NoBagReaderError(BagError):
    """Neither bag library can be imported (or the bag needs rosbags); says how to get one."""


class UnusableMessagesError(BagError):
    """Every message on a topic the calibration needs was rejected (wrong frame, joint names
    or non-finite values); the message says why, with an example."""


# -- reading -------------------------------------------------------------------------------
@dataclass(frozen=True)
class TopicInfo:
    """One topic of a bag: its message types (ROS 2 spelling) and messages."""

    types: frozenset[str]
    count: int


def _normalise_type(msgtype: str | None) -> str | None:
    """``nav_msgs/Odometry`` (ROS 1 spelling) → ``nav_msgs/msg/Odometry``."""
    if msgtype is None:
        return None
    parts = msgtype.split('/')
    return f'{parts[0]}/msg/{parts[1]}' if len(parts) == 2 else msgtype


def _bag_path(path: Path) -> Path:
    """The path a reader opens: a rosbag2 directory (also given one of its storage files) or
    a ROS 1 ``.bag`` file. Raises BagReadError."""
    if not path.exists():
        raise BagReadError(f'bag {path} does not exist')
    if path.is_dir():
        if not (path / 'metadata.yaml').is_file():
            raise BagReadError(f'{path} is a directory without metadata.yaml: not a rosbag2 bag '
                               '(for a bag without one, run `ros2 bag reindex` on it)')
        return path
    if path.suffix == '.bag':
        return path
    if path.suffix in ('.db3', '.mcap') and (path.parent / 'metadata.yaml').is_file():
        return path.parent
    try:
        with path.open('rb') as f:
            magic = f.read(13)
    except OSError as exc:
        raise BagReadError(f'cannot read {path}: {exc.strerror}') from exc
    if magic == b'#ROSBAG V2.0\n':
        raise BagReadError(f'{path} is a ROS 1 bag but its name does not end in .bag; rename it')
    raise BagReadError(f'{path} is not a bag: give a rosbag2 directory (with metadata.yaml) or '
                       'a ROS 1 .bag file')


def _topic_listing(topics: Mapping[str, TopicInfo]) -> str:
    if not topics:
        return 'the bag has no topics'
    rows = [f'  {name}  [{next(iter(info.types)) if len(info.types) == 1 else "several types"}]'
            f'  {info.count} messages' for name, info in sorted(topics.items())]
    return 'topics in the bag:\n' + '\n'.join(rows)


def _resolve_topic(name: str, topics: Mapping[str, TopicInfo], expected: str, role: str,
                   bag: Path) -> str:
    candidates = [name] + ([name.lstrip('/')] if name.startswith('/') else [f'/{name}'])
    found = next((c for c in candidates if c in topics), None)
    if found is None:
        raise MissingTopicError(f'{role} topic {name} is not in bag {bag}; '
                                f'{_topic_listing(topics)}')
    info = topics[found]
    if info.types != {expected}:
        raise WrongMessageTypeError(f'{role} topic {found} in bag {bag} has type '
                                    f'{", ".join(sorted(info.types))}; expected {expected}')
    if info.count == 0:
        raise EmptyBagError(f'{role} topic {found} in bag {bag} has no messages; '
                            f'{_topic_listing(topics)}')
    return found


#: What the bag libraries raise for unreadable or corrupt bags, besides rosbags'
#: AnyReaderError (rosbag2_py raises RuntimeError).
_READ_ERRORS: tuple[type[BaseException], ...] = (OSError, ValueError, KeyError, EOFError,
                                                 RuntimeError)


def _read_error(path: Path, exc: BaseException) -> BagReadError:
    text = str(exc) if type(exc).__name__ == 'AnyReaderError' else \
        f'{type(exc).__name__}: {exc}'
    return BagReadError(f'cannot read bag {path}: {text}')


class _RosbagsReader:
    """A bag read with rosbags: ``topics`` (name → :class:`TopicInfo`), ``messages(names)``
    ((topic, message) of those topics in log-time order) and ``close()``."""

    def __init__(self, path: Path) -> None:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore

        # Bags that embed no message definitions (rosbag2 before Iron) use Jazzy's.
        self._reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_JAZZY))
        self._reader.open()
        self.topics = {name: TopicInfo(frozenset(_normalise_type(c.msgtype) or '?'
                                                 for c in info.connections), info.msgcount)
                       for name, info in self._reader.topics.items()}

    def messages(self, names: list[str]) -> Iterator[tuple[str, Any]]:
        topics = self._reader.topics
        connections = [c for name in names for c in topics[name].connections]
        deserialize = self._reader.deserialize
        for connection, _log_ns, raw in self._reader.messages(connections=connections):
            yield connection.topic, deserialize(raw, connection.msgtype)

    def close(self) -> None:
        self._reader.close()


def open_bag_reader(path: Path) -> tuple[Any, tuple[type[BaseException], ...]]:
    """A reader of the bag at ``path`` (:class:`_RosbagsReader`'s interface): rosbags' where
    it can be imported, else rosbag2_py's; and what its reads raise. Raises BagReadError, and
    NoBagReaderError saying how to get a reader."""
    bag = _bag_path(path)
    try:
        from rosbags.highlevel import AnyReaderError
        reader_type, errors = _RosbagsReader, (AnyReaderError,) + _READ_ERRORS
    except ImportError:
        reader_type, errors = _ros_reader(path, bag), _READ_ERRORS
    try:
        return reader_type(bag), errors
    except errors as exc:
        raise _read_error(path, exc) from exc


def _ros_reader(path: Path, bag: Path) -> type:
    """rosbag2_py's reader, for a rosbag2 bag where rosbags cannot be imported. Raises
    NoBagReaderError."""
    if bag.suffix == '.bag':
        raise NoBagReaderError(f'{path} is a ROS 1 bag: reading it needs rosbags '
                               f'({GET_ROSBAGS})')
    try:
        from odom_laser_calib.io.rosbag2_py_reader import Rosbag2PyReader
    except ImportError as exc:
        raise NoBagReaderError(f'reading bags needs rosbags ({GET_ROSBAGS}) or ROS 2\'s '
                               f'rosbag2_py ({GET_ROSBAG2_PY}); neither can be imported'
                               ) from exc
    return Rosbag2PyReader


def default_output_directory(bag_path: str | os.PathLike[str]) -> Path:
    """``<bag>_calibration`` beside the bag: ``runs/drive`` → ``runs/drive_calibration``,
    ``runs/drive.bag`` → ``runs/drive_calibration``."""
    p = Path(bag_path).expanduser()
    if p.is_file() and p.suffix in ('.db3', '.mcap') and (p.parent / 'metadata.yaml').is_file():
        p = p.parent
    name = p.stem if p.suffix == '.bag' else p.name
    return p.with_name(f'{name}_calibration')




class InputBag:
    """A bag opened for the calibration's inputs: ``with InputBag(path, ...) as bag:`` then
    ``bag.messages()``. ``joint_states``: the wheels are read from ``joint_states_topic``
    (sensor_msgs/JointState), else from ``odom_topic`` (nav_msgs/Odometry); scans from
    ``scan_topic`` (or each of several, one per laser). On entry the topics are resolved
    (``wheel_topic``, ``scan_topics``, ``scan_topic`` the first; a leading '/' optional) and
    ``total`` is the messages on them. Raises BagError subclasses."""

    def __init__(self, path: str | os.PathLike[str], *, joint_states: bool,
                 odom_topic: str = '/odom', scan_topic: str | Sequence[str] = '/scan',
                 joint_states_topic: str = '/joint_states') -> None:
        self.path = Path(path)
        self._joint_states = joint_states
        scans = (scan_topic,) if isinstance(scan_topic, str) else tuple(scan_topic)
        self._names = (joint_states_topic if joint_states else odom_topic, scans)
        self.wheel_topic = self.scan_topic = ''
        self.scan_topics: tuple[str, ...] = ()
        self.total = 0
        self._reader: Any = None
        self._errors: tuple[type[BaseException], ...] = ()

    def __enter__(self) -> 'InputBag':
        path = self.path
        reader, self._errors = open_bag_reader(path)
        try:
            topics = reader.topics
            if not sum(info.count for info in topics.values()):
                raise EmptyBagError(f'bag {path} has no messages; {_topic_listing(topics)}')
            wheels, scans = self._names
            if self._joint_states:
                self.wheel_topic = _resolve_topic(wheels, topics, JOINT_STATE_TYPE,
                                                  'joint_states', path)
            else:
                self.wheel_topic = _resolve_topic(wheels, topics, ODOMETRY_TYPE, 'odometry',
                                                  path)
            self.scan_topics = tuple(_resolve_topic(name, topics, LASER_SCAN_TYPE, 'scan', path)
                                     for name in scans)
            if len(set(self.scan_topics)) < len(self.scan_topics):
                raise MissingTopicError(f'scan topics {list(scans)} name one topic twice')
            self.scan_topic = self.scan_topics[0]
        except BaseException:
            reader.close()
            raise
        self._reader = reader
        self.total = sum(topics[t].count for t in (self.wheel_topic, *self.scan_topics))
        return self

    def __exit__(self, *exc: object) -> None:
        if self._reader is not None:
            self._reader.close()
            self._reader = None

    def messages(self) -> Iterator[tuple[str, Any]]:
        """(topic, message) of the input topics in log-time order; read errors become
        BagReadError (and only they: the caller's own exceptions pass unchanged)."""
        iterator = self._reader.messages([self.wheel_topic, *self.scan_topics])
        while True:
            try:
                topic, msg = next(iterator)
            except StopIteration:
                return
            except self._errors as exc:
                raise _read_error(self.path, exc) from exc
            yield topic, msg

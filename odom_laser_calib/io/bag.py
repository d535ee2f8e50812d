"""Calibration from a recorded bag: rosbag2 (sqlite3, mcap) or ROS 1, read with ``rosbags``.

The messages go, in bag order (log time), into the node's very pipeline, a
:class:`~odom_laser_calib.pipeline.calibrator.Calibrator` run in the caller's thread
(``threaded=False``): the same keyframe selection, deskew, PL-ICP and estimator. The pipeline
times everything by header stamps, so a bag gives what the live node would have given, only
as fast as the machine allows. No rclpy: rosbag2 messages of the three input types are read
from their CDR bytes by :mod:`odom_laser_calib.io.cdr` (the node's reader), anything else by
``rosbags`` (same field names as rclpy's), and converted here the way
:mod:`odom_laser_calib.ros.conversions` converts rclpy's, with the node's input checks
(frames, finite values), counted by the same reasons.

Entry points: :func:`calibrate_bag` (read, feed, final estimate) and :func:`save_bag_outputs` (the files
``~/save`` writes). Every failure is a :class:`BagError` (a CalibrationError) saying what is
wrong; degenerate data raises the estimator's DegenerateDataError.
"""
from __future__ import annotations

import os
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping

from odom_laser_calib.config import BAG_UPDATE_MIN_GROWTH
from odom_laser_calib.core.estimator import CalibrationResult
from odom_laser_calib.core.plausibility import Plausibility
from odom_laser_calib.core.samples import MotionSample
from odom_laser_calib.errors import CalibrationError, TooFewSamplesError
from odom_laser_calib.io import cdr
from odom_laser_calib.io.cdr import JOINT_STATE_TYPE, LASER_SCAN_TYPE, ODOMETRY_TYPE
from odom_laser_calib.io.outputs import save_outputs
from odom_laser_calib.pipeline.calibrator import CalibrationContext, Calibrator
from odom_laser_calib.pipeline.frontend import Logger, no_log
from odom_laser_calib.pipeline.losses import LossReport, explain_losses

#: Progress callback: (messages read, messages in total on the topics read, samples so far).
Progress = Callable[[int, int, int], None]
#: Messages between progress callbacks.
PROGRESS_EVERY = 500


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


class UnusableMessagesError(BagError):
    """Every message on a topic the calibration needs was rejected (wrong frame, joint names
    or non-finite values); the message says why, with an example."""


# -- reading -------------------------------------------------------------------------------
def _normalise_type(msgtype: str | None) -> str | None:
    """``nav_msgs/Odometry`` (ROS 1 spelling) → ``nav_msgs/msg/Odometry``."""
    if msgtype is None:
        return None
    parts = msgtype.split('/')
    return f'{parts[0]}/msg/{parts[1]}' if len(parts) == 2 else msgtype


def _bag_paths(path: Path) -> list[Path]:
    """The path AnyReader wants: a rosbag2 directory (also given one of its storage files) or
    a ROS 1 ``.bag`` file. Raises BagReadError."""
    if not path.exists():
        raise BagReadError(f'bag {path} does not exist')
    if path.is_dir():
        if not (path / 'metadata.yaml').is_file():
            raise BagReadError(f'{path} is a directory without metadata.yaml: not a rosbag2 bag '
                               '(for a bag without one, run `ros2 bag reindex` on it)')
        return [path]
    if path.suffix == '.bag':
        return [path]
    if path.suffix in ('.db3', '.mcap') and (path.parent / 'metadata.yaml').is_file():
        return [path.parent]
    try:
        with path.open('rb') as f:
            magic = f.read(13)
    except OSError as exc:
        raise BagReadError(f'cannot read {path}: {exc.strerror}') from exc
    if magic == b'#ROSBAG V2.0\n':
        raise BagReadError(f'{path} is a ROS 1 bag but its name does not end in .bag; rename it')
    raise BagReadError(f'{path} is not a bag: give a rosbag2 directory (with metadata.yaml) or '
                       'a ROS 1 .bag file')


def _topic_listing(topics: Mapping[str, Any]) -> str:
    if not topics:
        return 'the bag has no topics'
    rows = [f'  {name}  [{info.msgtype or "several types"}]  {info.msgcount} messages'
            for name, info in sorted(topics.items())]
    return 'topics in the bag:\n' + '\n'.join(rows)


def _resolve_topic(name: str, topics: Mapping[str, Any], expected: str, role: str,
                   bag: Path) -> str:
    candidates = [name] + ([name.lstrip('/')] if name.startswith('/') else [f'/{name}'])
    found = next((c for c in candidates if c in topics), None)
    if found is None:
        raise MissingTopicError(f'{role} topic {name} is not in bag {bag}; '
                                f'{_topic_listing(topics)}')
    info = topics[found]
    types = {_normalise_type(c.msgtype) for c in info.connections} or \
        {_normalise_type(info.msgtype)}
    if types != {expected}:
        raise WrongMessageTypeError(f'{role} topic {found} in bag {bag} has type '
                                    f'{", ".join(sorted(t or "?" for t in types))}; expected '
                                    f'{expected}')
    if info.msgcount == 0:
        raise EmptyBagError(f'{role} topic {found} in bag {bag} has no messages; '
                            f'{_topic_listing(topics)}')
    return found


@dataclass
class BagTimings:
    """Wall time [s] of a run, split: reading and deserialising (and converting), the
    pipeline (keyframes, deskew, PL-ICP and the periodic re-estimates), the final estimate."""

    read_s: float = 0.0
    pipeline_s: float = 0.0
    final_estimate_s: float = 0.0

    @property
    def total_s(self) -> float:
        return self.read_s + self.pipeline_s + self.final_estimate_s


@dataclass
class BagCalibration:
    """What :func:`calibrate_bag` produced; :func:`save_bag_outputs` writes it."""

    bag_path: Path
    result: CalibrationResult
    samples: list[MotionSample]
    #: Every counter of the pipeline (rejections by reason, beams, samples).
    counts: dict[str, int]
    context: CalibrationContext
    #: Messages read per topic.
    messages: dict[str, int]
    timings: BagTimings = field(default_factory=BagTimings)
    #: The plausibility gate's verdict on ``result`` (see ``core.plausibility``).
    plausibility: Plausibility = Plausibility(())
    #: Messages the stamps say never reached the bag, per stream.
    missing: dict[str, int] = field(default_factory=dict)
    #: The dominant losses of scans and intervals, with their causes (``pipeline.losses``).
    losses: LossReport = LossReport(())


@dataclass
class _Feed:
    messages: dict[str, int]
    timings: BagTimings


#: What rosbags raises for unreadable or corrupt bags, besides its AnyReaderError.
_READ_ERRORS: tuple[type[BaseException], ...] = (OSError, ValueError, KeyError, EOFError)


def _read_error(path: Path, exc: BaseException) -> BagReadError:
    text = str(exc) if type(exc).__name__ == 'AnyReaderError' else \
        f'{type(exc).__name__}: {exc}'
    return BagReadError(f'cannot read bag {path}: {text}')


def _messages(reader: Any, connections: list[Any], path: Path) -> Iterator[tuple[Any, Any]]:
    """(connection, deserialised message) in log-time order; read errors become
    BagReadError (and only they: the caller's own exceptions pass unchanged)."""
    from rosbags.highlevel import AnyReaderError

    errors = (AnyReaderError,) + _READ_ERRORS
    iterator = reader.messages(connections=connections)
    deserialize = reader.deserialize
    # rosbag2 holds CDR: the three input types are read by io/cdr.py, anything it cannot
    # read (and ROS 1's serialisation) by rosbags.
    parsers = cdr.PARSERS if reader.is2 else {}
    while True:
        try:
            connection, _log_ns, raw = next(iterator)
            parse = parsers.get(connection.msgtype)
            msg = None
            if parse is not None:
                try:
                    msg = parse(raw)
                except cdr.CdrError:
                    pass
            if msg is None:
                msg = deserialize(raw, connection.msgtype)
        except StopIteration:
            return
        except errors as exc:
            raise _read_error(path, exc) from exc
        yield connection, msg


def _feed(path: Path, calibrator: Calibrator, *, odom_topic: str, scan_topic: str,
          joint_states_topic: str, progress: Progress | None) -> _Feed:
    try:
        from rosbags.highlevel import AnyReader, AnyReaderError
        from rosbags.typesys import Stores, get_typestore
    except ImportError as exc:
        raise BagReadError('reading bags needs the rosbags package: '
                           'pip install rosbags==0.11.9') from exc

    use_joints = calibrator.odometry_config.source == 'joint_states'
    timings = BagTimings()
    t_start = time.perf_counter()
    try:
        # Bags that embed no message definitions (rosbag2 before Iron) use Jazzy's.
        reader = AnyReader(_bag_paths(path), default_typestore=get_typestore(Stores.ROS2_JAZZY))
        reader.open()
    except BagError:
        raise
    except (AnyReaderError,) + _READ_ERRORS as exc:
        raise _read_error(path, exc) from exc
    try:
        topics = reader.topics
        if reader.message_count == 0:
            raise EmptyBagError(f'bag {path} has no messages; {_topic_listing(topics)}')
        if use_joints:
            wheel_topic = _resolve_topic(joint_states_topic, topics, JOINT_STATE_TYPE,
                                         'joint_states', path)
        else:
            wheel_topic = _resolve_topic(odom_topic, topics, ODOMETRY_TYPE, 'odometry', path)
        laser_topic = _resolve_topic(scan_topic, topics, LASER_SCAN_TYPE, 'scan', path)
        connections = topics[wheel_topic].connections + topics[laser_topic].connections
        total = sum(c.msgcount for c in connections)
        messages = {wheel_topic: 0, laser_topic: 0}
        used = {wheel_topic: 0, laser_topic: 0}
        #: The first rejection's explanation per topic, for UnusableMessagesError.
        why: dict[str, str] = {}
        n = 0
        pipeline_s = 0.0
        clock = time.perf_counter
        add_wheels = calibrator.add_joint_state_message if use_joints else \
            calibrator.add_odometry_message
        for connection, msg in _messages(reader, connections, path):
            n += 1
            topic = connection.topic
            messages[topic] += 1
            t0 = clock()
            problem = (calibrator.add_scan_message if topic == laser_topic else add_wheels)(msg)
            pipeline_s += clock() - t0
            if problem:
                why.setdefault(topic, problem)
            else:
                used[topic] += 1
            if progress is not None and n % PROGRESS_EVERY == 0:
                progress(n, total, calibrator.worker.status().n_samples)
        if progress is not None:
            progress(n, total, calibrator.worker.status().n_samples)
    finally:
        reader.close()
    for topic, n_used in used.items():
        if n_used == 0:
            raise UnusableMessagesError(
                f'none of the {messages[topic]} messages on {topic} in bag {path} is usable: '
                f'{why.get(topic, "rejected")}')
    timings.pipeline_s = pipeline_s
    timings.read_s = time.perf_counter() - t_start - pipeline_s
    return _Feed(messages, timings)


def bag_configs(configs: dict[str, Any], *,
                update_min_growth: float = BAG_UPDATE_MIN_GROWTH) -> dict[str, Any]:
    """``configs`` as a bag is calibrated with: re-estimating once the samples grew by
    ``update_min_growth`` or ``estimator.update_min_growth``, whichever is larger (see
    :data:`~odom_laser_calib.config.BAG_UPDATE_MIN_GROWTH`)."""
    node = configs['node']
    growth = max(node.update_min_growth, update_min_growth)
    return {**configs, 'node': replace(node, update_min_growth=growth)}


def calibrate_bag(path: str | os.PathLike[str], configs: dict[str, Any], *,
                  odom_topic: str = '/odom', scan_topic: str = '/scan',
                  joint_states_topic: str = '/joint_states', progress: Progress | None = None,
                  log: Logger = no_log,
                  update_min_growth: float = BAG_UPDATE_MIN_GROWTH) -> BagCalibration:
    """Run the node's pipeline over a bag and take the final estimate.

    ``configs`` is :func:`~odom_laser_calib.parameters.build_configs`'s mapping; its
    ``odometry.source`` says whether ``odom_topic`` (nav_msgs/Odometry) or
    ``joint_states_topic`` (sensor_msgs/JointState, with the configured wheel joint names) is
    read, with ``scan_topic`` (sensor_msgs/LaserScan). The final estimate is refined when
    ``estimator.refine_on_save`` is true, as ``~/save`` does. The pipeline re-estimates as
    :func:`bag_configs` says. ``progress`` is called every
    :data:`PROGRESS_EVERY` messages and at the end. Raises BagError subclasses for unusable
    bags and the estimator's CalibrationError (e.g. DegenerateDataError) when the data
    cannot be calibrated.
    """
    p = Path(path)
    calibrator = Calibrator(bag_configs(configs, update_min_growth=update_min_growth),
                            threaded=False, log=log)
    feed = _feed(p, calibrator, odom_topic=odom_topic, scan_topic=scan_topic,
                 joint_states_topic=joint_states_topic, progress=progress)
    node = calibrator.node_config
    t0 = time.perf_counter()
    samples = calibrator.worker.samples()
    losses = explain_losses(calibrator.all_counts(), scans_received=calibrator.received['scan'])
    try:
        result = calibrator.final_estimate(samples, refine=node.refine_on_save)
    except TooFewSamplesError as exc:
        if losses.driving_helps:
            exc.add_note(_summary(feed, calibrator))
            raise
        # More driving would not help: say what lost the data instead.
        error = TooFewSamplesError(
            f'{len(samples)} motion samples, at least '
            f'{calibrator.estimator_config.min_samples} needed.',
            advice=f'Most of the input was lost: {losses.summary()}.')
        error.add_note(_summary(feed, calibrator))
        raise error from exc
    except CalibrationError as exc:
        exc.add_note(_summary(feed, calibrator))
        if losses.sentences:
            exc.add_note(f'most of the input was lost: {losses.summary()}')
        raise
    feed.timings.final_estimate_s = time.perf_counter() - t0
    context = calibrator.context(source=f'odom-laser-calib bag {p}')
    return BagCalibration(bag_path=p, result=result, samples=samples,
                          counts=calibrator.all_counts(), context=context,
                          messages=feed.messages, timings=feed.timings,
                          plausibility=calibrator.worker.status().plausibility,
                          missing=calibrator.frontend.missing, losses=losses)


def _summary(feed: _Feed, calibrator: Calibrator) -> str:
    """Messages read, samples collected and rejections by reason (beams apart)."""
    counts = calibrator.all_counts()
    read = ', '.join(f'{topic} {n}' for topic, n in feed.messages.items())
    rejected = ', '.join(f'{k} {v}' for k, v in sorted(counts.items())
                         if v and k != 'samples_collected' and not k.startswith('beams_'))
    return (f'messages read: {read}; samples collected: {counts.get("samples_collected", 0)}; '
            f'rejected: {rejected or "none"}')


def default_output_directory(bag_path: str | os.PathLike[str]) -> Path:
    """``<bag>_calibration`` beside the bag: ``runs/drive`` → ``runs/drive_calibration``,
    ``runs/drive.bag`` → ``runs/drive_calibration``."""
    p = Path(bag_path).expanduser()
    if p.is_file() and p.suffix in ('.db3', '.mcap') and (p.parent / 'metadata.yaml').is_file():
        p = p.parent
    name = p.stem if p.suffix == '.bag' else p.name
    return p.with_name(f'{name}_calibration')


def save_bag_outputs(directory: str | os.PathLike[str], run: BagCalibration) -> dict[str, Path]:
    """Write ``calibration.yaml`` and ``samples.jsonl`` (the files of ``~/save``) into
    ``directory``; returns their paths by name. Raises OutputPathError."""
    return save_outputs(directory, run.result, run.samples, run.context)

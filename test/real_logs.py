"""The real robot recordings of ../shared/data (see its README) as rosbag2 (sqlite3) bags,
written as an independent user would have recorded them from ROS drivers, and params files
with the robots' nominal values. No rclpy: messages are built with the ``rosbags`` Jazzy
typestore.

- Mines rover (``*.dat``): /joint_states (sensor_msgs/JointState, wheel angles from the
  cumulative encoder ticks) and /scan (sensor_msgs/LaserScan of the Hokuyo URG-04LX, as
  ``urg_node`` publishes it), both stamped with the line's timestamp (field 0, µs).
- Radish CARMEN logs (``*.clf.bz2``): /odom (nav_msgs/Odometry from ODOM lines) and /scan
  (FLASER lines), stamped with the logger timestamp.

Record (log) times are arrival times, monotone in file order, as a recorder would have
received the messages: a scan after its last beam (rover); for CARMEN, the latest stamp seen
so far in the file, at least 1 ns after the previous message (see :func:`_record_times`).
"""
from __future__ import annotations

import bz2
import dataclasses
import functools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np
import yaml
from carmen import DATA_DIR

from odom_laser_calib.io.bag import JOINT_STATE_TYPE, LASER_SCAN_TYPE, ODOMETRY_TYPE

#: Mines rover: encoder ticks per wheel turn, and the line layout (README).
ROVER_TICKS_PER_TURN = 2000
ROVER_LEFT_FIELD, ROVER_RIGHT_FIELD, ROVER_FIRST_RANGE_FIELD, ROVER_BEAMS = 2, 3, 24, 682
#: Hokuyo URG-04LX as urg_node reports it: 1024 steps per turn, so 2π/1024 between beams.
#: 682 beams span 681 × 360°/1024 = 239.41°, within one beam (0.35°) of the 240° field of
#: view. One sweep takes the 0.1 s period: time_increment = 0.1 s / 1024.
URG_ANGLE_MIN_RAD = -math.radians(120.0)
URG_ANGLE_INCREMENT_RAD = 2.0 * math.pi / 1024
URG_SCAN_TIME_S = 0.1
URG_TIME_INCREMENT_S = URG_SCAN_TIME_S / 1024
#: urg_node's range limits for the URG-04LX; a 0 (no return) becomes NaN as urg_node writes
#: it, and the URG's error codes 1–19 mm stay below range_min (rejected as below_min).
URG_RANGE_MIN_M, URG_RANGE_MAX_M = 0.02, 5.6
#: CARMEN FLASER scans: readings at the logs' 81.83 m "no return" are above this [m]. ACES
#: has no 81.83 but clips at 50.00 (0.8 % of its readings): those stay, as points at 50 m.
CARMEN_RANGE_MIN_M, CARMEN_RANGE_MAX_M, CARMEN_SCAN_TIME_S = 0.01, 50.0, 0.2
LEFT_JOINT, RIGHT_JOINT = 'left_wheel_joint', 'right_wheel_joint'
ODOM_TOPIC, JOINT_STATES_TOPIC, SCAN_TOPIC = '/odom', '/joint_states', '/scan'


def _stamp(typestore: Any, stamp_ns: int, frame_id: str) -> Any:
    t = typestore.types
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    stamp = t['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec)
    return t['std_msgs/msg/Header'](stamp=stamp, frame_id=frame_id)


def _laser_scan(typestore: Any, stamp_ns: int, ranges_m: np.ndarray, *, angle_min: float,
                angle_increment: float, time_increment: float, scan_time: float,
                range_min: float, range_max: float) -> Any:
    return typestore.types[LASER_SCAN_TYPE](
        header=_stamp(typestore, stamp_ns, 'laser'), angle_min=angle_min,
        angle_max=angle_min + (ranges_m.size - 1) * angle_increment,
        angle_increment=angle_increment, time_increment=time_increment, scan_time=scan_time,
        range_min=range_min, range_max=range_max, ranges=ranges_m.astype(np.float32),
        intensities=np.zeros(0, dtype=np.float32))


def _window(stamps_ns: np.ndarray, start_s: float | None, end_s: float | None) -> np.ndarray:
    """Mask of the stamps within [first + start_s, first + end_s)."""
    t = (stamps_ns - stamps_ns.min()) * 1e-9
    keep = np.ones(t.shape, dtype=bool)
    if start_s is not None:
        keep &= t >= start_s
    if end_s is not None:
        keep &= t < end_s
    return keep


def _write(bag_dir: Path, topics: dict[str, str],
           messages: Iterator[tuple[str, int, Any]], typestore: Any) -> Path:
    """``(topic, record time [ns], message)`` into a new rosbag2 sqlite3 bag ``bag_dir``."""
    from rosbags.rosbag2 import StoragePlugin, Writer

    with Writer(bag_dir, version=Writer.VERSION_LATEST,
                storage_plugin=StoragePlugin.SQLITE3) as writer:
        conns = {topic: writer.add_connection(topic, msgtype, typestore=typestore)
                 for topic, msgtype in topics.items()}
        for topic, record_ns, msg in messages:
            writer.write(conns[topic], int(record_ns),
                         typestore.serialize_cdr(msg, topics[topic]))
    return bag_dir


def _typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_JAZZY)


def write_rover_bag(dat_path: Path, bag_dir: Path, *, start_s: float | None = None,
                    end_s: float | None = None) -> Path:
    """A Mines rover drive as a new bag ``bag_dir``: /joint_states (left_wheel_joint,
    right_wheel_joint; cumulative ticks × 2π/2000 [rad]) and /scan (682 beams from −120°,
    counter-clockwise, mm → m, 0 → NaN), both stamped with field 0 [µs]; a scan is recorded
    after its last beam. ``start_s``/``end_s``: only lines that long after the first."""
    rows = np.loadtxt(dat_path)  # field 7 is not an integer
    stamps_ns = rows[:, 0].astype(np.int64) * 1000
    keep = _window(stamps_ns, start_s, end_s)
    ticks = rows[keep][:, [ROVER_LEFT_FIELD, ROVER_RIGHT_FIELD]]
    mm = rows[keep][:, ROVER_FIRST_RANGE_FIELD:ROVER_FIRST_RANGE_FIELD + ROVER_BEAMS]
    ts = _typestore()
    js = ts.types[JOINT_STATE_TYPE]
    sweep_ns = int(round((ROVER_BEAMS - 1) * URG_TIME_INCREMENT_S * 1e9))
    out: list[tuple[str, int, Any]] = []
    for stamp, wheel_ticks, line_mm in zip(stamps_ns[keep], ticks, mm):
        out.append((JOINT_STATES_TOPIC, stamp, js(
            header=_stamp(ts, stamp, ''), name=[LEFT_JOINT, RIGHT_JOINT],
            position=wheel_ticks * (2.0 * math.pi / ROVER_TICKS_PER_TURN),
            velocity=np.zeros(0), effort=np.zeros(0))))
        out.append((SCAN_TOPIC, stamp + sweep_ns, _laser_scan(
            ts, stamp, np.where(line_mm == 0, np.nan, line_mm * 1e-3),
            angle_min=URG_ANGLE_MIN_RAD, angle_increment=URG_ANGLE_INCREMENT_RAD,
            time_increment=URG_TIME_INCREMENT_S, scan_time=URG_SCAN_TIME_S,
            range_min=URG_RANGE_MIN_M, range_max=URG_RANGE_MAX_M)))
    out.sort(key=lambda m: m[1])  # stable: a joint state before a scan recorded with it
    return _write(Path(bag_dir), {JOINT_STATES_TOPIC: JOINT_STATE_TYPE,
                                  SCAN_TOPIC: LASER_SCAN_TYPE}, iter(out), ts)


def carmen_lines(clf_bz2_path: Path) -> list[list[str]]:
    """The fields of a CARMEN log's ODOM and FLASER lines, in file order."""
    with bz2.open(clf_bz2_path, 'rt') as f:
        return [w for w in (line.split() for line in f) if w and w[0] in ('ODOM', 'FLASER')]


def _record_times(stamps_ns: np.ndarray) -> np.ndarray:
    """Arrival times in file order: no earlier than any stamp before (a message cannot arrive
    before one that came ahead of it was sent) and 1 ns after the previous one, so that
    readers keep the file order."""
    out = np.maximum.accumulate(stamps_ns)
    for i in range(1, out.size):
        out[i] = max(out[i], out[i - 1] + 1)
    return out


@dataclass(frozen=True)
class CarmenRecord:
    """One message of a CARMEN log: an odometry pose (``pose`` (x [m], y [m], θ [rad])) or a
    scan (``ranges_m``, from ``angle_min_rad`` every ``angle_increment_rad``), stamped
    ``stamp_ns`` (the logger timestamp plus the log's constant ipc − logger difference, so
    that no stamp is 0, which ROS reads as unset)."""

    stamp_ns: int
    pose: tuple[float, float, float] | None = None
    ranges_m: np.ndarray | None = None
    angle_min_rad: float = -math.pi / 2
    angle_increment_rad: float = 0.0

    @property
    def is_scan(self) -> bool:
        return self.ranges_m is not None


def carmen_records(clf_bz2_path: Path, *, odometry: str = 'odom') -> list[CarmenRecord]:
    """The ODOM and FLASER lines as records, in file order. ``odometry='flaser'``: instead of
    the ODOM lines, the odometry pose each FLASER line carries, at the scan's own stamp (the
    pairing the robot made when it logged the scan), just before its scan."""
    lines = carmen_lines(clf_bz2_path)
    epoch_s = float(lines[0][-3]) - float(lines[0][-1])
    out = []
    for w in lines:
        stamp = int(round((float(w[-1]) + epoch_s) * 1e9))
        if w[0] == 'ODOM':
            if odometry == 'odom':
                out.append(CarmenRecord(stamp, pose=tuple(float(v) for v in w[1:4])))
            continue
        n = int(w[1])
        if odometry == 'flaser':
            out.append(CarmenRecord(stamp, pose=tuple(float(v) for v in w[5 + n:8 + n])))
        out.append(CarmenRecord(stamp, ranges_m=np.array(w[2:2 + n], dtype=np.float64),
                                angle_increment_rad=math.pi / (n - 1)))
    return out


#: Event-triggered logging: a FLASER line (with its odometry) is written once the robot moved
#: this far or turned this much since the last line written [m, rad].
EVENT_TRANSLATION_M, EVENT_ROTATION_RAD = 0.2, math.radians(5.0)


def by_motion(records: list[CarmenRecord]) -> list[CarmenRecord]:
    """Records with odometry of each scan (``odometry='flaser'``) as an event-triggered
    logger writes them: a scan and its pose only once the pose moved
    :data:`EVENT_TRANSLATION_M` or turned :data:`EVENT_ROTATION_RAD` since the last one
    kept; nothing while the robot stands."""
    out: list[CarmenRecord] = []
    last = None
    for odom, scan in zip(records[::2], records[1::2]):
        x, y, th = odom.pose
        if last is not None and math.hypot(x - last[0], y - last[1]) < EVENT_TRANSLATION_M \
                and abs(math.remainder(th - last[2], 2 * math.pi)) < EVENT_ROTATION_RAD:
            continue
        last = odom.pose
        out += [odom, scan]
    return out


#: An interlacing scanner (a SICK LMS at 0.25°): 1° between beams, four sweeps starting a
#: quarter of a degree apart, the first of 181 beams, the others of 180 [rad].
INTERLACE_STARTS_RAD = tuple(math.radians(-90.0 + 0.25 * k) for k in range(4))
INTERLACE_INCREMENT_RAD = math.radians(1.0)
#: Neighbouring readings farther apart than this are not one surface: no reading is
#: interpolated between them (the nearer in angle is taken) [m].
INTERLACE_SURFACE_M = 0.05


def interlaced(records: list[CarmenRecord]) -> list[CarmenRecord]:
    """Every scan resampled onto the grid of an interlacing scanner, the k-th scan onto
    start angle ``INTERLACE_STARTS_RAD[k % 4]``: linearly between the two readings around a
    beam where they lie on one surface, else the reading nearer in angle."""
    out, k = [], 0
    for r in records:
        if not r.is_scan:
            out.append(r)
            continue
        start = INTERLACE_STARTS_RAD[k % 4]
        n = 181 if k % 4 == 0 else 180
        k += 1
        angles = start + INTERLACE_INCREMENT_RAD * np.arange(n)
        u = (angles - r.angle_min_rad) / r.angle_increment_rad
        i = np.clip(np.floor(u).astype(int), 0, r.ranges_m.size - 2)
        w = u - i
        a, b = r.ranges_m[i], r.ranges_m[i + 1]
        ranges = np.where(np.abs(a - b) <= INTERLACE_SURFACE_M, a + w * (b - a),
                          np.where(w < 0.5, a, b))
        out.append(CarmenRecord(r.stamp_ns, ranges_m=ranges, angle_min_rad=start,
                                angle_increment_rad=INTERLACE_INCREMENT_RAD))
    return out


#: A logger that writes each scan in the tick of an odometry message stamps it this long
#: after that message's line [ns].
LOGGER_TICK_NS = 200_000


def logger_order(records: list[CarmenRecord]) -> list[CarmenRecord]:
    """Each scan stamped :data:`LOGGER_TICK_NS` after the odometry message nearest its own
    stamp (one more tick for each scan already written after that message), as one logger
    that writes both streams in its ticks stamps them."""
    odom = np.array([r.stamp_ns for r in records if not r.is_scan])
    used: dict[int, int] = {}
    out = []
    for r in records:
        if r.is_scan:
            i = int(np.argmin(np.abs(odom - r.stamp_ns)))
            used[i] = used.get(i, 0) + 1
            r = dataclasses.replace(r, stamp_ns=int(odom[i]) + used[i] * LOGGER_TICK_NS)
        out.append(r)
    return sorted(out, key=lambda r: r.stamp_ns)


def jittered(records: list[CarmenRecord], *, seed: int = 0) -> list[CarmenRecord]:
    """Each scan's stamp moved by −1, 0 or +1 median odometry periods at random, as a
    driver that pairs a scan with a neighbouring odometry message and takes its time; the
    records in stamp order."""
    odom = np.array([r.stamp_ns for r in records if not r.is_scan])
    period = int(np.median(np.diff(odom)))
    rng = np.random.default_rng(seed)
    out = [dataclasses.replace(r, stamp_ns=r.stamp_ns + int(rng.integers(-1, 2)) * period)
           if r.is_scan else r for r in records]
    return sorted(out, key=lambda r: r.stamp_ns)


def write_carmen_bag(clf_bz2_path: Path, bag_dir: Path, *, start_s: float | None = None,
                     end_s: float | None = None, odometry: str = 'odom',
                     derive: Callable[[list[CarmenRecord]], list[CarmenRecord]] | None = None
                     ) -> Path:
    """A Radish CARMEN log as a new bag ``bag_dir``: /odom (frame odom → base_link, the
    records' poses) and /scan (frame laser, range_max 50 m) from :func:`carmen_records`
    (``odometry``), changed by ``derive`` (e.g. :func:`by_motion`), recorded at
    :func:`_record_times`. ``start_s``/``end_s``: only messages stamped that long after the
    first."""
    records = carmen_records(clf_bz2_path, odometry=odometry)
    if derive is not None:
        records = derive(records)
    stamps_ns = np.array([r.stamp_ns for r in records])
    record_ns = _record_times(stamps_ns)
    keep = _window(stamps_ns, start_s, end_s)
    ts = _typestore()
    t = ts.types
    zeros36 = np.zeros(36, dtype=np.float64)
    vec = t['geometry_msgs/msg/Vector3']

    def messages() -> Iterator[tuple[str, int, Any]]:
        for r, record, kept in zip(records, record_ns, keep):
            if not kept:
                continue
            if r.is_scan:
                yield SCAN_TOPIC, record, _laser_scan(
                    ts, r.stamp_ns, r.ranges_m, angle_min=r.angle_min_rad,
                    angle_increment=r.angle_increment_rad, time_increment=0.0,
                    scan_time=CARMEN_SCAN_TIME_S, range_min=CARMEN_RANGE_MIN_M,
                    range_max=CARMEN_RANGE_MAX_M)
                continue
            x, y, th = r.pose
            pose = t['geometry_msgs/msg/Pose'](
                position=t['geometry_msgs/msg/Point'](x=x, y=y, z=0.0),
                orientation=t['geometry_msgs/msg/Quaternion'](
                    x=0.0, y=0.0, z=math.sin(0.5 * th), w=math.cos(0.5 * th)))
            twist = t['geometry_msgs/msg/Twist'](linear=vec(x=0.0, y=0.0, z=0.0),
                                                 angular=vec(x=0.0, y=0.0, z=0.0))
            yield ODOM_TOPIC, record, t[ODOMETRY_TYPE](
                header=_stamp(ts, r.stamp_ns, 'odom'), child_frame_id='base_link',
                pose=t['geometry_msgs/msg/PoseWithCovariance'](pose=pose, covariance=zeros36),
                twist=t['geometry_msgs/msg/TwistWithCovariance'](twist=twist,
                                                                covariance=zeros36))

    return _write(Path(bag_dir), {ODOM_TOPIC: ODOMETRY_TYPE, SCAN_TOPIC: LASER_SCAN_TYPE},
                  messages(), ts)


#: Node parameters per robot kind (names of odom_laser_calib.parameters). CARMEN odometry is
#: poses: the radii and base are relative to these nominal values (unknown for those robots).
NOMINAL_PARAMETERS: dict[str, dict[str, Any]] = {
    'rover': {'odometry.source': 'joint_states', 'odometry.nominal_wheel_radius': 0.077,
              'odometry.nominal_wheel_base': 0.330, 'initial.laser_x': 0.145},
    'carmen': {'odometry.source': 'odom', 'odometry.nominal_wheel_radius': 0.1,
               'odometry.nominal_wheel_base': 0.5},
}


def params_file(robot: str, path: Path) -> Path:
    """Write the node's params file (``/**`` → ``ros__parameters``, as
    config/calibration.yaml) for ``robot`` (a key of :data:`NOMINAL_PARAMETERS`) at
    ``path``."""
    document = {'/**': {'ros__parameters': dict(NOMINAL_PARAMETERS[robot])}}
    Path(path).write_text(f'# Nominal values of the {robot} recordings (../shared/data/README.md)\n'
                          + yaml.safe_dump(document, sort_keys=False))
    return Path(path)


@dataclass
class RealLog:
    """One recording: its file in :data:`DATA_DIR`, its bag writer and its robot kind."""

    file: str
    writer: Callable[..., Path]
    robot: str

    @property
    def path(self) -> Path:
        return DATA_DIR / self.file

    @functools.cached_property
    def duration_s(self) -> float:
        """Span of the recording's stamps [s]."""
        if self.robot == 'rover':
            t = np.loadtxt(self.path, usecols=0) * 1e-6
        else:
            t = np.array([float(w[-1]) for w in carmen_lines(self.path)])
        return float(t.max() - t.min())

    def write_bag(self, bag_dir: Path, **window: float | None) -> Path:
        """:attr:`writer` of this recording (``start_s``, ``end_s``) into ``bag_dir``."""
        return self.writer(self.path, bag_dir, **window)


def _carmen(**options: Any) -> Callable[..., Path]:
    return functools.partial(write_carmen_bag, **options)


REAL_LOGS: dict[str, RealLog] = {
    'rover1': RealLog('mines-rover-exp1.dat', write_rover_bag, 'rover'),
    'rover2': RealLog('mines-rover-exp2.dat', write_rover_bag, 'rover'),
    'aces': RealLog('aces-raw.clf.bz2', write_carmen_bag, 'carmen'),
    'intel': RealLog('intel-raw.clf.bz2', write_carmen_bag, 'carmen'),
    'intel-flaser': RealLog('intel-raw.clf.bz2', _carmen(odometry='flaser'), 'carmen'),
}
#: Cases derived from the recordings for what real timing does (issue 24): odometry only in
#: the scans' lines, event-triggered logging, an interlacing scanner, one logger's ticks,
#: scans paired with a neighbouring odometry message.
DERIVED_LOGS: dict[str, RealLog] = {
    'aces-flaser': RealLog('aces-raw.clf.bz2', _carmen(odometry='flaser'), 'carmen'),
    'intel-events': RealLog('intel-raw.clf.bz2', _carmen(odometry='flaser', derive=by_motion),
                            'carmen'),
    'aces-interlaced': RealLog('aces-raw.clf.bz2', _carmen(derive=interlaced), 'carmen'),
    'aces-logger': RealLog('aces-raw.clf.bz2', _carmen(derive=logger_order), 'carmen'),
    'aces-jitter': RealLog('aces-raw.clf.bz2', _carmen(derive=jittered), 'carmen'),
}
REAL_LOGS.update(DERIVED_LOGS)


def skip_reason(name: str) -> str:
    """Why a test of recording ``name`` must be skipped ('' when its file is there)."""
    path = REAL_LOGS[name].path
    return '' if path.is_file() else \
        f'{path} not found: the real-data logs live in ../shared/data beside the project'


class Runs:
    """Each recording (or half of one) converted and calibrated once per test session, in
    ``folder`` (tests are skipped, with the reason, without ../shared/data)."""

    def __init__(self, folder: Path) -> None:
        self._folder = folder
        self._runs: dict[str, Any] = {}

    def get(self, name: str, *, half: int | None = None) -> Any:
        """The BagCalibration of recording ``name`` (``half`` 0 or 1: that half of it), or
        the TooFewSamplesError it raised."""
        import pytest

        from odom_laser_calib.errors import TooFewSamplesError
        from odom_laser_calib.parameters import build_configs
        from odom_laser_calib.session.bag import calibrate_bag

        key = f'{name}-{half}'
        if key not in self._runs:
            reason = skip_reason(name)
            if reason:
                pytest.skip(reason)
            log = REAL_LOGS[name]
            window: dict[str, float | None] = {}
            if half is not None:
                middle_s = log.duration_s / 2
                window = {'end_s': middle_s} if half == 0 else {'start_s': middle_s}
            bag = log.write_bag(self._folder / key, **window)
            topics = {'joint_states_topic': '/joint_states'} if log.robot == 'rover' else {}
            configs = build_configs(dict(NOMINAL_PARAMETERS[log.robot]))
            try:
                self._runs[key] = calibrate_bag(bag, configs, **topics)
            except TooFewSamplesError as exc:
                self._runs[key] = exc
        return self._runs[key]


def estimate_values(run: Any) -> tuple[np.ndarray, np.ndarray]:
    """The six parameters and δ of a BagCalibration, and their σ (NaN where δ is not
    estimated)."""
    result = run.result
    t = result.time_offset
    values = np.append(result.estimate.params, t.value_s if t.estimated else np.nan)
    std = np.append(result.estimate.std, t.std_s if t.estimated else np.nan)
    return values, std


def agreement(a: Any, b: Any) -> np.ndarray:
    """(a − b) / combined σ per parameter and δ of two BagCalibrations (NaN where δ is not
    estimated)."""
    (va, sa), (vb, sb) = estimate_values(a), estimate_values(b)
    return (va - vb) / np.hypot(sa, sb)

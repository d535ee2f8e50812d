"""Feeding simulator events straight to a Calibrator (the node's pipeline, without DDS), and
measuring what comes out against the simulator's ground truth."""
from __future__ import annotations

from types import SimpleNamespace
from typing import Callable, Iterable

import numpy as np

from odom_laser_calib.core import se2
from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.pipeline.calibrator import Calibrator
from odom_laser_calib.sim.stream import JointEvent, OdomEvent, ScanEvent, laser_poses


def feed(calibrator: Calibrator, events: Iterable, *, source: str = 'odom',
         after_scan: Callable[[], object] | None = None) -> None:
    """Odometry from ``source`` ('odom' poses or 'joint_states' wheel angles) and every scan,
    in stream order; ``after_scan`` runs after each scan (e.g. to wait for the worker)."""
    for ev in events:
        if isinstance(ev, OdomEvent) and source == 'odom':
            calibrator.add_odometry_pose(ev.stamp_ns, ev.pose)
        elif isinstance(ev, JointEvent) and source == 'joint_states':
            calibrator.add_wheel_angles(ev.stamp_ns, *ev.positions_rad)
        elif isinstance(ev, ScanEvent):
            calibrator.add_scan(ev.scan)
            if after_scan is not None:
                after_scan()


def truth_array(stream) -> np.ndarray:
    """The six true parameters of a simulated drive, in PARAM_NAMES order."""
    return np.array([stream.truth[n] for n in PARAM_NAMES])


def z_scores(result, stream) -> np.ndarray:
    """(estimate − truth) / reported σ, per parameter."""
    return (result.estimate.params - truth_array(stream)) / result.estimate.std


def laser_motion_errors_m(samples, stream) -> np.ndarray:
    """Per sample, the distance [m] between its scan-matched laser motion and the TRUE laser
    motion over the interval its wheel steps cover (``start_ns`` plus their duration): large
    when a sample pairs the wheel motion of one interval with the laser motion of another."""
    traj, cfg = stream.trajectory, stream.config
    out = np.empty(len(samples))
    for k, s in enumerate(samples):
        t = np.array([s.start_ns, s.start_ns + int(round(s.wheel_steps[:, 2].sum() * 1e9))])
        t = np.minimum(t, traj.times_ns[-1])
        a, b = laser_poses(traj.pose_at(t), cfg)
        out[k] = float(np.hypot(*(s.laser_motion[:2] - se2.between(a, b)[:2])))
    return out


def _header(stamp_ns: int, frame_id: str) -> SimpleNamespace:
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=nanosec), frame_id=frame_id)


def odometry_message(ev: OdomEvent) -> SimpleNamespace:
    """A duck-typed nav_msgs/Odometry (the pipeline reads fields, not types)."""
    x, y, yaw = ev.pose
    return SimpleNamespace(
        header=_header(ev.stamp_ns, 'odom'), child_frame_id='base_link',
        pose=SimpleNamespace(pose=SimpleNamespace(
            position=SimpleNamespace(x=x, y=y, z=0.0),
            orientation=SimpleNamespace(x=0.0, y=0.0, z=np.sin(yaw / 2), w=np.cos(yaw / 2)))))


def joint_state_message(ev: JointEvent) -> SimpleNamespace:
    """A duck-typed sensor_msgs/JointState of the default wheel joints."""
    return SimpleNamespace(header=_header(ev.stamp_ns, ''),
                           name=['left_wheel_joint', 'right_wheel_joint'],
                           position=list(ev.positions_rad))


def scan_message(ev: ScanEvent) -> SimpleNamespace:
    """A duck-typed sensor_msgs/LaserScan."""
    s = ev.scan
    return SimpleNamespace(
        header=_header(s.stamp_ns, 'laser'), angle_min=s.angle_min_rad,
        angle_increment=s.angle_increment_rad, time_increment=s.time_increment_s,
        scan_time=s.scan_time_s, range_min=s.range_min_m, range_max=s.range_max_m,
        ranges=s.ranges_m)

"""Feeding simulator events straight to a Calibrator (the node's pipeline, without DDS)."""
from __future__ import annotations

from typing import Callable, Iterable

from odom_laser_calib.pipeline.calibrator import Calibrator
from odom_laser_calib.sim.stream import JointEvent, OdomEvent, ScanEvent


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

"""The laser's paths for a live display (the node's ``~/paths/*``), without ROS.

The same trajectories as the report picture (:mod:`odom_laser_calib.io.picture.trajectories`),
placed in a world frame: the laser from scan matching, and the laser as the wheel odometry
predicts it (Censi et al. 2013, eq. 2: ``⊖ℓ ⊕ r ⊕ ℓ``) before calibration (nominal values,
initial laser pose) and after (the estimate). All start where the robot's odometry was at
the first sample's start (``anchor``, the base pose in the world frame): the laser from scan
matching and the calibrated odometry at ``anchor ⊕ ℓ̂``, the uncalibrated one at
``anchor ⊕ ℓ₀``, so that in the odometry frame the 'before' path follows the robot's own
odometry, offset by the laser's initial pose. Chain breaks are bridged: each chain continues
from the end of the one before, as in the picture.
"""
from __future__ import annotations

import bisect
import math
from collections import deque

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odom_laser_calib.core import se2
from odom_laser_calib.core.likelihood import predict_laser_motion
from odom_laser_calib.core.samples import MotionSamples
from odom_laser_calib.io.picture.trajectories import chain_poses

LASER, BEFORE, AFTER = 'laser', 'odometry_before', 'odometry_after'


def laser_paths(samples: MotionSamples, *, before_params: ArrayLike,
                after_params: ArrayLike | None = None,
                inlier_mask: NDArray[np.bool_] | None = None,
                anchor_pose: ArrayLike = (0.0, 0.0, 0.0)) -> dict[str, NDArray[np.float64]]:
    """``{LASER, BEFORE[, AFTER]: (N + 1, 3)}`` laser poses (x [m], y [m], θ [rad]) in the
    world frame of ``anchor_pose`` (the base pose there at the first sample's start).

    ``before_params`` / ``after_params``: the six parameters (r_L, r_R, b, ℓ_x, ℓ_y, ℓ_θ)
    before calibration and of the estimate (None: no AFTER path). Over the samples outside
    ``inlier_mask`` (wheel slip, bad matches) the odometry paths take the scan-matching
    motion, as in the picture."""
    if len(samples) == 0:
        raise ValueError('no samples: no path')
    before = np.asarray(before_params, dtype=float)
    anchor = np.asarray(anchor_pose, dtype=float).reshape(3)

    def placed(start_laser: NDArray, motions: NDArray) -> NDArray[np.float64]:
        start = se2.compose(anchor, start_laser)
        poses = chain_poses(motions)
        return se2.compose(start, poses)

    def odometry(params: NDArray) -> NDArray[np.float64]:
        motion = predict_laser_motion(params, samples)
        if inlier_mask is not None:
            motion[~inlier_mask] = samples.laser_motion[~inlier_mask]
        return placed(params[3:6], motion)

    laser_at = before[3:6] if after_params is None else np.asarray(after_params, float)[3:6]
    out = {LASER: placed(laser_at, samples.laser_motion), BEFORE: odometry(before)}
    if after_params is not None:
        out[AFTER] = odometry(np.asarray(after_params, dtype=float))
    return out


class PoseHistory:
    """The robot's odometry poses (x [m], y [m], yaw [rad]) over the drive, one per
    ``period_ns`` of stamps (at most ``max_poses``, oldest dropped), to look up where the
    robot was at a sample's start. Not thread-safe: one writer, readers under its lock."""

    def __init__(self, *, period_ns: int = 100_000_000, max_poses: int = 200_000) -> None:
        self._period_ns = period_ns
        self._stamps: deque[int] = deque(maxlen=max_poses)
        self._poses: deque[tuple[float, float, float]] = deque(maxlen=max_poses)

    def add(self, stamp_ns: int, pose: tuple[float, float, float]) -> None:
        if self._stamps and stamp_ns < self._stamps[-1] + self._period_ns:
            if stamp_ns < self._stamps[-1]:  # time went back (a bag looping): start again
                self.clear()
            else:
                return
        self._stamps.append(int(stamp_ns))
        self._poses.append(pose)

    def clear(self) -> None:
        self._stamps.clear()
        self._poses.clear()

    def at(self, stamp_ns: int) -> tuple[float, float, float] | None:
        """The pose at ``stamp_ns``, interpolated between the kept ones; None outside them."""
        if not self._stamps or not self._stamps[0] <= stamp_ns <= self._stamps[-1]:
            return None
        stamps = self._stamps
        i = bisect.bisect_left(stamps, stamp_ns)
        if stamps[i] == stamp_ns:
            return self._poses[i]
        t0, t1 = stamps[i - 1], stamps[i]
        a, b = self._poses[i - 1], self._poses[i]
        w = (stamp_ns - t0) / (t1 - t0)
        dyaw = math.remainder(b[2] - a[2], 2.0 * math.pi)
        return (a[0] + w * (b[0] - a[0]), a[1] + w * (b[1] - a[1]), a[2] + w * dyaw)

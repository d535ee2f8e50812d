"""The node's pipeline without ROS: odometry and scans in, motion samples and estimates out.

One class serves the node (``threaded=True``: keyframes go through the bounded queue to the
ICP worker thread) and offline use, bags and tests (``threaded=False``: each keyframe is
processed in the caller), so both run the very same keyframe selection, deskew, PL-ICP and
estimator. Not thread-safe on the input side: the node calls it under its own lock.
"""
from __future__ import annotations

import dataclasses
from collections import Counter
from typing import Any

import numpy as np

from .estimator import CalibrationResult
from .odom_buffer import WheelAnglesFromPoses
from .pipeline import Frontend, KeyframeJob, Logger, SampleCollector, _no_log
from .samples import MotionSample
from .scan import LaserScanData
from .worker import CalibrationWorker


class Calibrator:
    """``configs`` is :func:`odom_laser_calib.parameters.build_configs`'s mapping."""

    def __init__(self, configs: dict[str, Any], *, threaded: bool, log: Logger = _no_log) -> None:
        odo, node = configs['odometry'], configs['node']
        self.odometry_config, self.node_config = odo, node
        self.estimator_config = configs['estimator']
        self.frontend = Frontend(odo, configs['keyframes'], log=log)
        self._poses = WheelAnglesFromPoses(nominal_wheel_radius_m=odo.nominal_wheel_radius_m,
                                           nominal_wheel_base_m=odo.nominal_wheel_base_m)
        initial = np.array([odo.nominal_wheel_radius_m, odo.nominal_wheel_radius_m,
                            odo.nominal_wheel_base_m, node.initial_laser_x_m,
                            node.initial_laser_y_m, node.initial_laser_yaw_rad])
        collector = SampleCollector(scan_config=configs['scan'], icp_config=configs['icp'],
                                    max_samples=node.max_samples, deskew=node.deskew,
                                    use_scan_covariance=node.use_scan_covariance)
        self.worker = CalibrationWorker(collector, self.estimator_config,
                                        queue_size=node.queue_size,
                                        update_period_s=node.update_period_s,
                                        initial_params=initial)
        self._threaded = threaded
        self.frozen = False
        self.counts: Counter[str] = Counter()
        if threaded:
            self.worker.start()

    def stop(self) -> None:
        self.worker.stop()

    # -- inputs ----------------------------------------------------------------------------
    def add_odometry_pose(self, stamp_ns: int, pose: tuple[float, float, float]) -> None:
        """A base pose of the robot's own odometry (x [m], y [m], yaw [rad])."""
        self.add_wheel_angles(stamp_ns, *self._poses.update(pose))

    def add_wheel_angles(self, stamp_ns: int, left_rad: float, right_rad: float) -> None:
        self._submit(self.frontend.add_wheels(stamp_ns, left_rad, right_rad))

    def add_scan(self, scan: LaserScanData) -> None:
        if self.frozen:
            self.counts['scans_while_frozen'] += 1
            return
        self._submit(self.frontend.add_scan(scan))

    def _submit(self, jobs: list[KeyframeJob]) -> None:
        if not jobs or self.frozen:
            return
        # Keyframe selection predicts the motion with the latest wheel parameters.
        self.frontend.wheel_params = tuple(float(v) for v in self.worker.prediction_params()[:3])
        for job in jobs:
            if not self._threaded:
                self.frontend.accept(job)
                self.worker.process(job)
            elif self.worker.submit(job):
                self.frontend.accept(job)
            else:
                self.counts['keyframe_queue_full'] += 1

    # -- control ---------------------------------------------------------------------------
    def freeze(self, on: bool) -> None:
        """Stop collecting scans; resuming starts a new keyframe chain."""
        if self.frozen and not on:
            self.frontend.restart_chain()
            self.worker.restart_chain()
        self.frozen = on

    def reset(self) -> None:
        """Drop all samples, odometry, counts and the estimate; collect again."""
        self.frozen = False
        self.frontend.reset()
        self.frontend.counts.clear()
        self.counts.clear()
        self._poses.reset()
        self.worker.reset()

    def all_counts(self) -> dict[str, int]:
        """Every counter of the pipeline: front-end, worker and this class's."""
        merged = Counter(self.frontend.counts) + self.counts
        merged.update(self.worker.status().counts)
        return dict(merged)

    def rejected_intervals(self) -> int:
        """Keyframes and intervals that gave no sample (outliers of the estimate excluded)."""
        return sum(v for k, v in self.all_counts().items()
                   if k.startswith(('icp_', 'scan_', 'interval_', 'keyframe_')))

    def final_estimate(self, samples: list[MotionSample], *, refine: bool) -> CalibrationResult:
        """Estimate on ``samples`` (e.g. ``worker.samples()``) with the configured outlier
        rejection. Raises CalibrationError (the samples stay)."""
        return self.worker.solve(dataclasses.replace(self.estimator_config, refine=refine),
                                 samples)


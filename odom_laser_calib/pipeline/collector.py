"""The ICP worker's side of the pipeline: keyframe scans in, motion samples out.

:class:`SampleCollector` preprocesses and deskews each keyframe scan, matches it against the
previous keyframe with PL-ICP from the odometry prediction ``⊖ℓ ⊕ r(wheels) ⊕ ℓ`` (Censi et
al. 2013, eq. 2) under the current estimate, and appends a
:class:`~odom_laser_calib.core.samples.MotionSample`. Every rejection is counted by its reason.
"""
from __future__ import annotations

from collections import Counter, deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from odom_laser_calib.config import IcpConfig, ScanConfig
from odom_laser_calib.core import se2
from odom_laser_calib.core.odometry import arc_motion, compose_segments, integrate_path
from odom_laser_calib.core.samples import MotionSample
from odom_laser_calib.errors import DeskewError
from odom_laser_calib.matching.plicp import ReferenceScan, match
from odom_laser_calib.matching.scan import PreparedScan, deskew, preprocess, scan_problem
from odom_laser_calib.pipeline.frontend import KeyframeJob
from odom_laser_calib.pipeline.keyframes import Decision


@dataclass
class SampleCollector:
    """PL-ICP between consecutive keyframes → motion samples (bounded, oldest dropped)."""

    scan_config: ScanConfig = ScanConfig()
    icp_config: IcpConfig = IcpConfig()
    max_samples: int = 20000
    deskew: bool = True
    use_scan_covariance: bool = False
    samples: deque[MotionSample] = field(default_factory=deque)
    counts: Counter[str] = field(default_factory=Counter)
    _reference: ReferenceScan | None = None
    _reference_stamp_ns: int = 0

    def reset(self, *, drop_samples: bool) -> None:
        self._reference = None
        if drop_samples:
            self.samples.clear()

    def restart_chain(self) -> None:
        self._reference = None

    def process(self, job: KeyframeJob, params: NDArray[np.float64]) -> str:
        """Handle one keyframe with ``params`` = (r_L, r_R, b, ℓ_x, ℓ_y, ℓ_θ) for the
        predictions; returns 'sample', 'reference' or the reason the keyframe gave nothing."""
        if scan_problem(job.scan, self.scan_config):
            return self._fail('scan_unusable')
        prepared = preprocess(job.scan, self.scan_config)
        for reason, n in prepared.rejected.items():
            if n:
                self.counts[f'beams_{reason}'] += n
        if prepared.n_points < self.icp_config.min_correspondences:
            return self._fail('scan_too_few_points')
        if self.deskew and job.sweep_steps.shape[0] > 0:
            try:
                prepared = self._deskew(prepared, job, params)
            except DeskewError:
                return self._fail('scan_deskew_failed')
        current = ReferenceScan.build(prepared, self.icp_config)
        previous, previous_stamp = self._reference, self._reference_stamp_ns
        self._reference, self._reference_stamp_ns = current, job.scan.stamp_ns
        if job.decision is not Decision.KEYFRAME or previous is None or job.steps.shape[0] == 0:
            return 'reference'
        robot = compose_segments(
            arc_motion(job.steps[:, 0], job.steps[:, 1], radius_left_m=params[0],
                       radius_right_m=params[1], wheel_base_m=params[2]),
            np.array([0, job.steps.shape[0]]))[0]
        guess = se2.conjugate(params[3:6], robot)
        result = match(previous, current, guess, self.icp_config)
        if not result.ok:
            self.counts[f'icp_{result.failure}'] += 1
            return f'icp_{result.failure}'
        cov = np.array(result.covariance) if self.use_scan_covariance else None
        self.samples.append(MotionSample(job.steps.copy(), np.array(result.pose), cov,
                                         start_ns=previous_stamp))
        if len(self.samples) > self.max_samples:
            self.samples.popleft()
            self.counts['samples_evicted'] += 1
        self.counts['samples_collected'] += 1
        return 'sample'

    def _fail(self, reason: str) -> str:
        """Count the reason; the chain restarts at the next keyframe."""
        self.counts[reason] += 1
        self._reference = None
        return reason

    @staticmethod
    def _deskew(prepared: PreparedScan, job: KeyframeJob, params: NDArray) -> PreparedScan:
        """Sensor poses over the sweep from the wheels (in the robot frame at the stamp):
        ``r(t) ⊕ ℓ``, then :func:`scan.deskew`."""
        robot = integrate_path(job.sweep_steps, radius_left_m=params[0],
                               radius_right_m=params[1], wheel_base_m=params[2])
        sensor = se2.compose(robot, np.broadcast_to(params[3:6], robot.shape))
        return deskew(prepared, job.sweep_times_ns, sensor)

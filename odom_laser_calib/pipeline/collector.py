"""The ICP worker's side of the pipeline: keyframe scans in, motion samples out.

:class:`SampleCollector` preprocesses and deskews each keyframe scan, matches it against the
previous keyframe with PL-ICP from the odometry prediction ``⊖ℓ ⊕ r(wheels) ⊕ ℓ`` (Censi et
al. 2013, eq. 2) under the current estimate, and appends a
:class:`~odom_laser_calib.core.samples.MotionSample`. Every rejection is counted by its reason.

The keyframe chain is the front end's (:class:`~odom_laser_calib.pipeline.frontend.Frontend`):
it alone decides which keyframe each interval starts at (``KeyframeJob.reference_stamp_ns``).
The collector only holds the last keyframe's prepared scan to match against, and makes a
sample when that scan is the job's reference (the one check that the wheel and laser motions
cover one interval); a keyframe whose reference it does not hold (it gave no usable scan)
only becomes the scan to match the next one against. A sample whose interval overlaps a kept
one's is data time played again (a bag in a loop) and is dropped: counting it twice would
shrink σ without new information.

Keyframes deskewed with a provisional time offset are kept, and deskewed and matched again
once it is determined, by :class:`~odom_laser_calib.core.provisional_deskew.ProvisionalDeskew`
(:meth:`SampleCollector.settle_offset`).
"""
from __future__ import annotations

import bisect
import dataclasses
from collections import Counter, deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from odom_laser_calib.config import IcpConfig, ScanConfig
from odom_laser_calib.core import se2
from odom_laser_calib.core.odometry import arc_motion, compose_segments, integrate_path
from odom_laser_calib.core.provisional_deskew import ProvisionalDeskew
from odom_laser_calib.core.samples import EdgeGrid, MotionSample
from odom_laser_calib.errors import DeskewError
from odom_laser_calib.matching.plicp import MatchResult, match
from odom_laser_calib.matching.reference import ReferenceScan
from odom_laser_calib.matching.scan import PreparedScan, deskew, preprocess
from odom_laser_calib.pipeline.frontend import KeyframeJob
from odom_laser_calib.pipeline.keyframes import Decision
from odom_laser_calib.pipeline.odom_buffer import OdometryCoverageError, path_steps, sub_path

#: Intervals overlapping by less than this are neighbours, not a replay [ns].
REPLAY_TOLERANCE_NS = 1_000_000


@dataclass
class CoveredTime:
    """The data time ``[start, end)`` [ns] of the kept samples, for replay detection."""

    _starts: list[int] = field(default_factory=list)
    _ends: list[int] = field(default_factory=list)

    def overlaps(self, start_ns: int, end_ns: int) -> bool:
        """True when ``[start, end)`` overlaps a kept interval by more than the tolerance."""
        i = bisect.bisect_left(self._starts, end_ns - REPLAY_TOLERANCE_NS)
        # Kept intervals do not overlap each other, so only the one before i can reach start.
        return i > 0 and self._ends[i - 1] > start_ns + REPLAY_TOLERANCE_NS

    def add(self, start_ns: int, end_ns: int) -> None:
        i = bisect.bisect_left(self._starts, start_ns)
        self._starts.insert(i, start_ns)
        self._ends.insert(i, end_ns)

    def remove(self, start_ns: int) -> None:
        i = bisect.bisect_left(self._starts, start_ns)
        if i < len(self._starts) and self._starts[i] == start_ns:
            del self._starts[i], self._ends[i]

    def clear(self) -> None:
        self._starts.clear()
        self._ends.clear()


@dataclass(frozen=True)
class HeldKeyframe:
    """The last keyframe, prepared to be matched against: its scan, stamp [ns], odometry on
    the edge grid (None: no edges) and the δ it was deskewed with (None: not deskewed)."""

    scan: ReferenceScan
    stamp_ns: int
    edges: NDArray[np.float64] | None
    offset_s: float | None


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
    #: The grid of the odometry kept around both ends of a sample (None: no edges).
    edge_grid: EdgeGrid | None = None
    #: Keyframes deskewed within this of the determined δ are not done again [s].
    deskew_tolerance_s: float = 0.0
    #: The keyframe to match the next against (None: the next only becomes it). A sample
    #: records its older scan's δ (the live δ converges, so the older one is the farther
    #: from the final δ).
    _held: HeldKeyframe | None = None
    _covered: CoveredTime = field(default_factory=CoveredTime)
    #: The stamp of the last keyframe processed [ns] (None: none yet).
    _last_stamp_ns: int | None = None
    #: The keyframes deskewed with a provisional δ, to do again once it is determined.
    provisional: ProvisionalDeskew[KeyframeJob] = field(default_factory=ProvisionalDeskew)

    def reset(self, *, drop_samples: bool) -> None:
        self._held = None
        self.provisional.clear()
        if drop_samples:
            self.samples.clear()
            self._covered.clear()

    def forget_reference(self) -> None:
        """The held scan is not to be matched against (after an internal error): the next
        keyframe only becomes the reference."""
        self._held = None

    def process(self, job: KeyframeJob, params: NDArray[np.float64], *,
                time_offset_s: float = 0.0, provisional: bool = False) -> str:
        """Handle one keyframe with ``params`` = (r_L, r_R, b, ℓ_x, ℓ_y, ℓ_θ) for the
        predictions and the current time offset δ [s] (laser stamps minus capture times, on
        the odometry's clock) for the deskew; returns 'sample', 'reference' or the reason the
        keyframe gave nothing. ``provisional``: δ is not determined yet, so the keyframe is
        kept for :meth:`settle_offset` (:class:`ProvisionalDeskew`)."""
        self.provisional.keep(job, offset_s=time_offset_s, provisional=provisional)
        return self._process(job, params, time_offset_s)

    def settle_offset(self, params: NDArray[np.float64], time_offset_s: float) -> int:
        """δ is determined at ``time_offset_s`` [s]: the kept keyframes deskewed farther than
        :attr:`deskew_tolerance_s` from it are deskewed and matched again (the others let
        go); returns how many samples came out."""
        jobs = self.provisional.settle(time_offset_s, self.deskew_tolerance_s)
        return self._redeskew(jobs, params, time_offset_s)

    def _redeskew(self, jobs: list[KeyframeJob], params: NDArray[np.float64],
                  time_offset_s: float) -> int:
        """Deskew and match ``jobs`` again with ``time_offset_s``, replacing the samples they
        gave. When they end at the last keyframe processed, the chain goes on from it,
        deskewed anew; when the cap left later keyframes out, from the last of those."""
        if not jobs:
            return 0
        # The samples between kept keyframes are made again; the one from the last kept
        # keyframe on (when the cap left the next out) stays.
        stamps = {job.scan.stamp_ns for job in jobs[:-1]}
        kept = [s for s in self.samples if s.start_ns not in stamps]
        for s in self.samples:
            if s.start_ns in stamps:
                self._covered.remove(s.start_ns)
        # A chain of its own (its counts are not this one's: the keyframes were counted once),
        # on the same covered time.
        again = dataclasses.replace(self, samples=deque(), counts=Counter(), _held=None,
                                    provisional=ProvisionalDeskew())
        for job in jobs:
            again._process(job, params, time_offset_s)
        self.samples = deque(sorted(kept + list(again.samples), key=lambda s: s.start_ns))
        while len(self.samples) > self.max_samples:
            self._covered.remove(self.samples.popleft().start_ns)
        if jobs[-1].scan.stamp_ns == self._last_stamp_ns:
            self._held = again._held
        self.counts['samples_redeskewed'] += len(again.samples)
        return len(again.samples)

    def _process(self, job: KeyframeJob, params: NDArray[np.float64],
                 time_offset_s: float) -> str:
        """One keyframe: its scan preprocessed and deskewed with δ = ``time_offset_s``
        becomes the held keyframe; when it ends an interval, PL-ICP matches it against the
        one held before from the odometry prediction ``⊖ℓ ⊕ r(wheels) ⊕ ℓ`` (eq. 2), and the
        sample (wheel steps, laser motion) is kept."""
        self._last_stamp_ns = job.scan.stamp_ns
        prepared = preprocess(job.scan, self.scan_config)
        for reason, n in prepared.rejected.items():
            if n:
                self.counts[f'beams_{reason}'] += n
        if prepared.n_points < self.icp_config.min_correspondences:
            return self._fail('scan_too_few_points')
        deskewed = self.deskew and job.scan.time_increment_s > 0.0
        if deskewed:
            try:
                prepared = self._deskew(prepared, job, params, time_offset_s)
            except (DeskewError, OdometryCoverageError):
                return self._fail('scan_deskew_failed')
        held, self._held = self._held, HeldKeyframe(
            ReferenceScan.build(prepared, self.icp_config), job.scan.stamp_ns, self._edges(job),
            time_offset_s if deskewed else None)
        problem = self._interval_problem(job, held)
        if problem:
            return problem
        guess = se2.conjugate(params[3:6], compose_segments(
            arc_motion(job.steps[:, 0], job.steps[:, 1], radius_left_m=params[0],
                       radius_right_m=params[1], wheel_base_m=params[2]),
            np.array([0, job.steps.shape[0]]))[0])
        result = match(held.scan, self._held.scan, guess, self.icp_config)
        if not result.ok:
            self.counts[f'icp_{result.failure}'] += 1
            return f'icp_{result.failure}'
        self._keep(job, held, result)
        return 'sample'

    def _interval_problem(self, job: KeyframeJob, held: HeldKeyframe | None) -> str:
        """'' when ``job`` ends an interval from ``held``, else 'reference' (it only becomes
        the held keyframe) or why not (counted)."""
        if job.decision is not Decision.KEYFRAME or held is None or job.steps.shape[0] == 0:
            return 'reference'
        if held.stamp_ns != job.reference_stamp_ns:  # the front end's chain went elsewhere
            self.counts['interval_chain_mismatch'] += 1
            return 'interval_chain_mismatch'
        if self._covered.overlaps(held.stamp_ns, job.scan.stamp_ns):
            self.counts['samples_replayed'] += 1
            return 'samples_replayed'
        return ''

    def _keep(self, job: KeyframeJob, held: HeldKeyframe, result: MatchResult) -> None:
        """The sample of the interval from ``held`` to ``job`` (the oldest dropped beyond
        :attr:`max_samples`)."""
        cov = np.array(result.covariance) if self.use_scan_covariance else None
        edges = self._held.edges
        both = None if edges is None or held.edges is None else np.stack([held.edges, edges])
        self.samples.append(MotionSample(job.steps.copy(), np.array(result.pose), cov,
                                         start_ns=held.stamp_ns, edges=both,
                                         edge_grid=None if both is None else self.edge_grid,
                                         deskew_offset_s=held.offset_s,
                                         timing_miss=job.timing_miss,
                                         odometry_period_s=job.odometry_period_s,
                                         odometry_offset_s=job.odometry_offset_s))
        self._covered.add(held.stamp_ns, job.scan.stamp_ns)
        if len(self.samples) > self.max_samples:
            self._covered.remove(self.samples.popleft().start_ns)
            self.counts['samples_evicted'] += 1
        self.counts['samples_collected'] += 1

    def _fail(self, reason: str) -> str:
        """Count the reason; the chain restarts at the next keyframe."""
        self.counts[reason] += 1
        self._held = None
        return reason

    def _edges(self, job: KeyframeJob) -> NDArray[np.float64] | None:
        """The job's odometry on the edge grid around its stamp, relative to the wheel angles
        at the stamp, ``(n, 2)``; None without an edge grid or enough odometry."""
        grid = self.edge_grid
        if grid is None or job.margin_s + 1e-9 < grid.half_width_s:
            return None
        rel = (job.odometry_times_ns - job.scan.stamp_ns) * 1e-9
        at = np.linspace(-grid.half_width_s, grid.half_width_s, grid.n)
        wheels = job.odometry_wheels_rad
        edge = np.column_stack([np.interp(at, rel, wheels[:, 0]), np.interp(at, rel, wheels[:, 1])])
        return edge - edge[grid.centre]

    @staticmethod
    def _deskew(prepared: PreparedScan, job: KeyframeJob, params: NDArray,
                time_offset_s: float) -> PreparedScan:
        """Sensor poses over the sweep from the wheels: the odometry from ``stamp − δ`` to
        ``end − δ`` (the capture times on the odometry's clock), ``r(t) ⊕ ℓ`` in the robot frame
        at the capture of the first beam, at the scan's times; then :func:`scan.deskew`."""
        shift_ns = int(round(time_offset_s * 1e9))
        start = job.scan.stamp_ns
        end = start + int(prepared.time_offset_ns[-1]) if prepared.n_points else start
        times, wheels = sub_path(job.odometry_times_ns, job.odometry_wheels_rad,
                                 start - shift_ns, end - shift_ns)
        robot = integrate_path(path_steps(times, wheels), radius_left_m=params[0],
                               radius_right_m=params[1], wheel_base_m=params[2])
        sensor = se2.compose(robot, np.broadcast_to(params[3:6], robot.shape))
        return deskew(prepared, times + shift_ns, sensor)

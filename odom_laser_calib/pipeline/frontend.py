"""The front end of the pipeline (cheap, runs in the subscription callbacks).

:class:`Frontend` buffers wheel angles, holds each scan until odometry covers its sweep, and
selects keyframes, emitting :class:`KeyframeJob` s for the ICP worker
(:class:`~odom_laser_calib.pipeline.collector.SampleCollector`). Every rejection is counted
by its reason.
"""
from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import dataclass
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from odom_laser_calib.config import KeyframeConfig, OdometryConfig
from odom_laser_calib.core.odometry import merge_similar_steps
from odom_laser_calib.matching.scan import LaserScanData, beam_times_ns
from odom_laser_calib.pipeline.keyframes import Decision, KeyframeSelector
from odom_laser_calib.pipeline.odom_buffer import (
    OdometryCoverageError,
    OdometryGapError,
    WheelOdometryBuffer,
    path_steps,
)

#: Log callback: (severity 'info' | 'warn', message).
Logger = Callable[[str, str], None]


def no_log(level: str, message: str) -> None:
    del level, message


@dataclass(frozen=True)
class KeyframeJob:
    """A keyframe scan for the ICP worker. ``steps`` (K, 3) are the wheel sub-steps since the
    previous keyframe (empty when ``decision`` is not KEYFRAME: the scan only becomes the new
    reference); ``sweep_times_ns`` (J + 1,) and ``sweep_steps`` (J, 3) the odometry from the
    scan stamp to the end of its sweep, for deskewing."""

    decision: Decision
    scan: LaserScanData
    steps: NDArray[np.float64]
    sweep_times_ns: NDArray[np.int64]
    sweep_steps: NDArray[np.float64]
    wheels_rad: tuple[float, float]


def sweep_end_ns(scan: LaserScanData) -> int:
    """Time of the last beam, ``stamp + (n − 1) · time_increment`` (as :func:`beam_times_ns`)."""
    return int(beam_times_ns(scan)[-1]) if scan.n_beams else scan.stamp_ns


def scan_geometry_problem(scan: LaserScanData) -> str:
    """Why the scan's geometry or timing fields are unusable ('' when they are fine)."""
    if not (math.isfinite(scan.angle_min_rad) and math.isfinite(scan.angle_increment_rad)
            and scan.angle_increment_rad != 0.0):
        return (f'angle_min {scan.angle_min_rad} / angle_increment {scan.angle_increment_rad} '
                'must be finite and the increment non-zero')
    if not (math.isfinite(scan.time_increment_s) and scan.time_increment_s >= 0.0):
        return f'time_increment {scan.time_increment_s} s must be finite and >= 0'
    if math.isnan(scan.range_min_m) or math.isnan(scan.range_max_m):
        return 'range_min / range_max must not be NaN'
    return ''


class Frontend:
    """Odometry buffer, pending scans and keyframe selection. Not thread-safe: one caller."""

    def __init__(self, odometry: OdometryConfig, keyframes: KeyframeConfig, *,
                 log: Logger = no_log) -> None:
        self._odometry = odometry
        self._buffer = WheelOdometryBuffer(max_gap_s=odometry.max_gap_s,
                                           buffer_s=odometry.buffer_s)
        self._selector = KeyframeSelector(keyframes)
        self._pending: deque[LaserScanData] = deque()
        self._last_scan_ns: int | None = None
        self._beams: int | None = None
        self._log = log
        self.counts: Counter[str] = Counter()
        self.wheel_params = (odometry.nominal_wheel_radius_m, odometry.nominal_wheel_radius_m,
                             odometry.nominal_wheel_base_m)

    def reset(self) -> None:
        """Forget odometry, pending scans and the keyframe chain (not the counts)."""
        self._buffer.clear()
        self._selector.reset()
        self._pending.clear()
        self._last_scan_ns = None

    def restart_chain(self) -> None:
        """The next keyframe starts a new chain (after a freeze, a dropped job, a reset)."""
        self._selector.reset()

    def add_wheels(self, stamp_ns: int, left_rad: float, right_rad: float) -> list[KeyframeJob]:
        result = self._buffer.append(stamp_ns, left_rad, right_rad)
        if not result.accepted:
            self.counts[f'odometry_{result.reason}'] += 1
            if result.reason == 'time_backwards':
                self._time_jump('odometry', result.jump_back_s)
            return []
        return self._drain()

    def add_scan(self, scan: LaserScanData) -> list[KeyframeJob]:
        if scan.n_beams == 0:
            self.counts['scan_empty'] += 1
            self._log('warn', 'empty LaserScan (no ranges) ignored')
            return []
        problem = scan_geometry_problem(scan)
        if problem:
            self.counts['scan_invalid_geometry'] += 1
            self._log('warn', f'LaserScan ignored: {problem}')
            return []
        if self._last_scan_ns is not None and scan.stamp_ns <= self._last_scan_ns:
            if scan.stamp_ns == self._last_scan_ns:
                self.counts['scan_duplicate_stamp'] += 1
                return []
            self.counts['scan_time_backwards'] += 1
            self._time_jump('scan', (self._last_scan_ns - scan.stamp_ns) * 1e-9)
        if self._beams is not None and scan.n_beams != self._beams:
            self.counts['scan_beam_count_changed'] += 1
            self._log('warn', f'LaserScan beam count changed from {self._beams} to '
                      f'{scan.n_beams}: the keyframe chain restarts with the new scans')
            self._selector.reset()
        self._beams = scan.n_beams
        self._last_scan_ns = scan.stamp_ns
        self._pending.append(scan)
        return self._drain()

    def accept(self, job: KeyframeJob) -> None:
        """The job was queued: it is the reference of the next keyframe."""
        self._selector.accept(job.scan.stamp_ns, job.wheels_rad)

    def _time_jump(self, what: str, back_s: float) -> None:
        self._log('warn', f'{what} time jumped back by {back_s:.3f} s (recorded data looping, '
                  'or a clock reset): odometry and the keyframe chain are reset; the samples '
                  'collected so far are kept (call ~/reset to drop them)')
        self.reset()

    def _drain(self) -> list[KeyframeJob]:
        jobs = []
        wait_ns = int(self._odometry.max_wait_s * 1e9)
        newest = self._pending[-1].stamp_ns if self._pending else 0
        while self._pending:
            scan = self._pending[0]
            end = sweep_end_ns(scan)
            latest = self._buffer.latest_ns
            if latest is None or latest < end:
                if newest - scan.stamp_ns > wait_ns:
                    self._pending.popleft()
                    self.counts['scan_odometry_timeout'] += 1
                    continue
                break
            self._pending.popleft()
            job = self._select(scan, end)
            if job is not None:
                jobs.append(job)
        return jobs

    def _select(self, scan: LaserScanData, end_ns: int) -> KeyframeJob | None:
        try:
            wheels = self._buffer.at(scan.stamp_ns)
            sweep_times, sweep_wheels = self._buffer.path(scan.stamp_ns, end_ns)
        except OdometryCoverageError:
            self.counts['scan_older_than_odometry'] += 1
            return None
        except OdometryGapError:
            self.counts['scan_odometry_gap'] += 1
            self._selector.reset()
            return None
        r_l, r_r, b = self.wheel_params
        decision = self._selector.consider(scan.stamp_ns, wheels, radius_left_m=r_l,
                                           radius_right_m=r_r, wheel_base_m=b)
        if decision is Decision.SKIP:
            return None
        steps = np.zeros((0, 3))
        if decision is Decision.KEYFRAME:
            try:
                steps = merge_similar_steps(
                    self._buffer.steps(self._selector.reference.stamp_ns, scan.stamp_ns),
                    tolerance_rad=self._odometry.merge_tolerance_rad)
            except (OdometryGapError, OdometryCoverageError) as exc:
                self.counts['interval_odometry_gap'] += 1
                self._log('warn', f'keyframe interval dropped: {exc}')
                decision = Decision.FIRST
        return KeyframeJob(decision, scan, steps, sweep_times, path_steps(sweep_times, sweep_wheels),
                           wheels)

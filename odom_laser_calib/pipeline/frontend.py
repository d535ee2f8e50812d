"""The front end of the pipeline (cheap, runs in the subscription callbacks).

:class:`Frontend` checks each input stream's stamps (:class:`StampGuard`), buffers wheel
angles, holds each scan until the wheel angles' interpolant is final over its sweep (a few
odometry messages later), and selects keyframes, emitting
:class:`KeyframeJob` s for the ICP worker
(:class:`~odom_laser_calib.pipeline.collector.SampleCollector`). Every rejection is counted
by its reason.

The keyframe chain is the front end's alone. Every job names the keyframe its wheel steps
start at (``reference_stamp_ns``), and the reference moves the moment a job is emitted, so
that scans released together (odometry slower than the laser, a burst, a scan that waited)
are each judged against the one before. A job the ICP worker has no room for is handed back
(:meth:`Frontend.take_back`): the chain goes on from where it was before that job. The
collector makes a sample only when the scan it holds is the job's reference: the wheel
motion and the laser motion of a sample always cover the same interval.

The motion since the reference is predicted with the current wheel parameters, which the
front end reads (``wheel_params``, a callable: the pipeline's current estimate) each time it
takes a keyframe; nobody writes them into it.
"""
from __future__ import annotations

import math
from collections import Counter, deque
from dataclasses import dataclass
from typing import Callable

import numpy as np
from numpy.typing import NDArray

from odom_laser_calib.config import InputConfig, KeyframeConfig, OdometryConfig, TimeOffsetConfig
from odom_laser_calib.core.odometry import merge_similar_steps
from odom_laser_calib.matching.scan import LaserScanData
from odom_laser_calib.pipeline.input_checks import (
    RateMonitor,
    StampGuard,
    scan_geometry_problem,
    sweep_end_ns,
)
from odom_laser_calib.pipeline.keyframes import (
    Decision,
    KeyframeSelector,
    MessageAlignment,
    Reference,
)
from odom_laser_calib.pipeline.odom_buffer import (
    OdometryCoverageError,
    OdometryGapError,
    WheelOdometryBuffer,
)
from odom_laser_calib.pipeline.odom_input import OdometryJumpFilter, WheelAnglesFromPoses

#: Scans dropped for too slow odometry are logged the first time and every this many.
SLOW_LOG_EVERY = 1000
#: An odometry message within this of a scan's stamp comes with the scan (a driver or logger
#: that pairs each scan with the robot's pose): the wheels are read there, not interpolated,
#: so the scan needs no ``odometry.max_period`` [ns].
PAIRED_NS = 1_000

#: Log callback: (severity 'info' | 'warn', message).
Logger = Callable[[str, str], None]
#: The current wheel parameters (r_L [m], r_R [m], b [m]), read when a keyframe is taken.


def no_log(level: str, message: str) -> None:
    del level, message


@dataclass(frozen=True)
class KeyframeJob:
    """A keyframe scan for the ICP worker.

    ``steps`` (K, 3) are the wheel sub-steps from the keyframe stamped ``reference_stamp_ns``
    to this scan's stamp (``decision`` KEYFRAME; otherwise empty and no reference: the scan
    only becomes the next reference). ``odometry_times_ns`` (J,) and ``odometry_wheels_rad``
    (J, 2) are the odometry from ``margin_s`` before the stamp to ``margin_s`` after the end of
    the sweep: for deskewing and for the edges of the samples (with a time offset applied,
    both look up the odometry at other times than the stamps)."""

    decision: Decision
    scan: LaserScanData
    reference_stamp_ns: int | None
    steps: NDArray[np.float64]
    odometry_times_ns: NDArray[np.int64]
    odometry_wheels_rad: NDArray[np.float64]
    wheels_rad: tuple[float, float]
    margin_s: float = 0.0
    #: The chain's reference before this job (None: no chain), where
    #: :meth:`Frontend.take_back` returns it.
    previous_reference: Reference | None = None
    #: How consistent the odometry's stamps are (``WheelOdometryBuffer.timing_miss``) [-],
    #: its median period [s], and the nearest message's stamp minus the scan's [s].
    timing_miss: float | None = None
    odometry_period_s: float | None = None
    odometry_offset_s: float = 0.0


class Frontend:
    """Stamp checks, odometry buffer, pending scans and keyframe selection. Not thread-safe:
    one caller. ``counts`` holds every rejection by reason; ``missing`` the messages that
    the stamps say never arrived, per stream ('scan', 'odometry'): a message that arrived
    but was rejected is not missing (the caller reports those it rejects itself with
    :meth:`arrived`). Its owner keeps :attr:`estimate_wheels` at the current estimate's
    (r_L, r_R, b) [m] (the nominal values until there is one): read each time a keyframe is
    taken, for the next keyframe's distance."""

    def __init__(self, odometry: OdometryConfig, keyframes: KeyframeConfig,
                 inputs: InputConfig = InputConfig(), *, margin_s: float = 0.0,
                 log: Logger = no_log,
                 max_timing_miss: float = TimeOffsetConfig.max_timing_miss) -> None:
        self._odometry = odometry
        self._max_timing_miss = max_timing_miss
        nominal = (odometry.nominal_wheel_radius_m, odometry.nominal_wheel_radius_m,
                   odometry.nominal_wheel_base_m)
        self.estimate_wheels: tuple[float, float, float] = nominal
        #: (r_L, r_R, b) [m] as read when the last keyframe was taken.
        self._wheel_params = nominal
        #: Odometry kept in every job around its scan (the time offset's search range) [s].
        self._margin_ns = int(round(margin_s * 1e9))
        self._inputs = inputs
        self._buffer = WheelOdometryBuffer(max_gap_s=odometry.max_gap_s,
                                           buffer_s=odometry.buffer_s,
                                           max_gap_periods=odometry.max_gap_periods,
                                           max_substep_s=odometry.max_substep_s)
        self._poses = WheelAnglesFromPoses(nominal_wheel_radius_m=odometry.nominal_wheel_radius_m,
                                           nominal_wheel_base_m=odometry.nominal_wheel_base_m)
        self._jumps = OdometryJumpFilter(max_wheel_speed_mps=odometry.max_wheel_speed_mps,
                                         wheel_radius_m=odometry.nominal_wheel_radius_m,
                                         restart_messages=inputs.time_jump_messages)
        self._selector = KeyframeSelector(keyframes)
        self._alignment = MessageAlignment()
        self._pending: deque[LaserScanData] = deque()
        self._guards = {k: StampGuard(inputs.time_jump_messages) for k in ('odometry', 'scan')}
        self._rates = {k: RateMonitor() for k in ('odometry', 'scan')}
        #: (beam count, angle_min [rad], angle_increment [rad]) of the last scan accepted.
        self._grid: tuple[int, float, float] | None = None
        self._log = log
        self.counts: Counter[str] = Counter()

    @property
    def missing(self) -> dict[str, int]:
        return {k: m.missing for k, m in self._rates.items()}

    def reset(self) -> None:
        """Forget odometry, pending scans, the stamps and the keyframe chain (not the counts)."""
        self._buffer.clear()
        self._poses.reset()
        self._jumps.reset()
        self._new_chain()
        self._pending.clear()
        for guard in self._guards.values():
            guard.reset()
        for rate in self._rates.values():
            rate.restart()

    def _new_chain(self) -> None:
        self._selector.reset()
        self._alignment.reset()

    def resume_scans(self) -> None:
        """After scans were set aside (a freeze): a new keyframe chain, and the scans' stamp
        timeline and rate start afresh, so that the pause is neither a gap of missing scans
        nor a jump."""
        self._new_chain()
        self._guards['scan'].reset()
        self._rates['scan'].restart()

    def arrived(self, stream: str, stamp_ns: int) -> None:
        """A message of ``stream`` ('odometry', 'scan') arrived but was rejected for its
        content (by the caller or here): its stamp says it was not lost on the way. It moves
        no timeline."""
        guard = self._guards[stream]
        if stamp_ns <= 0 or (guard.last_ns is not None and stamp_ns <= guard.last_ns):
            return  # no stamp to go by, or behind: not a message of the timeline
        self._rates[stream].add(stamp_ns)

    def take_back(self, job: KeyframeJob) -> None:
        """``job`` (and the later ones of its batch, built on it) will not be processed (the
        ICP queue is full): the chain goes on from its reference before ``job``, the last
        keyframe that was taken (no chain restart: under load that would make every scan a
        new first keyframe, flooding the queue)."""
        if job.previous_reference is None:
            self._new_chain()
        else:
            self._selector.restore(job.previous_reference)

    # -- inputs ----------------------------------------------------------------------------
    def add_pose(self, stamp_ns: int, pose: tuple[float, float, float]) -> list[KeyframeJob]:
        """A base pose (x [m], y [m], yaw [rad]) of the robot's own odometry, integrated with
        the nominal values: turned into wheel angles once its stamp is accepted."""
        wheels = self._poses.angles_at(pose)
        if not self._accept_odometry(stamp_ns, wheels):
            return []
        verdict = self._check_step(stamp_ns, wheels)
        if verdict == 'jump':
            return []
        if verdict == 'restart':  # the odometry begins again here: no motion to the last
            wheels = self._poses.angles
            self._jumps.restart_at(stamp_ns, wheels)
        self._poses.keep(pose, wheels)
        return self._add_wheels(stamp_ns, *wheels)

    def add_wheels(self, stamp_ns: int, left_rad: float, right_rad: float) -> list[KeyframeJob]:
        """Cumulative wheel angles [rad] (e.g. sensor_msgs/JointState positions)."""
        if not self._accept_odometry(stamp_ns, (left_rad, right_rad)):
            return []
        if self._check_step(stamp_ns, (left_rad, right_rad)) == 'jump':
            return []
        return self._add_wheels(stamp_ns, left_rad, right_rad)

    def _check_step(self, stamp_ns: int, wheels_rad: tuple[float, float]) -> str:
        """The odometry jump check (:class:`OdometryJumpFilter`): '' (use the message),
        'jump' (counted and dropped) or 'restart' (counted; odometry and the keyframe chain
        start again at this message)."""
        verdict = self._jumps.check(stamp_ns, wheels_rad)
        if verdict == 'jump':
            self.counts['odometry_jump'] += 1
            self._log('warn', f'odometry message ignored: its wheels would have moved at '
                      f'{self._jumps.last_speed_mps:.3g} m/s since the last one kept, more than '
                      f'odometry.max_wheel_speed {self._odometry.max_wheel_speed_mps:g} m/s: a '
                      'glitch of the odometry publisher (a pose or wheel angle far off), or a '
                      'wrong odometry.nominal_wheel_radius (units?); '
                      f'{self._jumps.restart_messages} such messages in a row restart the '
                      'odometry there')
        elif verdict == 'restart':
            self.counts['odometry_restart'] += 1
            self._log('warn', f'odometry restarts: {self._jumps.restart_messages} messages in a '
                      'row continue from a place no robot reaches that fast (its driver '
                      'restarted, or its odom frame was reset); odometry and the keyframe chain '
                      'start again there')
            self._buffer.clear()
            self._new_chain()
        return verdict

    def still(self, start_ns: int, end_ns: int, *, tolerance_rad: float) -> bool | None:
        """Whether neither wheel turned more than ``tolerance_rad`` from ``start_ns`` to
        ``end_ns``; None while the odometry does not cover the span (yet, or any more)."""
        if not self._buffer.no_gap_between(start_ns, end_ns):
            return None
        _, wheels = self._buffer.path(start_ns, end_ns)
        return bool(np.all(np.ptp(wheels, axis=0) <= tolerance_rad))

    def add_scan(self, scan: LaserScanData) -> list[KeyframeJob]:
        if scan.n_beams == 0:
            self.counts['scan_empty'] += 1
            self._log('warn', 'empty LaserScan (no ranges) ignored')
            self.arrived('scan', scan.stamp_ns)
            return []
        problem = scan_geometry_problem(scan, self._inputs)
        if problem:
            self.counts['scan_invalid_geometry'] += 1
            self._log('warn', f'LaserScan ignored: {problem}')
            self.arrived('scan', scan.stamp_ns)
            return []
        latest = self._buffer.latest_ns
        ahead_s = 0.0 if latest is None else (scan.stamp_ns - latest) * 1e-9
        if ahead_s > self._inputs.max_scan_lead_s:
            # Checked before the stamp guard: one scan stamped far in the future must not
            # become the timeline that every later scan is "behind".
            self.counts['scan_ahead_of_odometry'] += 1
            self._log('warn', f'LaserScan stamped {ahead_s:.3f} s after the newest odometry '
                      f'(more than input.max_scan_lead {self._inputs.max_scan_lead_s} s): scan '
                      'ignored. Odometry stopped, or the two are stamped on different clocks '
                      '(use_sim_time on one of them?)')
            return []
        paused = self._scans_paused(scan.stamp_ns)
        if not self._accept('scan', scan.stamp_ns, pause=paused, leap=paused):
            return []
        # PL-ICP pairs points by bearing, not by beam index: a scan on another angle grid
        # is matched as any other; the change is counted (not a loss) and logged once.
        grid = (scan.n_beams, scan.angle_min_rad, scan.angle_increment_rad)
        if self._grid is not None and grid != self._grid:
            self.counts['scan_grid_changed'] += 1
            if scan.n_beams != self._grid[0]:
                self.counts['scan_beam_count_changed'] += 1
            if self.counts['scan_grid_changed'] == 1:
                old, new = (f'{n} beams from {math.degrees(a):.6g}° every {math.degrees(d):.6g}°'
                            for n, a, d in (self._grid, grid))
                self._log('info', f'LaserScan angle grid changed from {old} to {new}: fine, '
                          'scans on different grids are matched (an interlacing scanner, or '
                          'a beam count that varies); further changes are counted '
                          '(scan_grid_changed), not logged')
        self._grid = grid
        self._pending.append(scan)
        return self._drain()

    def _scans_paused(self, stamp_ns: int) -> bool:
        """Whether the scans paused since the last one, rather than lost some: the odometry
        already reached this far-ahead scan (both streams paused), or the scan comes with its
        odometry (:data:`PAIRED_NS`) and the odometry has no gap since the last scan (an
        event-triggered logger writes both or neither)."""
        last, latest = self._guards['scan'].last_ns, self._buffer.latest_ns
        if last is None or latest is None or stamp_ns > latest:
            return False
        if stamp_ns - last > self._rates['scan'].jump_ahead_ns:
            return True
        return self._paired(stamp_ns) and self._buffer.no_gap_between(last, stamp_ns)

    def _paired(self, stamp_ns: int) -> bool:
        """Whether an odometry message comes with the scan stamped ``stamp_ns``
        (:data:`PAIRED_NS`)."""
        return abs(self._buffer.message_offset_ns(stamp_ns)) <= PAIRED_NS

    def _accept_odometry(self, stamp_ns: int, wheels_rad: tuple[float, float]) -> bool:
        """The odometry's stamp check: a message far ahead whose wheels stood since the last
        is a pause (an event-triggered logger writes nothing while the robot stands, and the
        poses either side agree); one whose wheels moved no more than between two messages
        missed none in its gap."""
        usual = self._buffer.usual_step(wheels_rad)
        return self._accept('odometry', stamp_ns, pause=usual,
                            leap=usual and self._buffer.usual_step(wheels_rad, still=True))

    def _accept(self, stream: str, stamp_ns: int, *, pause: bool = False,
                leap: bool = False) -> bool:
        """The stamp check of one stream; a confirmed time jump resets everything. ``pause``:
        the stream paused since its last message, nothing is missing in between (see
        :meth:`RateMonitor.add`); ``leap``: a stamp far ahead is no other clock either."""
        guard, rate = self._guards[stream], self._rates[stream]
        reason = guard.check(stamp_ns, math.inf if leap else rate.jump_ahead_ns)
        if not reason:
            rate.add(stamp_ns, pause=pause)
            return True
        self.counts[f'{stream}_{reason}'] += 1
        if reason in ('time_backwards', 'time_far_ahead'):
            rate.late()  # it arrived, off the timeline: not missing
        if reason == 'stamp_zero':
            self._log('warn', f'{stream} message stamped 0 ignored: its publisher does not set '
                      'header.stamp (or another publisher shares the topic)')
        elif reason == 'stamp_negative':
            self._log('warn', f'{stream} message stamped {stamp_ns * 1e-9:.3f} s, before 1970, '
                      'ignored: header.stamp has negative seconds (a clock or a conversion that '
                      'subtracts an offset below 0, or a time left uninitialised)')
        elif reason == 'time_far_ahead':
            self._log('warn', f'{stream} message stamped {(stamp_ns - guard.last_ns) * 1e-9:.3f} '
                      f's after the last one ignored (more than {rate.jump_ahead_ns * 1e-9:.3g} s: '
                      'a stray stamp, or another clock); a jump ahead is accepted after '
                      f'{guard.jump_messages} consecutive messages on the later time')
        elif reason == 'time_jump_forward':
            self._log('warn', f'{stream} time jumped forward by {guard.jump_s:.3f} s (a clock '
                      'step, or a recording with a pause): odometry and the keyframe chain '
                      'restart; no messages are counted missing for the jump')
            self.reset()
        elif reason == 'time_backwards':
            self._log('warn', f'{stream} message stamped before the last one ignored (another '
                      'publisher or clock on the topic?); a jump back is accepted after '
                      f'{guard.jump_messages} consecutive messages on the earlier time')
        elif reason == 'time_jump':
            self._log('warn', f'{stream} time jumped back by {guard.jump_back_s:.3f} s '
                      '(recorded data looping, or a clock reset): odometry and the keyframe '
                      'chain restart; the samples are kept, and replayed intervals are not '
                      'counted twice (call ~/reset to drop them)')
            self.reset()
        return False

    def _add_wheels(self, stamp_ns: int, left_rad: float, right_rad: float) -> list[KeyframeJob]:
        result = self._buffer.append(stamp_ns, left_rad, right_rad)
        if not result.accepted:  # cannot happen after the stamp guard; counted if it does
            self.counts[f'odometry_{result.reason}'] += 1
            return []
        return self._drain()

    def _drain(self) -> list[KeyframeJob]:
        jobs = []
        wait_ns = int(self._odometry.max_wait_s * 1e9)
        newest = self._pending[-1].stamp_ns if self._pending else 0
        latest = self._buffer.latest_ns
        while self._pending:
            scan = self._pending[0]
            if latest is not None and latest >= scan.stamp_ns and self._odometry_unusable(scan):
                self._pending.popleft()
                continue
            end = sweep_end_ns(scan)
            settled = self._buffer.settled_ns  # the interpolant is final up to here
            if settled is None or settled < end + self._margin_ns:
                # Waited that long, and the odometry lags the scans that much (it stopped, or
                # is late): dropped. Slow odometry that keeps coming is waited for.
                if newest - max(scan.stamp_ns, latest or 0) > wait_ns:
                    self._pending.popleft()
                    self.counts['scan_odometry_timeout'] += 1
                    continue
                break
            self._pending.popleft()
            job = self._select(scan, end)
            if job is not None:
                jobs.append(job)
        return jobs

    def _aligned(self, stamp_ns: int, decision: Decision) -> bool:
        """Whether a keyframe (or a chain's first) may be taken at this scan: any, unless
        the odometry is slower than ``odometry.keyframe_alignment_period`` (then only near a
        message, :class:`~odom_laser_calib.pipeline.keyframes.MessageAlignment`)."""
        period_ns = self._buffer.median_period_ns
        if decision is Decision.STATIONARY or period_ns is None or \
                period_ns * 1e-9 <= self._odometry.keyframe_alignment_period_s:
            return True
        return self._alignment.allows(
            stamp_ns, message_distance_ns=abs(self._buffer.message_offset_ns(stamp_ns)),
            scan_period_ns=self._rates['scan'].period_ns, odometry_period_ns=period_ns)

    def _select(self, scan: LaserScanData, end_ns: int) -> KeyframeJob | None:
        try:
            wheels = self._buffer.at(scan.stamp_ns)
            r_l, r_r, b = self._wheel_params
            decision = self._selector.consider(scan.stamp_ns, wheels, radius_left_m=r_l,
                                               radius_right_m=r_r, wheel_base_m=b)
            if decision is Decision.SKIP or not self._aligned(scan.stamp_ns, decision):
                return None  # most scans: no sweep path needed
            times, wheels_path = self._buffer.path(scan.stamp_ns - self._margin_ns,
                                                   end_ns + self._margin_ns)
        except OdometryCoverageError:
            self.counts['scan_older_than_odometry'] += 1
            return None
        except OdometryGapError:
            self.counts['scan_odometry_gap'] += 1
            self._new_chain()
            return None
        reference = self._selector.reference
        self._selector.accept(scan.stamp_ns, wheels)  # the next scan is judged against this one
        self._alignment.reset()
        self._wheel_params = self.estimate_wheels  # ... with the estimate as it is now
        steps = np.zeros((0, 3))
        reference_ns = None
        if decision is Decision.KEYFRAME:
            interval = self._interval_steps(reference.stamp_ns, scan.stamp_ns)
            if interval is None:
                decision = Decision.FIRST
            else:
                steps, reference_ns = interval, reference.stamp_ns
        return KeyframeJob(decision, scan, reference_ns, steps, times, wheels_path, wheels,
                           self._margin_ns * 1e-9, previous_reference=reference,
                           timing_miss=self._buffer.timing_miss,
                           odometry_period_s=None if self._buffer.median_period_ns is None
                           else self._buffer.median_period_ns * 1e-9,
                           odometry_offset_s=self._buffer.message_offset_ns(scan.stamp_ns) * 1e-9)

    def _odometry_unusable(self, scan: LaserScanData) -> bool:
        """True (the scan is counted and dropped, with a warning now and then) while the
        odometry cannot be interpolated at the scan: its median period exceeds
        ``odometry.max_period`` (``scan_odometry_too_slow``), or its stamps are not the times
        of its readings (``scan_odometry_untimed``: they miss the wheel angles by more than
        ``time_offset.max_timing_miss``). Not when an odometry message comes with the scan
        (:data:`PAIRED_NS`): then its wheels are read, not interpolated."""
        period_ns = self._buffer.median_period_ns
        limit_s = self._odometry.max_period_s
        miss = self._buffer.timing_miss
        slow = period_ns is not None and period_ns * 1e-9 > limit_s
        if not (slow or miss is not None and miss > self._max_timing_miss) or \
                self._paired(scan.stamp_ns):
            return False
        reason = 'scan_odometry_too_slow' if slow else 'scan_odometry_untimed'
        self.counts[reason] += 1
        if self.counts[reason] % SLOW_LOG_EVERY != 1:
            return True
        if slow:
            self._log('warn', f'odometry at {1e9 / period_ns:.3g} Hz (median period '
                      f'{period_ns * 1e-9:.3f} s, more than odometry.max_period {limit_s} s): the '
                      'wheel speeds change too much between its messages to be interpolated, so '
                      f'scans are dropped. Publish odometry at {1.0 / limit_s:.3g} Hz or faster')
        else:
            self._log('warn', f'odometry stamps are not the times of its readings: the cubic '
                      f'through a message\'s neighbours misses it by a median {miss:.0%} of the '
                      f'step (more than time_offset.max_timing_miss {self._max_timing_miss:.0%}: '
                      'stamped on receipt, or by a logger), so it cannot be interpolated at the '
                      'scans, which are dropped. Stamp the odometry at its source, or pair each '
                      'scan with it')
        return True

    def _interval_steps(self, start_ns: int, end_ns: int) -> NDArray[np.float64] | None:
        """The wheel sub-steps of a keyframe interval, merged; None (counted and logged) when
        the interval spans a gap."""
        try:
            return merge_similar_steps(self._buffer.steps(start_ns, end_ns),
                                       tolerance_rad=self._odometry.merge_tolerance_rad)
        except (OdometryGapError, OdometryCoverageError) as exc:
            self.counts['interval_odometry_gap'] += 1
            self._log('warn', f'keyframe interval dropped: {exc}')
            return None

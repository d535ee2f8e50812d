"""What the front end checks of its inputs before it uses them: a scan's geometry and timing
fields (:func:`scan_geometry_problem`, :func:`sweep_end_ns`), each input stream's timeline
(:class:`StampGuard`: stamps must increase; a time jump only after several messages agree)
and the messages missing from a stream, counted from the gaps in its stamps
(:class:`RateMonitor`). Used by :class:`~odom_laser_calib.pipeline.frontend.Frontend`.
"""
from __future__ import annotations

import math
import statistics
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from odom_laser_calib.config import InputConfig
from odom_laser_calib.matching.scan import LaserScanData, scan_problem


def sweep_end_ns(scan: LaserScanData) -> int:
    """Time of the last beam, ``stamp + (n − 1) · time_increment``, rounded to the ns as
    :func:`~odom_laser_calib.matching.scan.beam_times_ns` rounds it."""
    if scan.n_beams == 0:
        return scan.stamp_ns
    return scan.stamp_ns + int(np.rint((scan.n_beams - 1) * (scan.time_increment_s * 1e9)))


def scan_geometry_problem(scan: LaserScanData, config: InputConfig = InputConfig()) -> str:
    """Why the scan's geometry or timing fields are unusable ('' when they are fine)."""
    if not (math.isfinite(scan.angle_min_rad) and math.isfinite(scan.angle_increment_rad)
            and scan.angle_increment_rad != 0.0):
        return (f'angle_min {scan.angle_min_rad} / angle_increment {scan.angle_increment_rad} '
                'must be finite and the increment non-zero')
    problem = scan_problem(scan, max_beams=config.max_beams,
                           min_angle_increment_rad=config.min_angle_increment_rad)
    if problem:
        return f'{problem} (input.max_beams, input.min_angle_increment)'
    span_rad = abs(scan.angle_increment_rad) * (scan.n_beams - 1)
    if span_rad > 2.0 * math.pi + abs(scan.angle_increment_rad) * 1.01:
        return (f'{scan.n_beams} beams {scan.angle_increment_rad:.6g} rad apart span '
                f'{math.degrees(span_rad):.1f}°, more than a full turn')
    if not (math.isfinite(scan.time_increment_s) and scan.time_increment_s >= 0.0):
        return f'time_increment {scan.time_increment_s} s must be finite and >= 0'
    sweep_s = scan.time_increment_s * (scan.n_beams - 1)
    if sweep_s > config.max_sweep_s:
        return (f'its {scan.n_beams} beams, time_increment {scan.time_increment_s:.6g} s apart, '
                f'would take {sweep_s:.3g} s, more than input.max_sweep {config.max_sweep_s} s '
                f'(scan_time {scan.scan_time_s:.3g} s): the driver\'s timing fields are wrong')
    if math.isnan(scan.range_min_m) or math.isnan(scan.range_max_m):
        return 'range_min / range_max must not be NaN'
    return ''


@dataclass
class StampGuard:
    """One input stream's timeline: stamps must increase (see :class:`InputConfig`).

    :meth:`check` returns '' for a message to use, else the rejection reason: 'stamp_zero'
    (unset), 'stamp_negative' (before 1970), 'duplicate_stamp', 'time_backwards' (a message
    behind the timeline: kept out, nothing reset), 'time_far_ahead' (more than
    ``jump_ahead_ns`` past it: kept out likewise), or 'time_jump' / 'time_jump_forward' —
    the message is the ``jump_messages``-th in a row that continues an earlier (a later)
    timeline with none on the current one in between: the caller restarts on the new
    timeline (from the next message; :attr:`jump_s` says by how much it went back or ahead).
    """

    jump_messages: int
    last_ns: int | None = None
    _candidate_ns: int | None = None
    _candidate_count: int = 0
    _ahead: bool = False
    #: The last jump [s]: negative back, positive ahead.
    jump_s: float = 0.0

    @property
    def jump_back_s(self) -> float:
        return -self.jump_s

    def check(self, stamp_ns: int, jump_ahead_ns: float = math.inf) -> str:
        if stamp_ns <= 0:
            return 'stamp_zero' if stamp_ns == 0 else 'stamp_negative'
        last = self.last_ns
        if last is not None and stamp_ns == last:
            return 'duplicate_stamp'
        ahead = last is not None and stamp_ns - last > jump_ahead_ns
        if last is None or (stamp_ns > last and not ahead):
            self.last_ns = stamp_ns
            self._candidate_ns, self._candidate_count = None, 0
            return ''
        if self._candidate_ns is not None and self._ahead == ahead and \
                stamp_ns > self._candidate_ns:
            self._candidate_count += 1
        else:
            self._candidate_count = 1
        self._candidate_ns, self._ahead = stamp_ns, ahead
        if self._candidate_count < self.jump_messages:
            return 'time_far_ahead' if ahead else 'time_backwards'
        self.jump_s = (stamp_ns - last) * 1e-9
        self.reset()
        return 'time_jump_forward' if ahead else 'time_jump'

    def reset(self) -> None:
        self.last_ns, self._candidate_ns, self._candidate_count = None, None, 0


#: Missing messages: a stream's period is the median of the spans of RATE_SPAN consecutive
#: periods, divided by RATE_SPAN: a burst of fewer messages with nearly equal stamps (a
#: logger that stamps on receipt, a driver flushing its queue) shortens a span by less than
#: half, and longer bursts are left out (:class:`RateMonitor`) [messages].
RATE_SPAN = 10
#: A message closer than this many periods after the last is an extra one (a burst) [-].
BURST_PERIODS = 0.5
#: A gap longer than this many periods is messages short ...
GAP_PERIODS = 1.5
#: ... and shortfalls and extras within this many periods of each other cancel (a gap that
#: a burst of the same messages catches up, or messages stamped behind the stream) [-].
COMPENSATION_PERIODS = 10.0
#: One gap counts at most this many messages missing [messages].
MAX_MISSING_PER_GAP = 1000
#: A stamp this far past the last (and JUMP_AHEAD_PERIODS of the stream's period) is no gap
#: but a jump of its timeline [s]: an outage worth counting lasts seconds (a Wi-Fi roam, a
#: busy publisher; input.timeout reports a silent input after 5 s), and 100 periods of a
#: slow stream (1 Hz odometry) are still a gap; a clock step or a stamp of another clock is
#: hours to years, which would count millions of messages that never existed.
JUMP_AHEAD_MIN_S = 10.0
JUMP_AHEAD_PERIODS = 100.0


@dataclass
class RateMonitor:
    """Messages missing from a stream, from the gaps in its stamps (see :data:`RATE_SPAN`).

    Each message that arrived with a stamp on the stream's timeline is :meth:`add` ed (also
    the ones rejected for their content: they were not lost); messages stamped behind it
    (late, or a stray stamp) are :meth:`late`. A gap longer than GAP_PERIODS periods is
    ``round(gap / period) − 1`` messages short (at most MAX_MISSING_PER_GAP); a message
    closer than BURST_PERIODS periods after the last, or a late one, is an extra. Shortfalls
    and extras within COMPENSATION_PERIODS periods of each other cancel: stamps taken on
    receipt of a bursty link lose nothing. :attr:`missing` is the shortfall left. Spans
    shorter than BURST_PERIODS periods (a long burst) stay out of the period, unless
    ``window`` of them in a row say the stream got faster."""

    window: int = 50
    renew: int = 10
    _committed: int = 0
    _last_ns: int | None = None
    _recent: deque = field(default_factory=lambda: deque(maxlen=RATE_SPAN + 1))
    _spans: deque = field(default_factory=deque)
    _median_ns: float | None = None
    _since_renew: int = 0
    _burst_run: int = 0
    #: [stamp_ns, messages] shortfalls that an extra may still cancel.
    _short: deque = field(default_factory=deque)
    #: Stamps [ns] of extras not yet set against a shortfall.
    _extra: deque = field(default_factory=lambda: deque(maxlen=MAX_MISSING_PER_GAP))

    @property
    def missing(self) -> int:
        """Messages the stamps say were lost (the last few periods' still provisional)."""
        return self._committed + sum(n for _, n in self._short)

    @property
    def period_ns(self) -> float | None:
        """The stream's period [ns] (None until ``renew`` spans were seen)."""
        return self._median_ns

    @property
    def jump_ahead_ns(self) -> float:
        """A stamp farther than this past the last is a jump of the timeline [ns]."""
        floor_ns = JUMP_AHEAD_MIN_S * 1e9
        period = self._median_ns
        return floor_ns if period is None else max(floor_ns, JUMP_AHEAD_PERIODS * period)

    def add(self, stamp_ns: int, *, pause: bool = False) -> None:
        """A message stamped ``stamp_ns`` arrived; ``pause``: whatever the gap since the last
        one, no message is missing in it (the robot stood, or its odometry moved no more than
        between two messages: an event-triggered stream)."""
        last = self._last_ns
        if last is not None and not 0 < stamp_ns - last <= (math.inf if pause
                                                            else self.jump_ahead_ns):
            self.late()
            return
        self._last_ns = stamp_ns
        period = self._median_ns
        if last is not None and period is not None:
            self._expire(stamp_ns, period)
            gaps = (stamp_ns - last) / period
            if gaps > GAP_PERIODS and not pause:
                self._shortfall(stamp_ns, min(int(round(gaps)) - 1, MAX_MISSING_PER_GAP))
            elif gaps < BURST_PERIODS:
                self._surplus(stamp_ns)
        self._recent.append(stamp_ns)
        if len(self._recent) == self._recent.maxlen:
            self._add_span((stamp_ns - self._recent[0]) / RATE_SPAN)

    def late(self) -> None:
        """A message of the stream arrived stamped behind it (or far ahead): an extra."""
        if self._last_ns is not None:
            self._surplus(self._last_ns)

    def restart(self) -> None:
        """After a time jump or a pause: forget the last stamps (the period is kept); the
        shortfalls so far are final."""
        self._committed = self.missing
        self._short.clear()
        self._extra.clear()
        self._recent.clear()
        self._last_ns = None
        self._burst_run = 0

    def _add_span(self, span_ns: float) -> None:
        if self._median_ns is not None and span_ns < BURST_PERIODS * self._median_ns:
            self._burst_run += 1
            if self._burst_run < self.window:
                return  # a burst: no period
            self._spans.clear()  # that many in a row: the stream runs faster now
            self._median_ns = None
        self._burst_run = 0
        self._spans.append(span_ns)
        if len(self._spans) > self.window:
            self._spans.popleft()
        self._since_renew += 1
        if len(self._spans) >= self.renew and (self._since_renew >= self.renew
                                               or self._median_ns is None):
            self._median_ns = float(statistics.median(self._spans))
            self._since_renew = 0

    def _expire(self, now_ns: int, period_ns: float) -> None:
        """Shortfalls and extras older than COMPENSATION_PERIODS periods are final."""
        horizon = now_ns - COMPENSATION_PERIODS * period_ns
        while self._short and self._short[0][0] < horizon:
            self._committed += self._short.popleft()[1]
        while self._extra and self._extra[0] < horizon:
            self._extra.popleft()

    def _shortfall(self, stamp_ns: int, n: int) -> None:
        while n > 0 and self._extra:
            self._extra.popleft()
            n -= 1
        if n > 0:
            self._short.append([stamp_ns, n])

    def _surplus(self, stamp_ns: int) -> None:
        if self._short:
            self._short[-1][1] -= 1
            if self._short[-1][1] == 0:
                self._short.pop()
        else:
            self._extra.append(stamp_ns)

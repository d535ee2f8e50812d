"""Cumulative wheel angles over time, interpolated at scan times.

Both odometry sources end up here: JointState wheel positions directly, and nav_msgs/Odometry
poses through :class:`~odom_laser_calib.pipeline.odom_input.WheelAnglesFromPoses`, which
inverts the robot's own (nominal) odometry into wheel rotations. Between two messages the
angles follow a cubic spline (see :class:`WheelOdometryBuffer`; its formulas are in
:mod:`~odom_laser_calib.pipeline.odom_spline`): the wheel speeds change within an interval
of slow odometry, so interpolating linearly and taking each interval as one arc at constant
speeds is off (5 Hz odometry: radii +5σ after 300 s). Long intervals are cut into sub-steps
along the spline, each nearly an exact arc. Times are message stamps in integer nanoseconds.
"""
from __future__ import annotations

import bisect
import math
import statistics
from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from odom_laser_calib.config import OdometryConfig
from odom_laser_calib.errors import CalibrationError
from odom_laser_calib.pipeline.odom_spline import bessel_slope, cut_pieces, hermite, spline_slopes

#: The median period is taken over this many of the last periods ...
PERIOD_WINDOW = 50
#: ... from this many on (before, only ``max_gap_s`` makes a gap) ...
MIN_PERIODS = 3
#: ... and renewed every this many messages (at every one before).
PERIOD_RENEW = 10
#: The spline's slope at a message is solved over this many intervals on either side: the
#: influence of the far ends falls by 2 − √3 ≈ 0.27 per interval.
SPLINE_REACH = 3
#: The stamps' consistency is judged over this many of the last messages [messages] ...
INTERPOLATION_WINDOW = 200
#: ... that moved at least this much from their neighbour before to the one after [rad].
MIN_MISS_STEP_RAD = 0.01
#: The buffer keeps at least this many messages, however old [messages].
MIN_KEPT = 2 * (SPLINE_REACH + 2)
#: Over an interval where neither wheel turned more than this the robot stood still: however
#: long, it is no gap (event-triggered odometry writes nothing while the robot stands, and
#: the poses either side agree) [rad].
STANDSTILL_WHEEL_RAD = 1.0e-4


class OdometryCoverageError(CalibrationError):
    """The buffer does not cover the requested time (not yet, or no longer)."""


class OdometryGapError(CalibrationError):
    """The requested interval spans a gap between odometry messages."""


@dataclass(frozen=True)
class AppendResult:
    """``accepted``, or the rejection ``reason``: 'duplicate_stamp' or 'time_backwards'."""

    accepted: bool
    reason: str = ''
    jump_back_s: float = 0.0


class WheelOdometryBuffer:
    """Time-ordered ``(stamp_ns, φ_L [rad], φ_R [rad])`` with gap bookkeeping.

    Between messages each wheel's angle follows a cubic (Hermite) with the slope at each
    message of the C2 cubic spline through the messages within :data:`SPLINE_REACH` of it
    (:func:`spline_slopes`), cut where the wheel stood over an interval (slope 0 beside it,
    :func:`bessel_slope`) or at a gap (the slope of the one interval beside it), its far ends
    at Bessel's slope. It is exact for constant wheel accelerations, where linear
    interpolation is off by up to ``a h² / 8`` (3 mm of wheel travel at 0.6 m/s² with 5 Hz
    odometry; 0.03 mm with 50 Hz, which keeps Bessel's slopes, see ``_fast``). With 2 Hz
    simulated odometry the spline's travel over a 100 ms sweep after a message was off by
    1.7 mm RMS, −0.1 mm on average, against 2.4 mm and −0.7 mm with Bessel's slopes alone
    (they underestimate the speed where a ramp ends). A slope is final once
    SPLINE_REACH + 1 newer messages arrived; the interpolant is final up to
    :attr:`settled_ns`, provisional after it (Bessel's slopes).

    A gap is an interval longer than ``max_gap_s`` and than ``max_gap_periods`` of the median
    of the last :data:`PERIOD_WINDOW` periods (the stream's own rate) over which the wheels
    also travelled more than ``max_gap_periods`` times the median of the intervals that moved
    (:meth:`_is_gap`): a standstill is none, nor a long interval of event-triggered odometry.
    """

    def __init__(self, *, max_gap_s: float, buffer_s: float,
                 max_gap_periods: float = OdometryConfig.max_gap_periods,
                 max_substep_s: float = OdometryConfig.max_substep_s) -> None:
        self._max_gap_ns = int(max_gap_s * 1e9)
        self._gap_periods = max_gap_periods
        self._gap_ns = self._max_gap_ns
        self._substep_ns = int(max_substep_s * 1e9)
        self._horizon_ns = int(buffer_s * 1e9)
        self._t: list[int] = []
        self._phi: list[tuple[float, float]] = []
        #: The spline's slopes at the messages [rad/ns], once final.
        self._slopes: list[tuple[float, float] | None] = []
        self._periods: deque[int] = deque(maxlen=PERIOD_WINDOW)
        self._since_median = 0
        self._median_period_ns: float | None = None
        #: How far the interpolant through its neighbours misses each message that moved,
        #: relative to its step (:meth:`_leave_one_out`) [-].
        self._misses: deque[float] = deque(maxlen=INTERPOLATION_WINDOW)
        #: Wheel travel |Δφ_L| + |Δφ_R| of the last intervals that moved, and its median [rad].
        self._travels: deque[float] = deque(maxlen=PERIOD_WINDOW)
        self._median_travel_rad: float | None = None

    def __len__(self) -> int:
        return len(self._t)

    @property
    def latest_ns(self) -> int | None:
        return self._t[-1] if self._t else None

    @property
    def median_period_ns(self) -> float | None:
        """The median of the last periods [ns] (None before MIN_PERIODS of them)."""
        return self._median_period_ns

    @property
    def settled_ns(self) -> int | None:
        """Up to this stamp the interpolant is final (the slopes after it wait for newer
        messages); None before there is such a stamp."""
        lag = SPLINE_REACH + 2
        return self._t[-lag] if len(self._t) >= lag else None

    def clear(self) -> None:
        """Forget the readings (not the stream's period, nor its interpolation error)."""
        self._t.clear()
        self._phi.clear()
        self._slopes.clear()

    def append(self, stamp_ns: int, left_rad: float, right_rad: float) -> AppendResult:
        """Add a reading; older data beyond the buffer length is dropped."""
        if self._t and stamp_ns <= self._t[-1]:
            if stamp_ns == self._t[-1]:
                return AppendResult(False, 'duplicate_stamp')
            return AppendResult(False, 'time_backwards', (self._t[-1] - stamp_ns) * 1e-9)
        if self._t:
            self._add_period(stamp_ns - self._t[-1], _travel(self._phi[-1], (left_rad, right_rad)))
        self._t.append(int(stamp_ns))
        self._phi.append((float(left_rad), float(right_rad)))
        self._slopes.append(None)
        self._leave_one_out(len(self._t) - 3)
        settled = len(self._t) - SPLINE_REACH - 2  # now has every message its slope needs
        if settled >= 0 and not self._fast():
            self._slopes[settled] = (self._spline_slope(settled, 0),
                                     self._spline_slope(settled, 1))
        # Messages older than the buffer go, but never the last few: across a standstill the
        # spline and the keyframe before it still need them.
        cut = min(bisect.bisect_left(self._t, stamp_ns - self._horizon_ns),
                  len(self._t) - MIN_KEPT)
        if cut > 0:
            del self._t[:cut]
            del self._phi[:cut]
            del self._slopes[:cut]
        return AppendResult(True)

    def _fast(self) -> bool:
        """Messages at most ``max_substep_s`` apart keep Bessel's slopes: the spline would move
        their angles by less than an encoder tick, at ten times the cost per message."""
        return self._median_period_ns is not None and self._median_period_ns <= self._substep_ns

    def _add_period(self, period_ns: int, travel_rad: float) -> None:
        """Track the median period and the gap it makes, and the median travel of the
        intervals that moved (renewed every PERIOD_RENEW)."""
        self._periods.append(period_ns)
        if travel_rad > STANDSTILL_WHEEL_RAD:
            self._travels.append(travel_rad)
        self._since_median += 1
        n = len(self._periods)
        if n >= MIN_PERIODS and (n <= PERIOD_RENEW or self._since_median >= PERIOD_RENEW):
            self._median_period_ns = median_ns = float(statistics.median(self._periods))
            self._gap_ns = max(self._max_gap_ns, int(self._gap_periods * median_ns))
            if len(self._travels) >= MIN_PERIODS:
                self._median_travel_rad = float(statistics.median(self._travels))
            self._since_median = 0

    @property
    def timing_miss(self) -> float | None:
        """How consistent the stamps are with the wheel angles: the median, over the last
        :data:`INTERPOLATION_WINDOW` messages that moved, of how far the cubic through a
        message's neighbours misses it, relative to the step over the two (:meth:`_leave_one_out`).
        A few percent for odometry stamped at its readings (ACES 1.9 %, the Mines rover 1.5 %,
        the simulator 0.1-0.6 %); stamps that jitter by a fraction of the period miss by about
        that fraction (ACES' FLASER poses 13 %, the Intel log's 28-47 %). None before any."""
        if len(self._misses) < MIN_PERIODS:
            return None
        return float(statistics.median(self._misses))

    def _leave_one_out(self, j: int) -> None:
        """The interpolant's miss of message j, relative to the step from j − 1 to j + 1:
        the cubic between its neighbours with Bessel's slopes of their own neighbours
        (messages j − 2 .. j + 2, no gap among them); where the wheels (nearly) stood it is
        left out."""
        if j < 2 or j + 2 >= len(self._t) or any(self._is_gap(i) for i in range(j - 2, j + 2)):
            return
        t, phi = self._t, self._phi
        step2 = (phi[j + 1][0] - phi[j - 1][0]) ** 2 + (phi[j + 1][1] - phi[j - 1][1]) ** 2
        if step2 <= MIN_MISS_STEP_RAD ** 2:
            return
        h_a, h = (t[j] - t[j - 1]) * 1e-9, (t[j + 1] - t[j - 1]) * 1e-9
        miss = 0.0
        for w in (0, 1):
            s_before = (phi[j - 1][w] - phi[j - 2][w]) / ((t[j - 1] - t[j - 2]) * 1e-9)
            s_over = (phi[j + 1][w] - phi[j - 1][w]) / h
            s_after = (phi[j + 2][w] - phi[j + 1][w]) / ((t[j + 2] - t[j + 1]) * 1e-9)
            m0 = bessel_slope((t[j - 1] - t[j - 2]) * 1e-9, s_before, h, s_over)
            m1 = bessel_slope(h, s_over, (t[j + 2] - t[j + 1]) * 1e-9, s_after)
            guess = hermite(h_a / h, h, phi[j - 1][w], phi[j + 1][w], m0, m1)
            miss += (phi[j][w] - guess) ** 2
        self._misses.append(math.sqrt(miss / step2))

    def usual_step(self, wheels_rad: tuple[float, float], *, still: bool = False) -> bool:
        """Whether the wheels moved from the last message to ``wheels_rad`` no more than the
        stream's messages usually show (:meth:`_usual`): however long it took, no motion was
        missed; with ``still``, whether they stood."""
        if not self._phi:
            return False
        travel = _travel(self._phi[-1], wheels_rad)
        return travel <= STANDSTILL_WHEEL_RAD if still else self._usual(travel)

    def _usual(self, travel_rad: float) -> bool:
        """A standstill, or at most ``max_gap_periods`` times the median travel between
        messages that moved."""
        median = self._median_travel_rad
        return travel_rad <= STANDSTILL_WHEEL_RAD or \
            (median is not None and travel_rad <= self._gap_periods * median)

    def _is_gap(self, j: int) -> bool:
        """Whether the interval from message j to j + 1 is a gap: longer than the stream's
        messages are apart, and the wheels moved more than they do between two messages (so
        a standstill is none, nor an interval of event-triggered odometry, a message per
        distance moved, however long it took)."""
        return self._t[j + 1] - self._t[j] > self._gap_ns and \
            not self._usual(_travel(self._phi[j], self._phi[j + 1]))

    def no_gap_between(self, start_ns: int, end_ns: int) -> bool:
        """Whether the odometry covers ``start_ns`` to ``end_ns`` without a gap."""
        if not self.covers(start_ns, end_ns):
            return False
        i0 = bisect.bisect_right(self._t, start_ns) - 1
        i1 = bisect.bisect_left(self._t, end_ns)
        return not any(self._is_gap(j) for j in range(i0, i1))

    def message_offset_ns(self, stamp_ns: int) -> int:
        """The nearest message's stamp minus ``stamp_ns`` [ns] (the buffer is not empty)."""
        i = bisect.bisect_left(self._t, stamp_ns)
        return min((self._t[k] - stamp_ns for k in (i - 1, i) if 0 <= k < len(self._t)), key=abs)

    def covers(self, start_ns: int, end_ns: int) -> bool:
        return bool(self._t) and self._t[0] <= start_ns and end_ns <= self._t[-1]

    def at(self, stamp_ns: int) -> tuple[float, float]:
        """Wheel angles at ``stamp_ns``, interpolated; raises OdometryCoverageError/GapError.
        Plain floats: this runs for every scan."""
        i0, i1 = self._span(stamp_ns, stamp_ns)
        if i0 == i1:
            return self._phi[i0]
        h = self._t[i1] - self._t[i0]
        u = (stamp_ns - self._t[i0]) / h
        (l0, r0), (l1, r1) = self._phi[i0], self._phi[i1]
        (ml0, mr0), (ml1, mr1) = self._slope(i0), self._slope(i1)
        return (float(hermite(u, h, l0, l1, ml0, ml1)), float(hermite(u, h, r0, r1, mr0, mr1)))

    def path(self, start_ns: int, end_ns: int) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Times ``(K + 1,)`` [ns] and wheel angles ``(K + 1, 2)`` [rad] from ``start_ns`` to
        ``end_ns``: the messages in between and the ends, each piece longer than
        ``max_substep_s`` cut into equal sub-steps, all on the interpolant. Raises
        OdometryGapError over a gap, OdometryCoverageError outside the buffer."""
        i0, i1 = self._span(start_ns, end_ns)
        if start_ns == end_ns:
            return np.array([start_ns], dtype=np.int64), np.array([self.at(start_ns)])
        knots = np.asarray(self._t[i0:i1 + 1], dtype=np.int64)
        ends = np.concatenate([[start_ns], knots[(knots > start_ns) & (knots < end_ns)],
                               [end_ns]]).astype(np.int64)
        t = cut_pieces(ends, self._substep_ns)
        return t, self._interpolate(i0, knots, t)

    def steps(self, start_ns: int, end_ns: int) -> NDArray[np.float64]:
        """Sub-steps ``(K, 3)`` ``[Δφ_L, Δφ_R, Δt]`` from ``start_ns`` to ``end_ns``, one per
        piece of :meth:`path`."""
        return path_steps(*self.path(start_ns, end_ns))

    def _span(self, start_ns: int, end_ns: int) -> tuple[int, int]:
        """Indices of the messages at or before ``start_ns`` and at or after ``end_ns`` (one
        message when it is stamped ``start_ns == end_ns``); raises
        OdometryCoverageError/GapError."""
        if not self.covers(start_ns, end_ns):
            have = f'[{self._t[0]}, {self._t[-1]}]' if self._t else 'nothing'
            raise OdometryCoverageError(f'odometry covers {have} ns, need [{start_ns}, {end_ns}]')
        i0 = bisect.bisect_right(self._t, start_ns) - 1
        i1 = bisect.bisect_left(self._t, end_ns)
        gaps = [self._t[i + 1] - self._t[i] for i in range(i0, i1) if self._is_gap(i)]
        if gaps:
            widest = max(gaps)
            raise OdometryGapError(
                f'odometry has a gap of {widest * 1e-9:.3f} s (more than {self._gap_cause()}) '
                f'between {start_ns} and {end_ns} ns')
        return i0, i1

    def _gap_cause(self) -> str:
        """The longest interval that is no gap, and which setting makes it so."""
        if self._gap_ns > self._max_gap_ns:
            median_s = self._median_period_ns * 1e-9
            return (f'{self._gap_ns * 1e-9:.3f} s, odometry.max_gap_periods '
                    f'{self._gap_periods:g} × the median period {median_s:.3f} s')
        return f'odometry.max_gap {self._max_gap_ns * 1e-9:.3f} s'

    def _slope(self, i: int) -> tuple[float, float]:
        """dφ/dt at message ``i`` [rad/ns]: the spline's once final, else Bessel's."""
        final = self._slopes[i]
        return final if final is not None else (self._local_slope(i, 0),
                                                self._local_slope(i, 1))

    def _interval_slope(self, j: int, wheel: int) -> float | None:
        """Slope of ``wheel`` (0 left, 1 right) over the interval from message j to j + 1
        [rad/ns]; None when there is no such interval or it is a gap."""
        if not 0 <= j < len(self._t) - 1:
            return None
        h = self._t[j + 1] - self._t[j]
        return None if self._is_gap(j) else (self._phi[j + 1][wheel] - self._phi[j][wheel]) / h

    def _local_slope(self, i: int, wheel: int) -> float:
        """Bessel's slope at message i from the intervals beside it; the slope of the one
        interval that is there and no gap; 0 with neither."""
        before, after = self._interval_slope(i - 1, wheel), self._interval_slope(i, wheel)
        if before is None or after is None:
            return after if before is None and after is not None else (before or 0.0)
        return bessel_slope(self._t[i] - self._t[i - 1], before, self._t[i + 1] - self._t[i],
                            after)

    def _spline_slope(self, k: int, wheel: int) -> float:
        """The slope at message k of the C2 spline through the messages within SPLINE_REACH
        of it that moving intervals join (no gap, the wheel turning), its ends at their local
        slopes (so 0 beside a standing interval)."""
        def moving(j: int) -> bool:
            slope = self._interval_slope(j, wheel)
            return slope is not None and slope != 0.0

        lo, hi = k, k
        while lo > k - SPLINE_REACH and moving(lo - 1):
            lo -= 1
        while hi < k + SPLINE_REACH and moving(hi):
            hi += 1
        if k in (lo, hi):
            return self._local_slope(k, wheel)
        h = [self._t[j + 1] - self._t[j] for j in range(lo, hi)]
        s = [(self._phi[j + 1][wheel] - self._phi[j][wheel]) / h[j - lo] for j in range(lo, hi)]
        inner = spline_slopes(h, s, self._local_slope(lo, wheel), self._local_slope(hi, wheel))
        return inner[k - lo - 1]

    def _interpolate(self, i0: int, knots: NDArray[np.int64], t: NDArray[np.int64]
                     ) -> NDArray[np.float64]:
        """Wheel angles ``(len(t), 2)`` on the interpolant at times ``t`` within ``knots``
        (the messages ``i0 ..``)."""
        j = np.clip(np.searchsorted(knots, t, side='right') - 1, 0, knots.size - 2)
        phi = np.asarray(self._phi[i0:i0 + knots.size], dtype=float)
        slope = np.asarray([self._slope(i0 + k) for k in range(knots.size)], dtype=float)
        h = (knots[j + 1] - knots[j]).astype(float)[:, None]
        u = ((t - knots[j]).astype(float))[:, None] / h
        return hermite(u, h, phi[j], phi[j + 1], slope[j], slope[j + 1])


def _travel(a: tuple[float, float], b: tuple[float, float]) -> float:
    """|Δφ_L| + |Δφ_R| from wheel angles ``a`` to ``b`` [rad]."""
    return abs(b[0] - a[0]) + abs(b[1] - a[1])


def sub_path(times_ns: NDArray[np.int64], wheels_rad: NDArray[np.float64], start_ns: int,
             end_ns: int) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
    """The part ``[start_ns, end_ns]`` of a path (times ``(K,)`` increasing, wheel angles
    ``(K, 2)``) as :meth:`WheelOdometryBuffer.path` gives it, its ends interpolated linearly
    (the path's points are at most ``max_substep_s`` apart). The path must cover the part
    (OdometryCoverageError otherwise)."""
    if not (times_ns[0] <= start_ns <= end_ns <= times_ns[-1]):
        raise OdometryCoverageError(f'the path covers [{times_ns[0]}, {times_ns[-1]}] ns, '
                                    f'need [{start_ns}, {end_ns}]')
    inside = (times_ns > start_ns) & (times_ns < end_ns)
    t = np.concatenate([[start_ns], times_ns[inside], [end_ns]]).astype(np.int64)
    rel = (t - times_ns[0]).astype(float)
    base = (times_ns - times_ns[0]).astype(float)
    phi = np.column_stack([np.interp(rel, base, wheels_rad[:, 0]),
                           np.interp(rel, base, wheels_rad[:, 1])])
    keep = np.concatenate([[True], np.diff(t) > 0])
    return t[keep], phi[keep]


def path_steps(times_ns: NDArray[np.int64], wheels_rad: NDArray[np.float64]
               ) -> NDArray[np.float64]:
    """``(K, 3)`` sub-steps ``[Δφ_L, Δφ_R, Δt [s]]`` between consecutive path points."""
    return np.column_stack([np.diff(wheels_rad[:, 0]), np.diff(wheels_rad[:, 1]),
                            np.diff(times_ns) * 1e-9])

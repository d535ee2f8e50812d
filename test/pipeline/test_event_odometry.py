"""Odometry that comes with each scan, logged by event (issue 24): a line (a pose and its
scan, one stamp) per 0.2 m of travel, nothing while the robot stands, for seconds to
minutes. The scans' wheels are read at their own stamps, not interpolated, so the
odometry's slow median rate refuses nothing; a pause over which the wheels stood (or moved
no more than between two lines) is no gap, no time jump and no messages lost."""
from __future__ import annotations

import math

import numpy as np
import pytest

from odom_laser_calib.config import InputConfig, KeyframeConfig, OdometryConfig
from odom_laser_calib.matching.scan import LaserScanData
from odom_laser_calib.pipeline.frontend import Frontend
from odom_laser_calib.pipeline.keyframes import Decision
from odom_laser_calib.pipeline.losses import explain_losses
from odom_laser_calib.pipeline.odom_buffer import OdometryGapError, WheelOdometryBuffer

S = 1_000_000_000
T0 = 1_700_000_000_000_000_000
#: The event logger writes a line per this much travel [rad of wheel rotation] (0.2 m at a
#: 0.1 m radius), and this many lines in all.
EVENT_RAD, EVENTS = 2.0, 120
#: Standstills after these lines [s]: one beyond input's far-ahead limit (max(10 s, 100
#: periods)), one of a few periods.
STANDSTILLS_S = {30: 75.0, 80: 4.0}


def _scan(stamp_ns: int) -> LaserScanData:
    return LaserScanData(stamp_ns=stamp_ns, angle_min_rad=-math.pi / 2,
                         angle_increment_rad=math.pi / 179, time_increment_s=0.0,
                         scan_time_s=0.2, range_min_m=0.01, range_max_m=50.0,
                         ranges_m=np.full(180, 3.0))


def _event_log() -> list[tuple[int, float, float]]:
    """(stamp, φ_L, φ_R) of each line: speeds between 0.2 and 0.8 m/s, so lines 0.25-1 s
    apart; at each standstill a line is written when the robot stops and one when it
    starts (the poses either side agree)."""
    rng = np.random.default_rng(4)
    lines, t_s, phi = [], 0.0, 0.0
    for k in range(EVENTS):
        lines.append((T0 + int(round(t_s * S)), phi, 1.02 * phi))
        if k in STANDSTILLS_S:
            t_s += STANDSTILLS_S[k]
            lines.append((T0 + int(round(t_s * S)), phi, 1.02 * phi))
        t_s += EVENT_RAD / rng.uniform(2.0, 8.0)
        phi += EVENT_RAD
    return lines


#: The robot's nominal wheel radius and base [m].
ODOMETRY = OdometryConfig(nominal_wheel_radius_m=0.1, nominal_wheel_base_m=0.5)


@pytest.fixture(scope='module')
def event_frontend():
    fe = Frontend(ODOMETRY, KeyframeConfig(), InputConfig())
    jobs = []
    for stamp, left, right in _event_log():
        jobs += fe.add_wheels(stamp, left, right)
        jobs += fe.add_scan(_scan(stamp))
    return fe, jobs


def test_odometry_with_each_scan_needs_no_max_period(event_frontend):
    fe, jobs = event_frontend
    assert fe._buffer.median_period_ns * 1e-9 > OdometryConfig().max_period_s  # a slow stream
    keyframes = [j for j in jobs if j.decision is Decision.KEYFRAME]
    assert not any(k.startswith(('scan_odometry', 'interval_odometry')) for k in fe.counts), \
        fe.counts
    assert len(keyframes) >= EVENTS - 10  # a keyframe per 0.2 m, but at the chain's ends


def test_a_standstill_is_no_gap_no_time_jump_and_nothing_missing(event_frontend):
    fe, _ = event_frontend
    assert not any('time' in k for k in fe.counts), fe.counts
    assert fe.missing == {'odometry': 0, 'scan': 0}
    assert explain_losses(fe.counts, scans_received=EVENTS).sentences == ()


def test_slow_odometry_not_paired_with_the_scans_is_still_refused():
    fe = Frontend(OdometryConfig(), KeyframeConfig(), InputConfig())
    for k in range(40):  # 1 Hz odometry, 10 Hz scans between its messages
        fe.add_wheels(T0 + k * S, 0.5 * k, 0.5 * k)
        for j in range(1, 10):
            fe.add_scan(_scan(T0 + k * S + j * S // 10))
    assert fe.counts['scan_odometry_too_slow'] > 300


def test_a_gap_is_one_with_more_travel_than_between_two_messages():
    """A lost message while driving steadily is a gap; the same time with the wheels
    standing, or with no more travel than one message's, is none."""
    buffer = WheelOdometryBuffer(max_gap_s=0.25, buffer_s=60.0)
    t_ms = [0, 200, 400, 600, 800, 1200, 1400, 1600, 3600, 3800, 4000]
    phi = [0.0, 1.0, 2.0, 3.0, 4.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0]  # 1200 ms: 2 steps
    for t, p in zip(t_ms, phi):
        buffer.append(T0 + t * 1_000_000, p, p)
    with pytest.raises(OdometryGapError):
        buffer.steps(T0 + 700_000_000, T0 + 1300_000_000)
    assert buffer.steps(T0 + 1500_000_000, T0 + 3700_000_000)[:, 0].sum() == \
        pytest.approx(2.0, abs=0.05)  # 2 s for one message's travel: event-like, no gap


def test_stamps_that_only_leap_ahead_are_not_blamed_on_clocks():
    counts = {'odometry_time_far_ahead': 4, 'odometry_time_jump_forward': 1,
              'scan_odometry_too_slow': 6000}
    report = explain_losses(counts, scans_received=6917)
    assert report.sentences[0].startswith('6000 of 6917 scans lost as scan_odometry_too_slow')
    assert 'several clocks' not in report.summary()
    assert 'leap far ahead 4 times' in report.sentences[-1]

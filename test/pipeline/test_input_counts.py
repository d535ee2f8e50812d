"""The input counts a user reads in /diagnostics (``missing.*``, ``rejected.*``, ``ignored.*``),
against what was really done to the streams: ``missing`` counts only messages the stamps say
were lost in transport; scans set aside while frozen, messages rejected for their content,
bursts, stamps far ahead and odometry that jumps are each counted under their own name."""
from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest
from sim_feed import z_scores

from odom_laser_calib.config import KeyframeConfig, OdometryConfig
from odom_laser_calib.matching.scan import LaserScanData
from odom_laser_calib.pipeline.calibrator import Calibrator
from odom_laser_calib.pipeline.frontend import Frontend
from odom_laser_calib.pipeline.keyframes import Decision
from odom_laser_calib.sim import OdomEvent, ScanEvent, SimConfig, generate

MS = 1_000_000
S = 1_000_000_000
T0 = 1_700_000_000 * S
SCAN_PERIOD_NS = 100 * MS
ODOM_PERIOD_NS = 20 * MS
#: 14 years [ns]: the forward stamp jump a user saw turned into 22 billion "missing".
FOURTEEN_YEARS_NS = 14 * 365 * 24 * 3600 * S
#: Bursty stamps (a logger stamping on receipt) may be taken for at most this fraction of
#: the messages as missing, when none was lost [-].
BURSTY_MISSING_FRACTION = 0.01
#: After an odometry glitch every parameter of the live estimate within this many σ [-].
SIGMA_TOL = 3.0
#: No sample's wheel travels farther than this in the simulated drive (0.5 m/s at most, a
#: keyframe every 0.1 m or 0.26 rad) [m]: a glitch that reached a sample would.
MAX_SAMPLE_WHEEL_TRAVEL_M = 1.0


def _scan(stamp_ns: int, n: int = 360) -> LaserScanData:
    return LaserScanData(stamp_ns=stamp_ns, angle_min_rad=-np.pi,
                         angle_increment_rad=2 * np.pi / max(n, 1),
                         time_increment_s=0.1 / 360, scan_time_s=0.1, range_min_m=0.1,
                         range_max_m=30.0, ranges_m=np.full(n, 3.0))


def _frontend() -> tuple[Frontend, list[str]]:
    logs: list[str] = []
    fe = Frontend(OdometryConfig(), KeyframeConfig(),
                  log=lambda level, msg: logs.append(f'{level}: {msg}'))
    return fe, logs


def _events(start_ns: int, seconds: float, *, speed_rad_s: float = 0.0):
    """(stamp, kind) of odometry at 50 Hz and scans at 10 Hz, in stamp order; the wheels turn
    at ``speed_rad_s`` (0: the robot stands, nothing to match)."""
    odom = [(start_ns + k * ODOM_PERIOD_NS, 'odom')
            for k in range(int(seconds * S / ODOM_PERIOD_NS))]
    scans = [(start_ns + k * SCAN_PERIOD_NS + 1, 'scan')
             for k in range(int(seconds * S / SCAN_PERIOD_NS))]
    return [(t, kind, speed_rad_s * (t - start_ns) * 1e-9) for t, kind in sorted(odom + scans)]


def _play(target, events, *, scan=_scan) -> None:
    """Frontend or Calibrator alike: wheel angles and scans."""
    add_wheels = getattr(target, 'add_wheels', None) or target.add_wheel_angles
    for stamp, kind, phi in events:
        if kind == 'odom':
            add_wheels(stamp, phi, phi)
        else:
            target.add_scan(scan(stamp))


# -- 1. freeze ------------------------------------------------------------------------------
def test_scans_set_aside_while_frozen_are_ignored_not_missing():
    calibrator = Calibrator()
    events = _events(T0, 20.0)
    frozen = [e for e in events if 5 * S <= e[0] - T0 < 15 * S]
    _play(calibrator, [e for e in events if e[0] - T0 < 5 * S])
    calibrator.freeze(True)
    _play(calibrator, frozen)
    calibrator.freeze(False)
    _play(calibrator, [e for e in events if e[0] - T0 >= 15 * S])
    n_frozen = sum(kind == 'scan' for _, kind, _ in frozen)
    assert calibrator.ignored['scans_while_frozen'] == n_frozen == 100
    assert calibrator.missing == {'odometry': 0, 'scan': 0}
    assert not any(k.startswith('scan_time') for k in calibrator.all_counts())


# -- 2. missing: only what the stamps say was lost --------------------------------------------
def test_scans_rejected_for_their_content_are_not_missing():
    fe, _ = _frontend()
    n_empty = n_bad = n_dropped = 0

    def scan(stamp_ns: int) -> LaserScanData | None:
        nonlocal n_empty, n_bad
        k = (stamp_ns - T0) // SCAN_PERIOD_NS
        if k > 20 and k % 7 == 0:
            n_empty += 1
            return _scan(stamp_ns, n=0)
        if k > 20 and k % 11 == 0:
            n_bad += 1
            return dataclasses.replace(_scan(stamp_ns), angle_increment_rad=float('nan'))
        return _scan(stamp_ns)

    for stamp, kind, phi in _events(T0, 20.0):
        if kind == 'odom':
            fe.add_wheels(stamp, phi, phi)
        elif (stamp - T0) // SCAN_PERIOD_NS % 13 == 5 and stamp > T0 + 3 * S:  # truly lost
            # (after the first 20 scans, which give the period)
            n_dropped += 1
        else:
            fe.add_scan(scan(stamp))
    assert fe.counts['scan_empty'] == n_empty > 0
    assert fe.counts['scan_invalid_geometry'] == n_bad > 0
    assert fe.missing == {'odometry': 0, 'scan': n_dropped}


def _odometry_message(stamp_ns: int, *, x: float = 0.0, qw: float = 1.0):
    """A duck-typed nav_msgs/Odometry (the Calibrator reads fields, not types)."""
    sec, nanosec = divmod(stamp_ns, S)
    return SimpleNamespace(
        header=SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=nanosec), frame_id='odom'),
        child_frame_id='base_link',
        pose=SimpleNamespace(pose=SimpleNamespace(
            position=SimpleNamespace(x=x, y=0.0, z=0.0),
            orientation=SimpleNamespace(x=0.0, y=0.0, z=0.0, w=qw))))


def test_odometry_rejected_for_its_content_is_not_missing():
    calibrator = Calibrator()
    n_bad = 0
    for k in range(500):
        bad = k > 50 and k % 9 == 0  # an unnormalised quaternion, or a NaN position
        n_bad += bad
        x = float('nan') if bad and k % 2 else 0.0
        calibrator.add_message(_odometry_message(T0 + k * ODOM_PERIOD_NS, x=x,
                                                 qw=2.0 if bad else 1.0))
    assert calibrator.all_counts()['odom_invalid'] == n_bad > 0
    assert calibrator.missing['odometry'] == 0


def test_a_burst_of_scans_leaves_the_period_and_ordinary_gaps_alone():
    """40 scans 1 µs apart (a driver flushing its queue) among 10 Hz scans, and one scan
    truly lost 5 s later: one missing, not millions."""
    fe, _ = _frontend()
    events = _events(T0, 20.0)
    burst_ns = T0 + 8 * S + 50 * MS
    lost_ns = T0 + 13 * S + 1
    burst = [(burst_ns + i * 1000, 'scan', 0.0) for i in range(40)]
    _play(fe, sorted([e for e in events if e[0] != lost_ns] + burst))
    assert fe.missing == {'odometry': 0, 'scan': 1}
    assert fe._rates['scan'].period_ns == pytest.approx(SCAN_PERIOD_NS, rel=0.01)


def test_bursty_stamps_of_a_logger_lose_nothing():
    """Stamps taken on receipt, as in the Intel log: 10 Hz odometry and 5 Hz scans arrive in
    bursts every 0.5 s, 0.1 ms apart; none is lost."""
    fe, _ = _frontend()
    events = []
    for burst in range(200):
        t = T0 + burst * 500 * MS
        events += [(t + i * 100_000, 'odom', 0.0) for i in range(5)]
        events += [(t + 700_000 + i * 100_000, 'scan', 0.0) for i in range(3)]
    _play(fe, events)
    received = {'odometry': 1000, 'scan': 600}
    for stream, n in received.items():
        assert fe.missing[stream] <= BURSTY_MISSING_FRACTION * n, fe.missing


def test_a_forward_stamp_jump_is_a_timeline_jump_and_restarts_the_chain():
    fe, logs = _frontend()
    _play(fe, _events(T0, 5.0, speed_rad_s=5.0))
    jobs = []
    for stamp, kind, phi in _events(T0 + FOURTEEN_YEARS_NS, 5.0, speed_rad_s=5.0):
        jobs += fe.add_wheels(stamp, phi, phi) if kind == 'odom' else fe.add_scan(_scan(stamp))
    assert fe.counts['odometry_time_jump_forward'] == 1
    assert fe.counts['scan_time_jump_forward'] + fe.counts['scan_ahead_of_odometry'] >= 1
    assert fe.missing == {'odometry': 0, 'scan': 0}
    jumps_s = [float(m.split('jumped forward by ')[1].split()[0]) for m in logs
               if 'jumped forward by' in m]
    assert jumps_s == [pytest.approx(FOURTEEN_YEARS_NS * 1e-9, abs=5.0)]
    assert jobs and jobs[0].decision is Decision.FIRST
    assert sum(j.decision is Decision.KEYFRAME for j in jobs) >= 5  # collecting again


def test_one_odometry_stamp_far_ahead_costs_one_message():
    fe, _ = _frontend()
    events = _events(T0, 10.0, speed_rad_s=5.0)
    glitch = next(i for i, e in enumerate(events) if e[1] == 'odom' and e[0] > T0 + 5 * S)
    stamp, kind, phi = events[glitch]
    events[glitch] = (stamp + FOURTEEN_YEARS_NS, kind, phi)
    _play(fe, events)
    counts = fe.counts
    assert counts['odometry_time_far_ahead'] == 1
    assert not any('jump' in k for k in counts), counts
    assert fe.missing == {'odometry': 0, 'scan': 0}


# -- 3. stamps before 1970 ----------------------------------------------------------------------
def test_negative_stamps_are_named_and_counted():
    logs: list[str] = []
    calibrator = Calibrator(log=lambda level, msg: logs.append(msg))
    message = _odometry_message(0)
    message.header.stamp.sec = -5
    assert calibrator.add_message(message) == ''
    calibrator.add_scan(_scan(-5 * S))
    counts = calibrator.all_counts()
    assert counts['odometry_stamp_negative'] == 1 and counts['scan_stamp_negative'] == 1
    assert 'odometry_stamp_zero' not in counts and 'scan_stamp_zero' not in counts
    assert any('-5.000 s' in m and 'before 1970' in m for m in logs), logs
    assert not any('stamped 0' in m for m in logs), logs


# -- 4. odometry that jumps ---------------------------------------------------------------------
@pytest.fixture(scope='module')
def drive():
    return generate(40.0, SimConfig(seed=6, scan_beams=180))


def test_an_odometry_pose_100_m_off_for_one_message_is_counted_and_reaches_nothing(drive):
    calibrator = Calibrator()
    glitch = next(ev for ev in drive if isinstance(ev, OdomEvent)
                  and ev.stamp_ns > drive.start_ns + 20 * S)
    for ev in drive:
        if isinstance(ev, OdomEvent):
            pose = ev.pose
            if ev is glitch:
                pose = (pose[0] + 100.0, pose[1], pose[2])
            calibrator.add_odometry_pose(ev.stamp_ns, pose)
        elif isinstance(ev, ScanEvent):
            calibrator.add_scan(ev.scan)
    counts = calibrator.all_counts()
    assert counts['odometry_jump'] == 1
    assert not any('time_' in k for k in counts), counts
    samples = calibrator.samples()
    radius_m = calibrator.odometry_config.nominal_wheel_radius_m
    travel_m = [np.abs(s.wheel_steps[:, :2]).sum(axis=0).max() * radius_m for s in samples]
    assert max(travel_m) < MAX_SAMPLE_WHEEL_TRAVEL_M
    live = calibrator.status()
    assert live.result is not None and live.plausibility.ok, live.plausibility.summary()
    z = z_scores(live.result, drive)
    assert np.all(np.abs(z) < SIGMA_TOL), z.round(2)


def test_odometry_that_restarts_elsewhere_is_taken_after_consecutive_messages():
    """The driver restarts and its wheel angles begin again at 0: after
    input.time_jump_messages messages that continue there, the odometry restarts."""
    fe, logs = _frontend()
    _play(fe, _events(T0, 5.0, speed_rad_s=5.0))
    jobs = []
    for stamp, kind, phi in _events(T0 + 5 * S, 5.0, speed_rad_s=5.0):
        phi -= 1000.0  # 50 m of wheel travel back in 20 ms
        jobs += fe.add_wheels(stamp, phi, phi) if kind == 'odom' else fe.add_scan(_scan(stamp))
    jumps = fe.counts['odometry_jump']
    assert fe.counts['odometry_restart'] == 1 and jumps == 4  # time_jump_messages − 1
    assert any('odometry restarts' in m for m in logs), logs
    assert sum(j.decision is Decision.KEYFRAME for j in jobs) >= 5
    assert all(np.abs(j.steps[:, :2]).max(initial=0) < 10.0 for j in jobs)

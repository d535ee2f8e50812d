"""The pipeline attacked as a careless or hostile publisher would: stray publishers with stamp 0
or another clock, recorded data looping, broken quaternions, frames that change, scans from
the future. Each attack is survived, counted by its reason, and the calibration afterwards is
still within SIGMA_TOL of the simulator's truth."""
from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest
from sim_feed import laser_motion_errors_m, z_scores

from odom_laser_calib.pipeline.calibrator import Calibrator
from odom_laser_calib.pipeline.input_checks import StampGuard
from odom_laser_calib.sim import OdomEvent, ScanEvent, SimConfig, generate

#: Every parameter within this many reported σ of the truth after the attack.
SIGMA_TOL = 3.0
#: An attack costs at most this fraction of the samples of the clean drive.
MAX_SAMPLE_LOSS = 0.1
DRIVE_S = 90.0
#: σ after the loops within this factor of one play's (another sample set: the chain restarts
#: elsewhere; counting every interval three times would give 1/√3 = 0.58).
SIGMA_RATIO_TOL = 1.3
#: A sample this far from the true laser motion over its wheel interval is mispaired [m].
MISPAIRED_ERROR_M = 0.05


@pytest.fixture(scope='module')
def stream():
    return generate(DRIVE_S, SimConfig(seed=6, scan_beams=180))


def _messages(stream):
    """(index, event) of the odometry and scan events (joint states left out)."""
    return enumerate(e for e in stream if isinstance(e, (OdomEvent, ScanEvent)))


@pytest.fixture(scope='module')
def clean(stream):
    calibrator = _feed(Calibrator(), stream)
    return calibrator.estimate(), len(calibrator.samples())


def _feed(calibrator: Calibrator, events) -> Calibrator:
    for ev in events:
        if isinstance(ev, OdomEvent):
            calibrator.add_odometry_pose(ev.stamp_ns, ev.pose)
        elif isinstance(ev, ScanEvent):
            calibrator.add_scan(ev.scan)
    return calibrator


def _odometry_message(ev: OdomEvent, *, stamp_ns: int | None = None, frame: str = 'odom',
                      quaternion: tuple[float, float, float, float] | None = None):
    """A duck-typed nav_msgs/Odometry (the Calibrator reads fields, not types)."""
    stamp = ev.stamp_ns if stamp_ns is None else stamp_ns
    yaw = ev.pose[2]
    qx, qy, qz, qw = quaternion or (0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2))
    return SimpleNamespace(
        header=SimpleNamespace(stamp=SimpleNamespace(sec=stamp // 10**9, nanosec=stamp % 10**9),
                               frame_id=frame),
        child_frame_id='base_link',
        pose=SimpleNamespace(pose=SimpleNamespace(
            position=SimpleNamespace(x=ev.pose[0], y=ev.pose[1], z=0.0),
            orientation=SimpleNamespace(x=qx, y=qy, z=qz, w=qw))))


def _scan_message(ev: ScanEvent, *, stamp_ns: int | None = None, frame: str = 'laser'):
    scan = ev.scan
    stamp = scan.stamp_ns if stamp_ns is None else stamp_ns
    return SimpleNamespace(
        header=SimpleNamespace(stamp=SimpleNamespace(sec=stamp // 10**9, nanosec=stamp % 10**9),
                               frame_id=frame),
        angle_min=scan.angle_min_rad, angle_increment=scan.angle_increment_rad,
        time_increment=scan.time_increment_s, scan_time=scan.scan_time_s,
        range_min=scan.range_min_m, range_max=scan.range_max_m, ranges=list(scan.ranges_m))


def _assert_calibrates(calibrator: Calibrator, stream, clean) -> None:
    samples = calibrator.samples()
    assert len(samples) >= (1.0 - MAX_SAMPLE_LOSS) * clean[1]
    assert np.all(laser_motion_errors_m(samples, stream) < MISPAIRED_ERROR_M)
    z = z_scores(calibrator.estimate(), stream)
    assert np.all(np.abs(z) < SIGMA_TOL), z.round(2)


def test_stray_publishers_with_stamp_zero_are_counted_and_change_nothing(stream, clean):
    """A second publisher on /scan and /odom that never sets header.stamp: each of its
    messages is rejected as stamped 0; the real ones keep the chain going."""
    calibrator = Calibrator()
    n_scan_strays = n_odom_strays = 0
    for k, ev in _messages(stream):
        calibrator.add_message(_scan_message(ev) if isinstance(ev, ScanEvent)
                               else _odometry_message(ev))
        if isinstance(ev, ScanEvent) and k % 3 == 0:
            calibrator.add_message(_scan_message(ev, stamp_ns=0))
            n_scan_strays += 1
        if isinstance(ev, OdomEvent) and k % 10 == 0:
            calibrator.add_message(_odometry_message(ev, stamp_ns=0))
            n_odom_strays += 1
    counts = calibrator.all_counts()
    assert counts['scan_stamp_zero'] == n_scan_strays > 0
    assert counts['odometry_stamp_zero'] == n_odom_strays > 0
    assert 'scan_time_jump' not in counts and 'odometry_time_jump' not in counts
    _assert_calibrates(calibrator, stream, clean)


def test_a_stray_publisher_on_another_clock_is_kept_out(stream, clean):
    """Scans and odometry from a publisher 100 s behind, interleaved with the real ones: never
    taken for a jump back (the real timeline goes on between them)."""
    calibrator = Calibrator()
    behind_ns = 100 * 10**9
    for k, ev in enumerate(stream):
        _feed(calibrator, [ev])
        if k % 7 == 0:
            stray = dataclasses.replace(ev, stamp_ns=ev.stamp_ns - behind_ns)
            if isinstance(ev, ScanEvent):
                stray = dataclasses.replace(
                    ev, scan=dataclasses.replace(ev.scan, stamp_ns=ev.stamp_ns - behind_ns))
            _feed(calibrator, [stray])
    counts = calibrator.all_counts()
    assert counts['scan_time_backwards'] > 0 and counts['odometry_time_backwards'] > 0
    assert 'scan_time_jump' not in counts and 'odometry_time_jump' not in counts
    _assert_calibrates(calibrator, stream, clean)


def test_a_bag_in_a_loop_keeps_calibrating_without_counting_data_twice(stream, clean):
    """The recording's second half, then the whole recording twice (a bag started mid-way and
    looping): after each jump back the chain restarts, the first half (new data time) is
    estimated live as it comes, and the replayed intervals are not new samples (σ must stay
    what one play gives, not shrink by √3)."""
    half_ns = stream.start_ns + int(DRIVE_S / 2 * 1e9)
    calibrator = _feed(Calibrator(), (e for e in stream if e.stamp_ns >= half_ns))
    after_second_half = calibrator.status().sequence
    _feed(calibrator, (e for e in stream if e.stamp_ns < half_ns))
    assert calibrator.status().sequence > after_second_half  # live re-estimation goes on
    _feed(calibrator, (e for e in stream if e.stamp_ns >= half_ns))
    _feed(calibrator, stream)
    counts = calibrator.all_counts()
    assert counts.get('odometry_time_jump', 0) + counts.get('scan_time_jump', 0) >= 2
    assert counts['samples_replayed'] > 0.8 * clean[1]
    samples = calibrator.samples()
    assert (1.0 - MAX_SAMPLE_LOSS) * clean[1] <= len(samples) <= (1.0 + MAX_SAMPLE_LOSS) * clean[1]
    result = calibrator.estimate()
    ratio = result.estimate.std / clean[0].estimate.std  # counted three times: 1/√3 = 0.58
    assert np.all((ratio > 1.0 / SIGMA_RATIO_TOL) & (ratio < SIGMA_RATIO_TOL)), ratio
    assert np.all(np.abs(z_scores(result, stream)) < SIGMA_TOL)


@pytest.mark.parametrize('quaternion, norm', [((0.0, 0.0, 0.0, 2.0), '2'),
                                              ((0.0, 0.0, 0.0, 0.0), '0')])
def test_quaternions_that_are_not_unit_are_rejected(stream, quaternion, norm):
    calibrator = Calibrator()
    ev = next(e for e in stream if isinstance(e, OdomEvent))
    problem = calibrator.add_message(_odometry_message(ev, quaternion=quaternion))
    assert f'quaternion has norm {norm}' in problem
    assert calibrator.all_counts()['odom_invalid'] == 1


def test_a_second_scanner_or_odometry_frame_on_the_topic_is_rejected(stream, clean):
    calibrator = Calibrator()
    n_other = 0
    for k, ev in _messages(stream):
        if isinstance(ev, ScanEvent):
            calibrator.add_message(_scan_message(ev))
            if k % 5 == 0:
                n_other += 1
                later = ev.scan.stamp_ns + 1_000_000
                assert 'two publishers' in calibrator.add_message(
                    _scan_message(ev, stamp_ns=later, frame='rear_laser'))
        else:
            calibrator.add_message(_odometry_message(ev))
    counts = calibrator.all_counts()
    assert counts['scan_frame_changed'] == n_other > 0
    assert calibrator.laser_frame == 'laser'
    _assert_calibrates(calibrator, stream, clean)


def test_received_messages_are_counted_per_stream(stream):
    calibrator = Calibrator()
    for _, ev in _messages(stream):
        calibrator.add_message(_scan_message(ev) if isinstance(ev, ScanEvent)
                               else _odometry_message(ev))
    assert calibrator.received['scan'] == len(stream.of_type(ScanEvent))
    assert calibrator.received['odometry'] == len(stream.of_type(OdomEvent))
    assert calibrator.missing == {'odometry': 0, 'scan': 0}


def test_lost_scans_are_estimated_from_the_stamp_gaps(stream):
    calibrator = Calibrator()
    n_scans = n_dropped = 0
    for ev in stream:
        if isinstance(ev, ScanEvent):
            n_scans += 1
            if n_scans > 20 and n_scans % 11 == 0:  # after the period is known
                n_dropped += 1
                continue
        _feed(calibrator, [ev])
    assert calibrator.missing['scan'] == n_dropped > 0


def test_scans_on_a_clock_ahead_of_the_odometry_are_rejected_and_say_why(stream):
    logs = []
    calibrator = Calibrator(log=lambda level, message: logs.append(message))
    ahead_ns = 120 * 10**9  # beyond input.max_scan_lead
    for ev in stream:
        if isinstance(ev, ScanEvent):
            ev = dataclasses.replace(ev, scan=dataclasses.replace(
                ev.scan, stamp_ns=ev.scan.stamp_ns + ahead_ns))
        _feed(calibrator, [ev])
    counts = calibrator.all_counts()
    assert counts['scan_ahead_of_odometry'] >= 0.95 * len(stream.of_type(ScanEvent))
    assert any('different clocks' in m for m in logs)
    assert calibrator.samples() == []


def test_one_scan_from_the_future_costs_one_scan(stream, clean):
    calibrator = Calibrator()
    done = False
    for ev in stream:
        _feed(calibrator, [ev])
        if isinstance(ev, ScanEvent) and not done and ev.stamp_ns > stream.start_ns + 30 * 10**9:
            future = dataclasses.replace(ev.scan, stamp_ns=ev.stamp_ns + 3600 * 10**9)
            calibrator.add_scan(future)
            done = True
    counts = calibrator.all_counts()
    assert counts['scan_ahead_of_odometry'] == 1
    assert 'scan_time_jump' not in counts
    _assert_calibrates(calibrator, stream, clean)


def test_stamp_guard_takes_a_jump_only_after_consecutive_messages_on_the_new_time():
    guard = StampGuard(jump_messages=3)
    assert [guard.check(t) for t in (10, 20, 30)] == ['', '', '']
    assert guard.check(0) == 'stamp_zero'
    assert guard.check(30) == 'duplicate_stamp'
    assert [guard.check(t) for t in (5, 6, 40, 7, 8)] == \
        ['time_backwards', 'time_backwards', '', 'time_backwards', 'time_backwards']
    assert guard.check(9) == 'time_jump' and guard.jump_back_s == pytest.approx(31e-9)
    assert guard.check(10) == ''   # the new timeline

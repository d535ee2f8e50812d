"""Odometry buffer, keyframe selection and the pipeline front-end, without ROS."""
from __future__ import annotations

import numpy as np
import pytest

from odom_laser_calib.config import KeyframeConfig, OdometryConfig
from odom_laser_calib.core import se2
from odom_laser_calib.core.odometry import arc_motion
from odom_laser_calib.matching.scan import LaserScanData
from odom_laser_calib.pipeline.frontend import Frontend
from odom_laser_calib.pipeline.keyframes import Decision, KeyframeSelector
from odom_laser_calib.pipeline.losses import explain_losses
from odom_laser_calib.pipeline.odom_buffer import (
    OdometryCoverageError,
    OdometryGapError,
    WheelOdometryBuffer,
)
from odom_laser_calib.pipeline.odom_input import WheelAnglesFromPoses

MS = 1_000_000
T0 = 1_700_000_000_000_000_000


def _scan(stamp_ns: int, n: int = 360, time_increment_s: float = 0.1 / 360,
          angle_min_rad: float = -np.pi) -> LaserScanData:
    return LaserScanData(stamp_ns=stamp_ns, angle_min_rad=angle_min_rad,
                         angle_increment_rad=2 * np.pi / max(n, 1),
                         time_increment_s=time_increment_s, scan_time_s=0.1, range_min_m=0.1,
                         range_max_m=30.0, ranges_m=np.full(n, 3.0))


def test_buffer_interpolates_and_cuts_sub_steps_at_messages():
    b = WheelOdometryBuffer(max_gap_s=0.25, buffer_s=10.0)
    for k in range(11):
        assert b.append(T0 + k * 20 * MS, 0.1 * k, -0.2 * k).accepted
    assert b.at(T0 + 30 * MS) == pytest.approx((0.15, -0.3))
    steps = b.steps(T0 + 10 * MS, T0 + 75 * MS)
    assert steps.shape == (4, 3)
    assert steps[:, 0].sum() == pytest.approx(0.325) and steps[:, 2].sum() == pytest.approx(0.065)
    with pytest.raises(OdometryCoverageError):
        b.at(T0 + 500 * MS)


def test_buffer_rejects_backwards_and_duplicate_stamps_and_reports_gaps():
    b = WheelOdometryBuffer(max_gap_s=0.25, buffer_s=10.0)
    b.append(T0, 0.0, 0.0)
    b.append(T0 + 100 * MS, 1.0, 1.0)
    assert b.append(T0 + 100 * MS, 1.0, 1.0).reason == 'duplicate_stamp'
    back = b.append(T0 + 50 * MS, 1.0, 1.0)
    assert back.reason == 'time_backwards' and back.jump_back_s == pytest.approx(0.05)
    b.append(T0 + 600 * MS, 2.0, 2.0)
    with pytest.raises(OdometryGapError, match='gap of 0.500 s'):
        b.steps(T0 + 50 * MS, T0 + 650 * MS - 60 * MS)


def test_buffer_forgets_data_older_than_its_length():
    b = WheelOdometryBuffer(max_gap_s=1.0, buffer_s=1.0)
    for k in range(30):
        b.append(T0 + k * 100 * MS, k, k)
    assert len(b) <= 11


def test_wheel_angles_from_nominal_odometry_poses_including_reverse():
    r, base = 0.05, 0.30
    to_wheels = WheelAnglesFromPoses(nominal_wheel_radius_m=r, nominal_wheel_base_m=base)
    rng = np.random.default_rng(0)
    pose = np.zeros(3)
    total = np.zeros(2)
    to_wheels.update(pose)
    for _ in range(100):
        phi = rng.uniform(-0.5, 0.5, 2)
        pose = se2.compose(pose, arc_motion(phi[0], phi[1], radius_left_m=r, radius_right_m=r,
                                            wheel_base_m=base))
        total += phi
        angles = to_wheels.update(pose)
    assert np.allclose(angles, total, atol=1e-9)


def test_keyframes_on_translation_rotation_time_and_stationary():
    cfg = KeyframeConfig(min_translation_m=0.2, min_rotation_rad=0.26, max_interval_s=2.0,
                         stationary_wheel_rad=0.02)
    sel = KeyframeSelector(cfg)
    kw = dict(radius_left_m=0.05, radius_right_m=0.05, wheel_base_m=0.3)
    assert sel.consider(T0, (0.0, 0.0), **kw) is Decision.FIRST
    sel.accept(T0, (0.0, 0.0))
    assert sel.consider(T0 + 100 * MS, (1.0, 1.0), **kw) is Decision.SKIP         # 5 cm
    assert sel.consider(T0 + 100 * MS, (4.1, 4.1), **kw) is Decision.KEYFRAME     # 20.5 cm
    assert sel.consider(T0 + 100 * MS, (-0.8, 0.8), **kw) is Decision.KEYFRAME    # 15.3°
    assert sel.consider(T0 + 2100 * MS, (0.5, 0.5), **kw) is Decision.KEYFRAME    # slow
    assert sel.consider(T0 + 2100 * MS, (0.01, 0.0), **kw) is Decision.STATIONARY


def _frontend(**odometry) -> tuple[Frontend, list[str]]:
    logs: list[str] = []
    fe = Frontend(OdometryConfig(**odometry), KeyframeConfig(),
                  log=lambda level, msg: logs.append(f'{level}: {msg}'))
    return fe, logs


def _drive(fe: Frontend, start_ns: int, seconds: float, speed_rad_s: float = 10.0,
           scan_hz: float = 10.0, odom_hz: float = 50.0, phi0: float = 0.0,
           grids: tuple[tuple[int, float], ...] = ((360, -np.pi),)) -> list:
    """Straight driving: odometry at odom_hz, scans at scan_hz, the k-th on the grid
    ``grids[k % len(grids)]`` (beams, angle_min [rad]); returns the jobs."""
    jobs, scans = [], 0
    events = [(start_ns + int(k * 1e9 / odom_hz), 'odom') for k in range(int(seconds * odom_hz))]
    events += [(start_ns + int(k * 1e9 / scan_hz), 'scan') for k in range(int(seconds * scan_hz))]
    for stamp, kind in sorted(events):
        if kind == 'odom':
            phi = phi0 + speed_rad_s * (stamp - start_ns) * 1e-9
            jobs += fe.add_wheels(stamp, phi, phi)
        else:
            n, angle_min_rad = grids[scans % len(grids)]
            jobs += fe.add_scan(_scan(stamp, n, angle_min_rad=angle_min_rad))
            scans += 1
    return jobs


def test_frontend_emits_keyframes_with_sub_steps_after_odometry_covers_the_sweep():
    fe, _ = _frontend(merge_tolerance_rad=0.0)
    jobs = _drive(fe, T0, 3.0)  # 0.5 m/s: a keyframe every 0.4 s
    decisions = [j.decision for j in jobs]
    assert decisions[0] is Decision.FIRST
    assert decisions.count(Decision.KEYFRAME) >= 6
    k = next(j for j in jobs if j.decision is Decision.KEYFRAME)
    assert k.steps.shape[0] >= 10  # one sub-step per 20 ms odometry interval
    assert k.odometry_times_ns[0] == k.scan.stamp_ns and \
        k.odometry_times_ns[-1] >= k.scan.stamp_ns + 99 * MS
    merged = _drive(_frontend()[0], T0, 3.0)  # straight at constant speed: one arc per sample
    assert all(j.steps.shape[0] == 1 for j in merged if j.decision is Decision.KEYFRAME)


def test_frontend_drops_scans_odometry_never_covers():
    fe, _ = _frontend(max_wait_s=0.5)
    fe.add_wheels(T0, 0.0, 0.0)
    for k in range(20):
        fe.add_scan(_scan(T0 + k * 100 * MS))
    assert fe.counts['scan_odometry_timeout'] >= 10


def test_frontend_time_jump_back_resets_and_says_so():
    fe, logs = _frontend()
    _drive(fe, T0, 2.0)
    jobs = _drive(fe, T0 - 5_000 * MS, 2.0)  # the recording loops
    assert fe.counts['odometry_time_jump'] + fe.counts['scan_time_jump'] >= 1
    assert any('jumped back' in m for m in logs)
    assert jobs and jobs[0].decision is Decision.FIRST


def test_frontend_keeps_the_chain_across_angle_grids_and_counts_the_changes():
    """An interlacing scanner's grids: the start angle changes, then the beam count and
    increment too: the same keyframes as on one grid, the changes counted (not as losses)
    and logged once."""
    fe, logs = _frontend()
    grids = ((360, -np.pi), (360, -np.pi + np.pi / 360), (720, -np.pi))
    jobs = _drive(fe, T0, 3.0, grids=grids)
    plain = _drive(_frontend()[0], T0, 3.0)
    assert [(j.decision, j.scan.stamp_ns) for j in jobs] == \
        [(j.decision, j.scan.stamp_ns) for j in plain]
    assert [j.decision for j in jobs].count(Decision.FIRST) == 1
    scans = 30
    assert fe.counts['scan_grid_changed'] == scans - 1
    assert fe.counts['scan_beam_count_changed'] == sum(
        grids[k % 3][0] != grids[(k - 1) % 3][0] for k in range(1, scans))
    assert explain_losses(fe.counts, scans_received=scans).sentences == ()
    changed = [m for m in logs if 'angle grid changed' in m]
    assert len(changed) == 1 and changed[0].startswith('info: ') and \
        'from 360 beams from -180° every 1° to 360 beams from -179.5° every 1°' in changed[0]


def test_frontend_interval_over_an_odometry_gap_gives_no_sample():
    fe, _ = _frontend(max_gap_s=0.2, merge_tolerance_rad=0.0)
    jobs = _drive(fe, T0, 1.0)
    jobs += _drive(fe, T0 + 1600 * MS, 1.0, phi0=16.0)  # 0.6 s without odometry
    assert fe.counts['interval_odometry_gap'] + fe.counts['scan_odometry_gap'] >= 1
    assert all(j.steps[:, 2].max(initial=0) <= 0.2 + 1e-9 for j in jobs)


def test_frontend_counts_empty_scans():
    fe, logs = _frontend()
    fe.add_scan(_scan(T0, n=0))
    assert fe.counts['scan_empty'] == 1 and 'empty LaserScan' in logs[0]


@pytest.mark.parametrize('field, value', [('angle_increment_rad', float('nan')),
                                          ('angle_increment_rad', 0.0),
                                          ('angle_min_rad', float('inf')),
                                          ('time_increment_s', float('nan')),
                                          ('time_increment_s', -1e-4)])
def test_frontend_rejects_scans_with_unusable_geometry(field, value):
    import dataclasses
    fe, logs = _frontend()
    fe.add_scan(dataclasses.replace(_scan(T0), **{field: value}))
    assert fe.counts['scan_invalid_geometry'] == 1 and 'LaserScan ignored' in logs[0]

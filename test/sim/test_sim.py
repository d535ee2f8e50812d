"""The simulated robot (odom_laser_calib.sim) against its own ground truth.

Independent checks: odometry is re-integrated here with a plain loop, and scans are re-cast
with the test-owned ray-caster of ``synthetic_scans`` rather than the simulator's.
"""
from __future__ import annotations

import math
import time

import numpy as np
import pytest
from synthetic_scans import raycast as reference_raycast

from odom_laser_calib.sim import (
    LIDAR_270_40HZ,
    JointEvent,
    OdomEvent,
    ScanEvent,
    SimConfig,
    generate,
    iter_events,
)
from odom_laser_calib.sim import world as world_mod
from odom_laser_calib.sim.robot import command_to_true_twist_matrix

#: Odometry re-integrated here vs the stream's own: float round-off only [m, rad].
REINTEGRATION_TOL = 1e-9
#: 1 cm range noise: the sample std must be within this ratio of it.
NOISE_STD_RATIO_TOL = 0.15
#: Window over which true-parameter odometry is compared with the true motion [odometry periods].
WINDOW_PERIODS = 50
#: Exact scan geometry with noise off [m].
GEOMETRY_TOL_M = 1e-9


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def _integrate(increments: np.ndarray, rl: float, rr: float, b: float) -> np.ndarray:
    """Plain-loop exact-arc dead reckoning from the origin; poses (K + 1, 3), yaw unwrapped."""
    out = [(0.0, 0.0, 0.0)]
    x = y = th = 0.0
    for dl, dr in increments:
        ds, dth = 0.5 * (rl * dl + rr * dr), (rr * dr - rl * dl) / b
        half = 0.5 * dth
        chord = ds * (math.sin(half) / half if half else 1.0)
        x, y, th = x + chord * math.cos(th + half), y + chord * math.sin(th + half), th + dth
        out.append((x, y, th))
    return np.array(out)


def _relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Motion from poses a to poses b (both (N, 3)) in a's frame."""
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    d = b - a
    return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], _wrap(d[:, 2])])


@pytest.fixture(scope='module')
def stream():
    return generate(60.0, SimConfig(seed=3, slip_episodes_per_minute=6.0))


def _scans_equal(a, b) -> bool:
    return (a.stamp_ns == b.stamp_ns and a.scan.time_increment_s == b.scan.time_increment_s
            and np.array_equal(a.scan.ranges_m, b.scan.ranges_m, equal_nan=True))


def _events_equal(a, b) -> bool:
    if type(a) is not type(b):
        return False
    return _scans_equal(a, b) if isinstance(a, ScanEvent) else a == b


def test_stream_is_deterministic_for_a_seed_and_the_iterator_gives_the_same_events():
    a = generate(8.0, SimConfig(seed=11))
    b = generate(8.0, SimConfig(seed=11))
    lazy = list(iter_events(8.0, SimConfig(seed=11)))
    other = generate(8.0, SimConfig(seed=12))
    assert len(a) == len(b) == len(lazy)
    assert all(_events_equal(x, y) for x, y in zip(a, b))
    assert all(_events_equal(x, y) for x, y in zip(a, lazy))
    assert not all(_events_equal(x, y) for x, y in zip(a, other))


def test_iterator_is_lazy_for_long_drives():
    t0 = time.perf_counter()
    events = iter_events(3600.0)
    first = [next(events) for _ in range(200)]
    assert time.perf_counter() - t0 < 2.0  # an hour up front would take far longer
    assert first[0].stamp_ns == 1_700_000_000_000_000_000


def test_events_are_ordered_by_availability_at_the_configured_rates(stream):
    cfg = stream.config
    available = np.array([e.available_ns for e in stream])
    assert np.all(np.diff(available) >= 0)
    odom = stream.of_type(OdomEvent)
    joints = stream.of_type(JointEvent)
    scans = stream.of_type(ScanEvent)
    assert len(odom) == len(joints) == 60 * 50 + 1
    assert [e.stamp_ns for e in odom] == [e.stamp_ns for e in joints]
    assert np.all(np.diff([e.stamp_ns for e in odom]) == cfg.odom_period_ns)
    assert np.all(np.diff([e.stamp_ns for e in scans]) == cfg.scan_period_ns)
    assert scans[0].stamp_ns == stream.start_ns + round(cfg.scan_start_offset_s * 1e9)
    assert available.max() <= stream.end_ns
    assert len(scans) == 599  # the 600th sweep's last beam would fire after the end


def test_odometry_integrates_the_encoder_increments_with_the_nominal_values(stream):
    q = np.array([e.positions_rad for e in stream.of_type(JointEvent)])
    odom = stream.of_type(OdomEvent)
    r, b = stream.nominal['wheel_radius'], stream.nominal['wheel_base']
    expected = _integrate(np.diff(q, axis=0), r, r, b)
    poses = np.array([e.pose for e in odom])
    assert np.abs(poses[:, :2] - expected[:, :2]).max() < REINTEGRATION_TOL
    assert np.abs(_wrap(poses[:, 2] - expected[:, 2])).max() < REINTEGRATION_TOL
    # Twist and wheel speeds: the last period's increments over its duration.
    period_s = stream.config.odom_period_ns * 1e-9
    dq = np.diff(q, axis=0)
    twist = np.array([e.twist for e in odom])[1:]
    assert np.allclose(twist[:, 0], 0.5 * r * (dq[:, 0] + dq[:, 1]) / period_s, atol=1e-12)
    assert np.allclose(twist[:, 1], r * (dq[:, 1] - dq[:, 0]) / b / period_s, atol=1e-12)
    velocities = np.array([e.velocities_rad_s for e in stream.of_type(JointEvent)])[1:]
    assert np.allclose(velocities, dq / period_s, atol=1e-12)
    # Encoders are quantised to whole ticks.
    ticks = q / (2 * np.pi / stream.config.encoder_ticks_per_rev)
    assert np.allclose(ticks, np.round(ticks), atol=1e-6)


def test_true_values_reproduce_the_true_motion_except_while_a_wheel_slips(stream):
    cfg = stream.config
    joints = stream.of_type(JointEvent)
    t = np.array([e.stamp_ns for e in joints])
    q = np.array([e.positions_rad for e in joints])
    truth = stream.truth
    dead_reckoned = _integrate(np.diff(q, axis=0), truth['wheel_radius_left'],
                               truth['wheel_radius_right'], truth['wheel_base'])
    true_poses = stream.trajectory.pose_at(t)
    k = np.arange(0, len(t) - WINDOW_PERIODS, WINDOW_PERIODS)
    err = np.abs(_relative(dead_reckoned[k], dead_reckoned[k + WINDOW_PERIODS])
                 - _relative(true_poses[k], true_poses[k + WINDOW_PERIODS]))
    # Quantisation: each wheel angle is off by less than one tick at either end of a window.
    tick_rad = 2 * np.pi / cfg.encoder_ticks_per_rev
    heading_tol = (2 * tick_rad * (truth['wheel_radius_left'] + truth['wheel_radius_right'])
                   / truth['wheel_base'])
    travel = np.abs(stream.trajectory.twists[:, 0]).max() * WINDOW_PERIODS * cfg.odom_period_ns * 1e-9
    translation_tol = 2 * tick_rad * max(truth['wheel_radius_left'], truth['wheel_radius_right']) \
        + travel * heading_tol
    slipping = np.array([any(ep.start_ns < t[j + WINDOW_PERIODS] and ep.end_ns > t[j]
                             for ep in stream.slip_episodes) for j in k])
    assert slipping.any() and (~slipping).sum() > 40
    clean = err[~slipping]
    assert clean[:, :2].max() < translation_tol
    assert clean[:, 2].max() < heading_tol
    # A slip episode really corrupts the odometry (when the slipping wheel turns).
    assert err[slipping, 2].max() > 20 * heading_tol


def test_without_slip_the_true_values_track_the_whole_drive():
    s = generate(30.0, SimConfig(seed=5, slip_episodes_per_minute=0.0))
    joints = s.of_type(JointEvent)
    q = np.array([e.positions_rad for e in joints])
    end = _integrate(np.diff(q, axis=0), s.truth['wheel_radius_left'], s.truth['wheel_radius_right'],
                     s.truth['wheel_base'])[-1]
    true_end = s.trajectory.in_start_frame()[-1]
    assert not s.slip_episodes
    assert np.hypot(*(end[:2] - true_end[:2])) < 2e-3          # [m] after tens of metres
    assert abs(_wrap(end[2] - true_end[2])) < 1e-3             # [rad]
    # ... while the nominal odometry has drifted far (that is what calibration is for).
    odom_end = np.array(s.of_type(OdomEvent)[-1].pose)
    assert np.hypot(*(odom_end[:2] - true_end[:2])) > 0.1


def _square_room(half_m: float = 5.0) -> np.ndarray:
    return world_mod.polyline([(-half_m, -half_m), (half_m, -half_m), (half_m, half_m),
                               (-half_m, half_m)], closed=True)


def _distance_to_square(origin, direction_rad, half_m=5.0):
    """Analytic ray length from inside an axis-aligned square."""
    d = np.stack([np.cos(direction_rad), np.sin(direction_rad)], axis=-1)
    with np.errstate(divide='ignore'):
        tx = np.where(d[:, 0] > 0, (half_m - origin[0]) / d[:, 0], (-half_m - origin[0]) / d[:, 0])
        ty = np.where(d[:, 1] > 0, (half_m - origin[1]) / d[:, 1], (-half_m - origin[1]) / d[:, 1])
    return np.minimum(tx, ty)


def test_scan_ranges_match_the_world_geometry_from_the_true_laser_pose():
    cfg = SimConfig(start_x_m=0.3, start_y_m=-0.7, start_yaw_rad=0.4, range_noise_std_m=0.0,
                    invalid_beam_fraction=0.0, stop_min_s=1.0, stop_max_s=1.0)
    s = generate(0.5, cfg, world=_square_room())
    scan = s.of_type(ScanEvent)[0].scan  # the robot stands still for the first second
    assert np.allclose(s.trajectory.poses[:, :3], cfg.start_pose)
    laser = np.array(cfg.start_pose[:2]) + np.array(
        [[math.cos(0.4), -math.sin(0.4)], [math.sin(0.4), math.cos(0.4)]]) @ [cfg.laser_x_m, cfg.laser_y_m]
    angles = scan.angle_min_rad + np.arange(scan.n_beams) * scan.angle_increment_rad
    expected = _distance_to_square(laser, 0.4 + cfg.laser_yaw_rad + angles)
    assert np.abs(scan.ranges_m - expected).max() < GEOMETRY_TOL_M
    # The beam that points at the right wall (+x) along the world x axis.
    forward_beam = np.argmin(np.abs(_wrap(0.4 + cfg.laser_yaw_rad + angles)))
    assert scan.ranges_m[forward_beam] == pytest.approx(
        (5.0 - laser[0]) / math.cos(_wrap(0.4 + cfg.laser_yaw_rad + angles[forward_beam])), abs=1e-9)


def test_scans_have_noise_dropouts_no_returns_and_laserscan_fields():
    cfg = SimConfig(range_max_m=6.0, stop_min_s=1.0, stop_max_s=1.0, start_x_m=0.0, start_y_m=0.0)
    s = generate(0.9, cfg, world=_square_room())
    noise_free = generate(0.9, cfg.replace(range_noise_std_m=0.0, invalid_beam_fraction=0.0),
                          world=_square_room())
    scans = [e.scan for e in s.of_type(ScanEvent)]
    clean = [e.scan for e in noise_free.of_type(ScanEvent)]
    r = np.concatenate([x.ranges_m for x in scans])
    r0 = np.concatenate([x.ranges_m for x in clean])
    assert np.isnan(r).any() and (r == 0.0).any()
    in_range = np.isfinite(r) & (r > 0) & np.isfinite(r0)
    residual = r[in_range] - r0[in_range]
    assert abs(residual.std() / cfg.range_noise_std_m - 1.0) < NOISE_STD_RATIO_TOL
    assert abs(residual.mean()) < 3 * cfg.range_noise_std_m / math.sqrt(residual.size)
    dropped = (np.isnan(r) | (r == 0.0) | (np.isinf(r) & np.isfinite(r0))).mean()
    assert dropped == pytest.approx(cfg.invalid_beam_fraction * 2 / 3 + cfg.invalid_beam_fraction / 3
                                    * np.isfinite(r0).mean(), abs=0.01)
    assert np.isinf(r0).any() and np.all(r0[np.isfinite(r0)] <= cfg.range_max_m)  # corners beyond 6 m
    first = scans[0]
    assert first.n_beams == 360 and first.frame_id == 'laser'
    assert first.angle_min_rad == pytest.approx(-math.pi)
    assert first.angle_increment_rad == pytest.approx(2 * math.pi / 360)
    assert first.scan_time_s == pytest.approx(0.1)
    assert first.time_increment_s * first.n_beams == pytest.approx(first.scan_time_s)
    assert (first.range_min_m, first.range_max_m) == (cfg.range_min_m, 6.0)


def test_270_degree_40_hz_scanner_fields():
    cfg = SimConfig(**LIDAR_270_40HZ)
    scans = generate(0.5, cfg).of_type(ScanEvent)
    # Sweep j starts at 3.7 ms + 25 j ms and ends 18.75 ms later: j = 0..19 end within 0.5 s.
    assert len(scans) == 20
    scan = scans[0].scan
    assert scan.n_beams == 1081
    assert scan.angle_min_rad == pytest.approx(-math.radians(135.0))
    assert scan.angle_increment_rad == pytest.approx(math.radians(0.25))
    # A spinning mirror: 1440 beam slots per 25 ms revolution, 1081 of them measured.
    assert scan.time_increment_s == pytest.approx(0.025 / 1440)
    assert scan.scan_time_s == pytest.approx(0.025)


def test_beam_i_is_cast_at_stamp_plus_i_time_increments_from_the_moving_robot(stream):
    cfg = stream.config.replace(range_noise_std_m=0.0, invalid_beam_fraction=0.0)
    s = generate(20.0, cfg)
    twists = s.trajectory.twists
    world = s.world
    checked = 0
    for event in s.of_type(ScanEvent):
        scan = event.scan
        i = np.arange(scan.n_beams)
        t = scan.stamp_ns + np.rint(i * scan.time_increment_s * 1e9).astype(np.int64)
        base = s.trajectory.pose_at(t)
        c, sn = np.cos(base[:, 2]), np.sin(base[:, 2])
        origin = np.column_stack([base[:, 0] + c * cfg.laser_x_m - sn * cfg.laser_y_m,
                                  base[:, 1] + sn * cfg.laser_x_m + c * cfg.laser_y_m])
        direction = base[:, 2] + cfg.laser_yaw_rad + scan.angle_min_rad + i * scan.angle_increment_rad
        expected = reference_raycast(world, origin, direction)
        expected[expected > cfg.range_max_m] = np.inf
        assert np.allclose(scan.ranges_m, expected, rtol=0, atol=GEOMETRY_TOL_M)
        # Fast turns: casting every beam from the stamp pose would be off by centimetres.
        step = np.searchsorted(s.trajectory.times_ns, event.stamp_ns)
        if abs(twists[min(step, len(twists) - 1), 1]) > 0.5:
            frozen = reference_raycast(world, np.repeat(origin[:1], scan.n_beams, 0),
                                       base[0, 2] + cfg.laser_yaw_rad + scan.angle_min_rad
                                       + i * scan.angle_increment_rad)
            finite = np.isfinite(frozen) & np.isfinite(expected)
            assert np.abs(frozen - expected)[finite].max() > 0.02
            checked += 1
    assert checked >= 3


def test_without_sweep_every_beam_is_measured_at_the_stamp():
    cfg = SimConfig(**LIDAR_270_40HZ, sweep_time_fraction=0.0)
    event = generate(0.3, cfg).of_type(ScanEvent)[0]
    assert event.scan.time_increment_s == 0.0 and event.available_ns == event.stamp_ns
    half = SimConfig(**LIDAR_270_40HZ, sweep_time_fraction=0.5)
    assert half.time_increment_s == pytest.approx(0.5 * SimConfig(**LIDAR_270_40HZ).time_increment_s)


def test_corner_world_is_driveable_and_full_of_corners():
    world = world_mod.corner_world()
    # Where walls meet at an angle of more than 20 degrees: a corner.
    direction = np.arctan2(world[:, 3] - world[:, 1], world[:, 2] - world[:, 0])
    joined = np.all(np.isclose(world[1:, :2], world[:-1, 2:]), axis=1)
    turns = np.abs(_wrap(np.diff(direction)))[joined]
    assert np.count_nonzero(turns > math.radians(20.0)) >= 60
    cfg = SimConfig(seed=1)
    s = generate(90.0, cfg, world=world)
    assert world_mod.clearance(world, s.trajectory.poses[:, :2]).min() > cfg.robot_radius_m
    assert np.hypot(*(s.trajectory.poses[:, :2] - cfg.start_pose[:2]).T).max() > 2.0


@pytest.mark.parametrize('seed', [0, 1, 2])
def test_driver_never_comes_closer_to_a_wall_than_the_robot_radius(seed):
    cfg = SimConfig(seed=seed)
    s = generate(90.0, cfg)
    clearance = world_mod.clearance(s.world, s.trajectory.poses[:, :2])
    assert clearance.min() > cfg.robot_radius_m
    # ... and it does get around: well away from where it started.
    assert np.hypot(*(s.trajectory.poses[:, :2] - cfg.start_pose[:2]).T).max() > 2.0


def test_driver_produces_every_kind_of_motion():
    s = generate(120.0, SimConfig(seed=4))
    step_s = s.config.physics_step_ns * 1e-9
    v, w = s.trajectory.twists.T
    # Classify by the wheel speeds (what the calibration sees): a commanded straight line is
    # equal wheel speeds, which curves a little with unequal true radii.
    t = s.truth
    left = (v - 0.5 * t['wheel_base'] * w) / t['wheel_radius_left']
    right = (v + 0.5 * t['wheel_base'] * w) / t['wheel_radius_right']
    equal = np.abs(right - left) < 1e-6
    opposite = np.abs(right + left) < 1e-6
    moving = np.abs(v) > 0.1
    seconds = {
        'stopped': np.sum((np.abs(v) < 1e-9) & (np.abs(w) < 1e-9)),
        'forward straight': np.sum((v > 0.1) & equal),
        'backward straight': np.sum((v < -0.1) & equal),
        'spin left': np.sum(opposite & (w > 0.3)),
        'spin right': np.sum(opposite & (w < -0.3)),
        'forward arc left': np.sum((v > 0.1) & (w > 0.2)),
        'forward arc right': np.sum((v > 0.1) & (w < -0.2)),
        'backward arc': np.sum((v < -0.1) & (np.abs(w) > 0.2)),
    }
    for kind, n in seconds.items():
        assert n * step_s > 1.0, f'less than 1 s of {kind}'
    # Arcs of several curvatures (held steady, not just ramps).
    steady = moving & (np.abs(w) > 0.2) & (np.abs(np.gradient(w)) < 1e-9) & (np.abs(np.gradient(v)) < 1e-9)
    curvature = np.abs(w[steady] / v[steady])
    bins = np.histogram(curvature, bins=[0.2, 0.5, 1.0, 1.6, 3.0])[0]
    assert np.sum(bins * step_s > 0.5) >= 3
    # Accelerations are bounded: the commanded twist ramps within the limits, and the true twist
    # is that command mapped through the (true vs nominal) wheel geometry.
    m = np.abs(command_to_true_twist_matrix(s.config))
    limits = m @ [s.config.linear_accel_m_s2, s.config.angular_accel_rad_s2]
    accel = np.abs(np.diff(s.trajectory.twists, axis=0)).max(axis=0) / step_s
    assert np.all(accel <= limits * (1 + 1e-9))


@pytest.mark.parametrize('changes, message', [
    ({'scan_beams': 1}, 'scan_beams'),
    ({'true_wheel_base_m': -0.3}, 'true_wheel_base_m'),
    ({'command_min_s': 4.0}, 'command_min_s'),
    ({'range_noise_std_m': float('nan')}, 'finite'),
    ({'encoder_ticks_per_rev': 100.5}, 'int'),
    ({'range_min_m': 20.0, 'range_max_m': 10.0}, 'range_min_m'),
    ({'laser_frame_id': ''}, 'laser_frame_id'),
])
def test_bad_configuration_is_rejected_with_a_clear_error(changes, message):
    with pytest.raises(ValueError, match=message):
        SimConfig(**changes)


def test_bad_arguments_are_rejected():
    with pytest.raises(ValueError, match='duration_s'):
        generate(0.0)
    with pytest.raises(ValueError, match='start_ns'):
        generate(1.0, start_ns=-5)
    with pytest.raises(ValueError, match='from a wall'):
        generate(1.0, SimConfig(start_x_m=5.9, start_y_m=0.0))
    with pytest.raises(ValueError, match='wall segments'):
        generate(1.0, world=np.zeros((3, 3)))

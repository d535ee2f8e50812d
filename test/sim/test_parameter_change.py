"""A true parameter that changes during a simulated drive (SimConfig.change_*), against
truth re-derived here: dead reckoning of the encoders (a plain loop) and beams re-cast with
the test-owned ray-caster of ``synthetic_scans``."""
from __future__ import annotations

import math
import os

from dds_domain import claim_domain_id  # noqa: E402

os.environ['ROS_DOMAIN_ID'] = str(claim_domain_id())

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import rclpy  # noqa: E402
from rclpy.context import Context  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from synthetic_scans import raycast as reference_raycast  # noqa: E402

from odom_laser_calib.sim import JointEvent, ScanEvent, SimConfig, generate, iter_events  # noqa: E402
from odom_laser_calib.sim.node import SimulatedRobotNode  # noqa: E402

#: When the steps happen [s after the start].
STEP_AT_S = 30.0
#: Relative step of the left wheel radius, and the laser yaw step [rad].
RADIUS_STEP = -0.005
YAW_STEP_RAD = math.radians(0.5)
#: Dead-reckoning window [odometry periods].
WINDOW_PERIODS = 50
#: Exact scan geometry with noise off [m].
GEOMETRY_TOL_M = 1e-9
#: Float round-off of a value computed two ways (relative).
VALUE_RTOL = 1e-12
#: The old laser yaw after a +0.5° step: far beams land this far off, at least [m].
STALE_YAW_MIN_ERROR_M = 0.02
#: With the old radius after a −0.5 % step, the heading error of some window is this many
#: times the quantisation tolerance, at least.
STALE_RADIUS_MIN_RATIO = 3.0


def _wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def _dead_reckon(increments: np.ndarray, rl: float, rr: float, b: float) -> np.ndarray:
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
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    d = b - a
    return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], _wrap(d[:, 2])])


def _window_errors(stream, radius_left_m: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Heading error of each window's dead reckoning with ``radius_left_m`` against the true
    motion, the windows' start times since the start [s], and the quantisation tolerance."""
    joints = stream.of_type(JointEvent)
    t = np.array([e.stamp_ns for e in joints])
    q = np.array([e.positions_rad for e in joints])
    truth = stream.truth
    k = np.arange(0, len(t) - WINDOW_PERIODS, WINDOW_PERIODS)
    errors = []
    for j in k:
        increments = np.diff(q[j:j + WINDOW_PERIODS + 1], axis=0)
        end = _dead_reckon(increments, radius_left_m, truth['wheel_radius_right'], truth['wheel_base'])[-1]
        true = _relative(*stream.trajectory.pose_at(t[[j, j + WINDOW_PERIODS]])[:, None, :])[0]
        errors.append(abs(_wrap(end[2] - true[2])))
    tick_rad = 2 * np.pi / stream.config.encoder_ticks_per_rev
    tol = 2 * tick_rad * (truth['wheel_radius_left'] + truth['wheel_radius_right']) / truth['wheel_base']
    return np.array(errors), (t[k] - stream.start_ns) * 1e-9, tol


@pytest.fixture(scope='module')
def radius_step():
    base = SimConfig()
    cfg = SimConfig(seed=2, slip_episodes_per_minute=0.0, scan_rate_hz=0.5, scan_beams=8,
                    change_parameter='wheel_radius_left', change_at_s=STEP_AT_S,
                    change_step=RADIUS_STEP * base.true_wheel_radius_left_m)
    return generate(2 * STEP_AT_S, cfg)


def test_a_wheel_radius_step_drives_the_physics_with_the_old_value_before_and_the_new_after(radius_step):
    old = radius_step.truth['wheel_radius_left']
    new = old * (1 + RADIUS_STEP)
    before_ns = radius_step.start_ns + int(STEP_AT_S * 1e9) - 1
    assert radius_step.truth_at(before_ns)['wheel_radius_left'] == old
    assert radius_step.truth_at(before_ns + 1)['wheel_radius_left'] == pytest.approx(new, rel=VALUE_RTOL)
    assert radius_step.truth_at(before_ns + 1)['wheel_base'] == radius_step.truth['wheel_base']
    with_old, start_s, tol = _window_errors(radius_step, old)
    with_new, _, _ = _window_errors(radius_step, new)
    before, after = start_s + WINDOW_PERIODS * radius_step.config.odom_period_ns * 1e-9 <= STEP_AT_S, \
        start_s >= STEP_AT_S
    assert before.sum() >= 25 and after.sum() >= 25
    assert with_old[before].max() < tol
    assert with_new[after].max() < tol
    # The change is real: the old radius no longer explains the motion.
    assert with_old[after].max() > STALE_RADIUS_MIN_RATIO * tol


@pytest.fixture(scope='module')
def yaw_step():
    cfg = SimConfig(seed=4, range_noise_std_m=0.0, invalid_beam_fraction=0.0, slip_episodes_per_minute=0.0,
                    change_parameter='laser_yaw', change_at_s=2.05, change_step=YAW_STEP_RAD)
    return generate(4.0, cfg)


def _recast(stream, event, yaw_rad: np.ndarray) -> np.ndarray:
    """Ranges of every beam of a sweep cast from base ⊕ (l_x, l_y, yaw) at its firing time."""
    cfg, scan = stream.config, event.scan
    i = np.arange(scan.n_beams)
    t = scan.stamp_ns + np.rint(i * scan.time_increment_s * 1e9).astype(np.int64)
    base = stream.trajectory.pose_at(t)
    c, s = np.cos(base[:, 2]), np.sin(base[:, 2])
    origin = np.column_stack([base[:, 0] + c * cfg.laser_x_m - s * cfg.laser_y_m,
                              base[:, 1] + s * cfg.laser_x_m + c * cfg.laser_y_m])
    ranges = reference_raycast(stream.world, origin, base[:, 2] + yaw_rad + scan.angle_min_rad
                               + i * scan.angle_increment_rad)
    ranges[ranges > cfg.range_max_m] = np.inf
    return ranges


def test_a_laser_yaw_step_turns_every_beam_fired_after_it(yaw_step):
    cfg = yaw_step.config
    old, new = cfg.laser_yaw_rad, cfg.laser_yaw_rad + YAW_STEP_RAD
    change_ns = yaw_step.start_ns + cfg.change_at_ns
    straddling = 0
    for event in yaw_step.of_type(ScanEvent):
        scan = event.scan
        t = scan.stamp_ns + np.rint(np.arange(scan.n_beams) * scan.time_increment_s * 1e9).astype(np.int64)
        expected = np.where(t >= change_ns, _recast(yaw_step, event, np.full(t.size, new)),
                            _recast(yaw_step, event, np.full(t.size, old)))
        assert np.allclose(scan.ranges_m, expected, rtol=0, atol=GEOMETRY_TOL_M)
        straddling += bool((t >= change_ns).any() and (t < change_ns).any())
        if t[0] >= change_ns:  # the old yaw does not explain a sweep after the change
            stale = _recast(yaw_step, event, np.full(t.size, old))
            finite = np.isfinite(stale) & np.isfinite(scan.ranges_m)
            assert np.abs(stale - scan.ranges_m)[finite].max() > STALE_YAW_MIN_ERROR_M
    assert straddling == 1
    # The stream's own laser pose: base ⊕ the pose of that time.
    t = np.array([change_ns - 1, change_ns])
    base = yaw_step.trajectory.pose_at(t)
    assert np.allclose(yaw_step.laser_pose_at(t)[:, 2] - base[:, 2], [old, new], rtol=0, atol=1e-15)


def test_a_ramp_reaches_its_value_at_the_rate_given():
    start = SimConfig().true_wheel_radius_left_m
    cfg = SimConfig(change_parameter='wheel_radius_left', change_rate_per_s=-0.01 * start / 3600.0)
    assert cfg.truth_at(1800.0)['wheel_radius_left'] == pytest.approx(start * (1 - 0.005), rel=VALUE_RTOL)
    assert cfg.truth_at(0.0) == cfg.truth() and cfg.truth()['wheel_radius_left'] == start
    assert cfg.truth_at(3600.0)['wheel_radius_left'] == pytest.approx(start * 0.99, rel=VALUE_RTOL)
    late = SimConfig(change_parameter='laser_x', change_at_s=10.0, change_step=0.02, change_rate_per_s=0.001)
    assert late.truth_at(9.999)['laser_x'] == late.laser_x_m
    assert late.truth_at(20.0)['laser_x'] == pytest.approx(late.laser_x_m + 0.02 + 0.01, rel=VALUE_RTOL)


def test_a_change_after_the_drive_leaves_the_stream_bit_for_bit_unchanged():
    plain = generate(3.0, SimConfig(seed=9))
    for name in ('wheel_base', 'laser_y'):
        later = generate(3.0, SimConfig(seed=9, change_parameter=name, change_at_s=5.0, change_step=0.01))
        assert len(later) == len(plain)
        for a, b in zip(plain, later):
            if isinstance(a, ScanEvent):
                assert a.stamp_ns == b.stamp_ns and np.array_equal(a.scan.ranges_m, b.scan.ranges_m,
                                                                   equal_nan=True)
            else:
                assert a == b
        assert np.array_equal(plain.trajectory.poses, later.trajectory.poses)


@pytest.mark.parametrize('changes, message', [
    ({'change_parameter': 'wheel_radius'}, r"change_parameter is 'wheel_radius'; expected one of"),
    ({'change_step': 0.001}, r'change_step = 0\.001 .* need a change_parameter'),
    ({'change_rate_per_s': 1e-6}, r'need a change_parameter'),
    ({'change_parameter': 'laser_yaw'}, r'needs a non-zero change_step or change_rate_per_s'),
    ({'change_parameter': 'wheel_base', 'change_step': -0.3}, r'wheel_base changes from 0\.331 to '
                                                             r'0\.03.* outside the valid range'),
    ({'change_parameter': 'laser_x', 'change_at_s': -1.0, 'change_step': 0.01}, r'change_at_s'),
    ({'change_parameter': 'laser_x', 'change_step': math.inf}, r'change_step must be finite'),
])
def test_a_wrong_change_is_refused_with_a_clear_error(changes, message):
    with pytest.raises(ValueError, match=message):
        SimConfig(**changes)


def test_a_ramp_that_leaves_the_valid_range_within_the_drive_is_refused_before_it_starts():
    cfg = SimConfig(change_parameter='wheel_radius_left', change_rate_per_s=-0.001)  # 1 mm/s
    with pytest.raises(ValueError, match=r'wheel_radius_left changes from 0\.0485 to .* at 60 s'):
        iter_events(60.0, cfg)  # at once, not when iterated
    assert sum(1 for _ in iter_events(1.0, cfg)) > 0  # within the range for a second


@pytest.fixture
def context():
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


def test_the_simulated_robot_node_takes_a_change_and_refuses_a_ramp_out_of_range(context):
    node = SimulatedRobotNode(context=context, parameter_overrides=[
        Parameter('change_parameter', value='laser_yaw'), Parameter('change_at_s', value=30),
        Parameter('change_step', value=YAW_STEP_RAD), Parameter('driver', value='navigation')])
    try:
        assert node.config.change_at_s == 30.0 and node.config.driver == 'navigation'
        assert node.config.truth_at(30.0)['laser_yaw'] == pytest.approx(SimConfig().laser_yaw_rad + YAW_STEP_RAD)
    finally:
        node.destroy_node()
    with pytest.raises(ValueError, match=r'wheel_base changes .* outside the valid range'):
        SimulatedRobotNode(context=context, parameter_overrides=[
            Parameter('change_parameter', value='wheel_base'), Parameter('change_rate_per_s', value=0.1),
            Parameter('duration_s', value=60.0)])

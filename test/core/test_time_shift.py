"""Shifting samples by a time offset, against the wheel path itself: the wheel rotations and
the robot motion over ``[s − δ, e − δ]`` from the stored sub-steps and edges equal those
integrated from the odometry, for offsets either way."""
from __future__ import annotations

import numpy as np
import pytest
from sim_samples import TRUE_PARAMS

from odom_laser_calib.core.likelihood import predict_robot_motion
from odom_laser_calib.core.samples import EdgeGrid, MotionSample, MotionSamples
from odom_laser_calib.core.time_offset import offset_jacobian, shifted

ODOMETRY_HZ = 100.0
GRID = EdgeGrid(step_s=0.005, n=81)          # ±0.2 s
#: The edges interpolate the odometry's piecewise-linear path on their 5 ms grid: with these
#: wheel accelerations (up to 18 rad/s², more than a robot's) the error is ~ 2e-4 rad [rad].
WHEEL_TOL_RAD = 5e-4
#: Robot motion from the shifted sub-steps against the odometry path's own: the same
#: interpolation, through r/b, in the heading (about 1e-4 of a radian per 5e-4 of wheel
#: rotation) [m, m, rad].
MOTION_TOL = 1.5e-4
#: ∂s/∂δ against the derivative of the smooth drive, relative to the largest of its column.
JACOBIAN_RTOL = 0.05


def _wheels(t_s: np.ndarray) -> np.ndarray:
    """Wheel angles (left, right) [rad] of a drive whose wheel speeds keep changing."""
    return np.column_stack([10.0 * t_s + 2.0 * np.sin(3.0 * t_s),
                            8.0 * t_s + 3.0 * np.cos(2.0 * t_s) - 3.0])


def _odometry(t0_s: float, t1_s: float) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(t0_s, t1_s, 1.0 / ODOMETRY_HZ)
    return t, _wheels(t)


def _path(times: np.ndarray, wheels: np.ndarray, a: float, b: float) -> np.ndarray:
    """Sub-steps of the odometry's piecewise-linear path from a to b (a < b)."""
    inside = times[(times > a) & (times < b)]
    t = np.concatenate([[a], inside, [b]])
    phi = np.column_stack([np.interp(t, times, wheels[:, 0]), np.interp(t, times, wheels[:, 1])])
    return np.column_stack([np.diff(phi, axis=0), np.diff(t)])


def _samples(intervals, times, wheels) -> MotionSamples:
    items = []
    grid_t = np.linspace(-GRID.half_width_s, GRID.half_width_s, GRID.n)
    for s, e in intervals:
        edges = []
        for end in (s, e):
            at = end + grid_t
            phi = np.column_stack([np.interp(at, times, wheels[:, 0]),
                                   np.interp(at, times, wheels[:, 1])])
            edges.append(phi - phi[GRID.centre])
        items.append(MotionSample(_path(times, wheels, s, e), np.zeros(3), None,
                                  start_ns=int(s * 1e9), edges=np.stack(edges), edge_grid=GRID))
    return MotionSamples.pack(items)


@pytest.fixture(scope='module')
def drive():
    times, wheels = _odometry(0.0, 12.0)
    rng = np.random.default_rng(1)
    starts = np.sort(rng.uniform(1.0, 10.0, 30))
    intervals = [(s, s + rng.uniform(0.2, 1.5)) for s in starts]
    return intervals, times, wheels, _samples(intervals, times, wheels)


@pytest.mark.parametrize('delta_s', [-0.2, -0.0413, 0.0, 0.003, 0.08, 0.2])
def test_shifted_samples_are_the_odometry_over_the_shifted_intervals(drive, delta_s):
    intervals, times, wheels, samples = drive
    moved = shifted(samples, delta_s)
    expected = MotionSamples.pack([
        MotionSample(_path(times, wheels, s - delta_s, e - delta_s), np.zeros(3))
        for s, e in intervals])
    assert np.allclose(moved.wheel_totals_rad, expected.wheel_totals_rad, atol=WHEEL_TOL_RAD)
    assert np.allclose(moved.duration_s, samples.duration_s, atol=1e-12)
    got = predict_robot_motion(TRUE_PARAMS, moved)
    want = predict_robot_motion(TRUE_PARAMS, expected)
    assert np.allclose(got, want, atol=MOTION_TOL)


def test_the_offset_jacobian_is_the_derivative_of_the_motion(drive):
    """Against the smooth drive itself (odometry at 10 kHz, a tiny step): the edges'
    piecewise-linear path gives the derivative up to its kinks."""
    intervals, _, _, samples = drive
    from odom_laser_calib.core.likelihood import predict_laser_motion
    dense_t, dense_w = np.linspace(0.0, 12.0, 120_001), _wheels(np.linspace(0.0, 12.0, 120_001))
    delta, h = 0.031, 1e-4

    def motion(d):
        return predict_laser_motion(TRUE_PARAMS, MotionSamples.pack([
            MotionSample(_path(dense_t, dense_w, s - d, e - d), np.zeros(3))
            for s, e in intervals]))
    smooth = (motion(delta + h) - motion(delta - h)) / (2 * h)
    got = offset_jacobian(TRUE_PARAMS, samples, delta)
    scale = np.abs(smooth).max(axis=0)
    assert np.all(np.abs(got - smooth) <= JACOBIAN_RTOL * scale), np.abs(got - smooth).max(axis=0) / scale


def test_an_offset_beyond_the_edges_is_refused(drive):
    from odom_laser_calib.errors import CalibrationError
    with pytest.raises(CalibrationError, match='beyond'):
        shifted(drive[3], 0.25)

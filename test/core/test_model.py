"""se2, the diff-drive model and the likelihood's Jacobian, against independent references."""
from __future__ import annotations

import numpy as np
from sim_samples import TRUE_PARAMS, _integrate, draw, laser_motion

from odom_laser_calib.core import se2
from odom_laser_calib.core.likelihood import jacobian, predict_laser_motion, predict_robot_motion
from odom_laser_calib.core.odometry import (
    arc_factors,
    arc_motion,
    compose_segments,
    wheel_rotations_from_motion,
)

#: Exact arcs against 64-step midpoint integration (its error is O(h²)).
ARC_VS_MIDPOINT_TOL = 1e-6
JACOBIAN_TOL = 1e-9


def test_se2_identities():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(2, 50, 3))
    assert np.allclose(se2.compose(a, se2.inverse(a))[:, :2], 0.0, atol=1e-12)
    assert np.allclose(se2.wrap_angle(se2.compose(a, se2.inverse(a))[:, 2]), 0.0, atol=1e-12)
    d = se2.between(a, b)
    back = se2.compose(a, d)
    assert np.allclose(back[:, :2], b[:, :2])
    assert np.allclose(se2.wrap_angle(back[:, 2] - b[:, 2]), 0.0, atol=1e-12)
    assert np.all((d[:, 2] >= -np.pi) & (d[:, 2] < np.pi))


def test_exact_arcs_match_fine_integration():
    d = draw(np.random.default_rng(1), 40, max_sub_steps=5, mix_within=True)
    robot = predict_robot_motion(TRUE_PARAMS, d.samples)
    for k, s in enumerate(d.samples.to_list()):
        reference = _integrate(s.wheel_steps, TRUE_PARAMS)
        assert np.allclose(robot[k], reference, atol=ARC_VS_MIDPOINT_TOL)
        expected = laser_motion(reference, TRUE_PARAMS)
        assert np.allclose(predict_laser_motion(TRUE_PARAMS, d.samples)[k], expected,
                           atol=ARC_VS_MIDPOINT_TOL)


def test_arc_factors_accurate_near_zero():
    theta = np.array([0.0, 1e-12, 1e-7, 1e-3, 0.5, 3.0])
    sinc, cosc = arc_factors(theta)
    # Series to O(θ⁵): sin θ/θ = 1 − θ²/6 + θ⁴/120, (1 − cos θ)/θ = θ/2 − θ³/24 + θ⁵/720.
    small = theta < 1e-2
    t = theta[small]
    assert np.allclose(sinc[small], 1 - t ** 2 / 6 + t ** 4 / 120, rtol=0, atol=1e-15)
    assert np.allclose(cosc[small], t / 2 - t ** 3 / 24 + t ** 5 / 720, rtol=1e-13, atol=0)
    assert np.allclose(sinc[~small], np.sin(theta[~small]) / theta[~small], rtol=1e-14)
    assert np.allclose(cosc[~small], (1 - np.cos(theta[~small])) / theta[~small], rtol=1e-14)


def test_wheel_rotations_invert_nominal_odometry_including_reverse():
    rng = np.random.default_rng(2)
    phi = rng.uniform(-3, 3, size=(200, 2))
    motion = arc_motion(phi[:, 0], phi[:, 1], radius_left_m=0.05, radius_right_m=0.05,
                        wheel_base_m=0.3)
    back = [wheel_rotations_from_motion(m, radius_m=0.05, wheel_base_m=0.3) for m in motion]
    assert np.allclose(back, phi, atol=1e-9)


def test_analytic_jacobian_matches_complex_step():
    d = draw(np.random.default_rng(3), 60, max_sub_steps=4, mix_within=True)
    p = TRUE_PARAMS * np.array([1.01, 0.99, 1.02, 0.9, 1.1, 1.3])
    analytic = jacobian(p, d.samples)
    h = 1e-30
    for j in range(6):
        pc = p.astype(complex)
        pc[j] += 1j * h
        reference = predict_laser_motion(pc, d.samples).imag / h
        assert np.allclose(analytic[:, :, j], reference, rtol=0, atol=JACOBIAN_TOL)


def test_merging_equal_ratio_steps_is_exact_and_similar_ones_nearly():
    from odom_laser_calib.core.odometry import merge_similar_steps
    kw = dict(radius_left_m=0.0485, radius_right_m=0.051, wheel_base_m=0.331)

    def motion(steps):
        return compose_segments(arc_motion(steps[:, 0], steps[:, 1], **kw),
                                np.array([0, steps.shape[0]]))[0]

    equal = np.array([[0.2, 0.3, 0.02], [0.4, 0.6, 0.02], [0.0, 0.0, 0.02], [0.1, 0.15, 0.02]])
    merged = merge_similar_steps(equal, tolerance_rad=1e-9)
    assert merge_similar_steps(equal, tolerance_rad=0.0).shape == (4, 3)
    assert merged.shape == (1, 3) and np.allclose(merged[0], equal.sum(axis=0))
    assert np.allclose(motion(merged), motion(equal), atol=1e-12)
    turn = np.array([[0.5, 0.5, 0.1], [-0.5, 0.5, 0.1], [0.5, 0.5, 0.1]])
    assert merge_similar_steps(turn, tolerance_rad=0.01).shape == (3, 3)
    rng = np.random.default_rng(4)
    wobbly = np.column_stack([np.full(40, 0.2), 0.2 * (1.3 + 0.003 * rng.standard_normal(40)),
                              np.full(40, 0.02)])
    merged = merge_similar_steps(wobbly, tolerance_rad=0.01)
    assert merged.shape[0] < 5
    assert np.allclose(motion(merged), motion(wobbly), atol=2e-4)  # 0.2 mm over 2.6 m

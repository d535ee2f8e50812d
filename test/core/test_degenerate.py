"""Degenerate data raises a specific error that names what to drive; never NaN or r < 0."""
from __future__ import annotations

import numpy as np
import pytest
from sim_samples import TRUE_PARAMS, draw

from odom_laser_calib.config import EstimatorConfig
from odom_laser_calib.core.estimator import calibrate
from odom_laser_calib.core.samples import MotionSample, MotionSamples
from odom_laser_calib.errors import (
    DegenerateDataError,
    ImplausibleResultError,
    SingleCurvatureError,
    SingularLinearStepError,
    SpinOnlyError,
    StraightOnlyError,
    TooFewSamplesError,
)


#: Scan-matching noise low enough for every 1σ to reach its PrecisionConfig target from a few
#: hundred samples [m, m, rad].
LOW_NOISE_STD = np.array([0.0005, 0.0005, 0.0005])


def _fixed_ratio_samples(ratio: float, n: int = 60) -> MotionSamples:
    """n samples whose right/left wheel rotation ratio is always ``ratio``."""
    rng = np.random.default_rng(3)
    items = []
    for _ in range(n):
        left = rng.uniform(1.0, 4.0) * rng.choice([-1, 1])
        steps = np.array([[left, left * ratio, 0.5]])
        items.append(MotionSample(steps, rng.normal(0, 0.1, 3)))
    return MotionSamples.pack(items)


def test_too_few_samples():
    d = draw(np.random.default_rng(1), 5)
    with pytest.raises(TooFewSamplesError, match='5 motion samples, at least 10'):
        calibrate(d.samples)


def test_straight_only_says_turn():
    with pytest.raises(StraightOnlyError, match='turn in place'):
        calibrate(_fixed_ratio_samples(1.0))


def test_straight_with_steering_wobble_still_says_turn():
    """Straight runs with ±3 % wheel-speed wobble span two wheel directions, but no sample
    turns: still straight-only, not an estimate with a 4 cm σ."""
    d = draw(np.random.default_rng(2), 100, kinds=('straight',))
    with pytest.raises(StraightOnlyError, match='turned more than'):
        calibrate(d.samples)


def test_spin_only_says_drive_straight():
    d = draw(np.random.default_rng(4), 100, kinds=('spin',))
    with pytest.raises(SpinOnlyError, match='drive straight'):
        calibrate(d.samples)


def test_single_curvature_says_vary_curvature():
    with pytest.raises(SingleCurvatureError, match='arcs of different curvature'):
        calibrate(_fixed_ratio_samples(0.5))


def test_wheels_never_turned():
    items = [MotionSample(np.array([[0.0, 0.0, 0.1]]), np.zeros(3)) for _ in range(20)]
    with pytest.raises(SingularLinearStepError, match='never turned'):
        calibrate(MotionSamples.pack(items))


def test_inverted_wheel_sign_is_named_not_returned_as_negative_radius():
    d = draw(np.random.default_rng(5), 200)
    s = d.samples
    flipped = MotionSamples(s.steps * np.array([-1.0, 1.0, 1.0]), s.offsets, s.laser_motion)
    with pytest.raises(ImplausibleResultError, match='left wheel rotation sign'):
        calibrate(flipped)


def test_degenerate_errors_share_a_base_class_for_callers():
    with pytest.raises(DegenerateDataError):
        calibrate(_fixed_ratio_samples(-1.0))


def test_no_nan_results_on_noise_free_data():
    d = draw(np.random.default_rng(6), 100, noise_std=np.zeros(3))
    r = calibrate(d.samples, EstimatorConfig(outlier_iterations=0))
    assert np.all(np.isfinite(r.estimate.params)) and np.all(np.isfinite(r.estimate.covariance))
    assert np.allclose(r.estimate.params, TRUE_PARAMS, atol=1e-6)


def test_weak_translation_is_reported_as_drive_straight():
    """Mostly turning in place, a few short arcs: b and ℓ_θ weak → the advice says so."""
    d = draw(np.random.default_rng(7), 60, kinds=('spin',) * 4 + ('arc',))
    r = calibrate(d.samples)
    assert not r.observability.sufficient
    assert 'wheel_base' in r.observability.weak_parameters
    assert 'drive straight' in r.observability.advice[0], r.observability.advice


def test_weak_rotation_is_reported_as_arcs_of_different_curvature():
    """Straight runs and gentle arcs only: the laser position (and the radii) weak; arcs of
    different curvature shrink all of them the most (laser x by 92 %, turns in place 86 %)."""
    d = draw(np.random.default_rng(8), 80, kinds=('straight',) * 8 + ('arc',),
             noise_std=np.array([0.004, 0.004, 0.004]))
    r = calibrate(d.samples)
    assert 'laser_x' in r.observability.weak_parameters
    assert 'arcs of different curvature' in r.observability.advice[0], r.observability.to_dict()


def test_straight_runs_and_turns_in_place_suffice():
    """The classic calibration drive (Sec. V): two wheel-speed ratios, rotation and translation."""
    d = draw(np.random.default_rng(10), 200, kinds=('straight', 'spin'), noise_std=LOW_NOISE_STD)
    r = calibrate(d.samples)
    assert r.observability.sufficient, r.observability.to_dict()
    assert np.all(np.abs(r.estimate.params - TRUE_PARAMS) < 4 * r.estimate.std)


def test_rich_data_needs_no_advice():
    d = draw(np.random.default_rng(9), 400, noise_std=LOW_NOISE_STD)
    r = calibrate(d.samples)
    assert r.observability.sufficient, r.observability.to_dict()
    assert r.observability.motion['arc_curvature_classes'] >= 3

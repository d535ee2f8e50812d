"""The matching floor in the covariance (core.systematic): a bias common to all samples moves
the estimate by A β exactly, and with it σ stops shrinking as the samples grow."""
from __future__ import annotations

import dataclasses

import numpy as np
from sim_samples import draw

from odom_laser_calib.config import EstimatorConfig
from odom_laser_calib.core.estimator import calibrate
from odom_laser_calib.core.likelihood import jacobian
from odom_laser_calib.core.noise import SampleNoise
from odom_laser_calib.core.systematic import (
    BIAS_TERMS,
    MatchingFloor,
    bias_design,
    bias_sensitivity,
    systematic_covariance,
)

#: The estimate moved by a common bias agrees with A β to this fraction of |A β| (first
#: order: the biases are 0.1 σ of a sample, their second-order effect far below) ...
SENSITIVITY_REL_TOL = 0.01
#: ... and to this many of the estimate's σ in absolute terms (for the near-zero entries).
SENSITIVITY_ABS_SIGMA = 1e-3
#: One unit of each bias term: 0.2 mm, 0.2 mm, 0.1 mrad; 0.1 % of the translation (scale,
#: turn) and of the rotation; 1 mm of x and of y per rad of rotation.
UNIT_BIAS = np.array([2e-4, 2e-4, 1e-4, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3])
#: A floor large enough to dominate σ of thousands of samples.
LARGE_FLOOR = MatchingFloor(translation_m=1e-4, rotation_rad=5e-5, translation_fraction=1e-3,
                            rotation_fraction=1e-3, translation_per_rotation_m_rad=1e-3)
#: 16 times the samples shrinks the floor's share of σ by less than this factor (it does not
#: shrink as 1/√N: A is an average over the samples) ...
MAX_FLOOR_SHRINK = 1.3
#: ... while without it σ shrinks to about a quarter (1/√16), at most this.
MAX_RANDOM_RATIO = 0.3
NO_FLOOR = EstimatorConfig(matching_floor_translation_m=0.0, matching_floor_rotation_rad=0.0,
                           matching_floor_translation_fraction=0.0,
                           matching_floor_rotation_fraction=0.0,
                           matching_floor_translation_per_rotation_m_rad=0.0)


def _biased(samples, beta):
    moved = samples.laser_motion + np.einsum('nij,j->ni', bias_design(samples.laser_motion), beta)
    return dataclasses.replace(samples, laser_motion=moved)


def test_a_common_bias_moves_the_ml_estimate_by_a_beta():
    """Given covariances (fixed weights), no trimming, the ML refinement: the weighted
    least-squares estimate of eq. 25. Each bias term alone moves it by its column of A."""
    samples = draw(np.random.default_rng(21), 400, with_covariance=True).samples
    config = dataclasses.replace(NO_FLOOR, outlier_iterations=0, refine=True)
    base = calibrate(samples, config)
    assert base.refined
    noise = SampleNoise.from_covariance(samples.laser_covariance)
    jw = noise.whiten(jacobian(base.estimate.params, samples))
    a = bias_sensitivity(jw, noise.whiten(bias_design(samples.laser_motion)))
    for q, name in enumerate(BIAS_TERMS):
        beta = np.zeros(len(BIAS_TERMS))
        beta[q] = UNIT_BIAS[q]
        moved = calibrate(_biased(samples, beta), config)
        shift = moved.estimate.params - base.estimate.params
        tol = SENSITIVITY_REL_TOL * np.abs(a @ beta) + SENSITIVITY_ABS_SIGMA * base.estimate.std
        assert np.all(np.abs(shift - a @ beta) <= tol), (name, shift, a @ beta)
    # The covariance addition is A Σ_β Aᵀ over the prior.
    added = systematic_covariance(jw, noise, samples.laser_motion, LARGE_FLOOR)
    expected = (a * LARGE_FLOOR.prior_std()) @ (a * LARGE_FLOOR.prior_std()).T
    np.testing.assert_allclose(added, expected, rtol=1e-9, atol=1e-30)


def test_the_estimator_adds_the_floor_and_sigma_stops_shrinking_with_more_samples():
    rng = np.random.default_rng(22)
    few, many = draw(rng, 300).samples, draw(rng, 16 * 300).samples
    with_floor = EstimatorConfig(
        matching_floor_translation_m=LARGE_FLOOR.translation_m,
        matching_floor_rotation_rad=LARGE_FLOOR.rotation_rad,
        matching_floor_translation_fraction=LARGE_FLOOR.translation_fraction,
        matching_floor_rotation_fraction=LARGE_FLOOR.rotation_fraction,
        matching_floor_translation_per_rotation_m_rad=LARGE_FLOOR.translation_per_rotation_m_rad)
    floor_var = {}
    for name, samples in (('few', few), ('many', many)):
        plain, floored = calibrate(samples, NO_FLOOR), calibrate(samples, with_floor)
        assert floored.matching_floor == LARGE_FLOOR
        np.testing.assert_array_equal(plain.inlier_mask, floored.inlier_mask)
        noise = SampleNoise.diagonal(np.array(plain.noise.std), len(samples))
        jw = noise.whiten(jacobian(plain.estimate.params, samples)) * \
            plain.inlier_mask[:, None, None]
        added = systematic_covariance(jw, noise, samples.laser_motion, LARGE_FLOOR)
        np.testing.assert_allclose(floored.estimate.covariance,
                                   plain.estimate.covariance + added, rtol=1e-9)
        floor_var[name] = np.diag(added)
        floor_var[name + '_plain'] = np.diag(plain.estimate.covariance)
        floor_var[name + '_total'] = np.diag(floored.estimate.covariance)
    random_ratio = np.sqrt(floor_var['many_plain'] / floor_var['few_plain'])
    assert np.all(random_ratio < MAX_RANDOM_RATIO), random_ratio
    floor_shrink = np.sqrt(floor_var['few'] / floor_var['many'])
    assert np.all(floor_shrink < MAX_FLOOR_SHRINK), floor_shrink
    # σ with the floor never falls below the floor's share, however many samples.
    assert np.all(floor_var['many_total'] >= floor_var['many'])


def test_no_floor_adds_nothing():
    samples = draw(np.random.default_rng(23), 200).samples
    noise = SampleNoise.diagonal(np.ones(3), len(samples))
    jw = noise.whiten(jacobian(np.ones(6), samples))
    assert not MatchingFloor().enabled
    assert np.all(systematic_covariance(jw, noise, samples.laser_motion, MatchingFloor()) == 0.0)

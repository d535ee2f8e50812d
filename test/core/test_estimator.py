"""The calibration solver against ground truth (Censi et al. 2013)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from sim_samples import NOISE_STD, TRUE_PARAMS, draw

from odom_laser_calib.config import EstimatorConfig
from odom_laser_calib.core.estimator import calibrate
from odom_laser_calib.core.samples import MotionSample, MotionSamples

#: A single draw's error must be within this many reported σ, for every parameter.
SIGMA_TOL = 4.0
#: Fraction of the injected wheel-slip outliers that must be rejected.
MIN_OUTLIER_RECALL = 0.8
#: Largest fraction of clean samples that may be rejected (≈ 1 − inlier_chi2_quantile).
MAX_CLEAN_REJECTED = 0.02
#: Estimated scan-matching noise relative to the truth.
NOISE_REL_TOL = 0.1
#: Collapsing mixed sub-steps into one step inflates the residual noise at least this much.
COLLAPSED_NOISE_RATIO = 1.3


def _errors_in_sigma(result) -> np.ndarray:
    return (result.estimate.params - TRUE_PARAMS) / result.estimate.std


def test_recovers_ground_truth_with_slip_outliers():
    d = draw(np.random.default_rng(11), 500, outlier_fraction=0.05)
    result = calibrate(d.samples)
    assert np.all(np.abs(_errors_in_sigma(result)) < SIGMA_TOL), _errors_in_sigma(result)
    # The σ themselves are small enough to be useful: sub-millimetre radii, ~0.1° yaw.
    assert result.estimate.std[0] < 2e-4 and result.estimate.std[5] < np.deg2rad(0.2)
    rejected = ~result.inlier_mask
    assert rejected[d.outlier].mean() >= MIN_OUTLIER_RECALL
    assert rejected[~d.outlier].mean() <= MAX_CLEAN_REJECTED
    assert result.noise.estimated
    assert np.allclose(result.noise.std, NOISE_STD, rtol=NOISE_REL_TOL)
    assert result.chi2.shape == (500,)
    assert np.median(result.chi2[d.outlier]) > 10 * np.median(result.chi2[~d.outlier])


def test_given_covariances_with_refinement_reach_truth():
    d = draw(np.random.default_rng(12), 400, outlier_fraction=0.03, with_covariance=True,
             heteroscedastic=True)
    result = calibrate(d.samples, EstimatorConfig(refine=True))
    assert result.refined and not result.noise.estimated
    assert np.all(np.abs(_errors_in_sigma(result)) < SIGMA_TOL), _errors_in_sigma(result)
    assert abs(result.noise.chi2_per_dof - 1.0) < 0.15
    closed = (result.closed_form.params - TRUE_PARAMS) / result.closed_form.std
    assert np.all(np.abs(closed) < SIGMA_TOL)


def test_without_outlier_rejection_slip_biases_the_estimate():
    """The outlier rounds are what protect the estimate: without them slip shows."""
    d = draw(np.random.default_rng(13), 500, outlier_fraction=0.08)
    robust = calibrate(d.samples)
    naive = calibrate(d.samples, EstimatorConfig(outlier_iterations=0))
    err_robust = np.abs(robust.estimate.params - TRUE_PARAMS)[:3]
    err_naive = np.abs(naive.estimate.params - TRUE_PARAMS)[:3]
    assert np.all(err_robust < SIGMA_TOL * robust.estimate.std[:3])
    assert np.max(err_naive / robust.estimate.std[:3]) > SIGMA_TOL


def test_sub_steps_are_integrated_as_exact_arcs():
    """Intervals that mix turns in place, arcs and straight runs need their sub-steps: with
    them the residuals are the scan-matching noise; collapsed to one constant-speed step the
    model error dominates the residuals."""
    rng = np.random.default_rng(14)
    d = draw(rng, 300, kinds=('straight', 'spin', 'arc'), max_sub_steps=4, mix_within=True)
    with_steps = calibrate(d.samples)
    collapsed = MotionSamples.pack(
        MotionSample(np.array([[s.wheel_steps[:, 0].sum(), s.wheel_steps[:, 1].sum(),
                                s.wheel_steps[:, 2].sum()]]), s.laser_motion)
        for s in d.samples.to_list())
    single = calibrate(collapsed)
    assert np.all(np.abs(_errors_in_sigma(with_steps)) < SIGMA_TOL)
    assert np.allclose(with_steps.noise.std, NOISE_STD, rtol=NOISE_REL_TOL)
    assert np.max(np.array(single.noise.std[:2]) / NOISE_STD[:2]) > COLLAPSED_NOISE_RATIO, \
        single.noise


# Monte Carlo: the reported σ matches the spread of the estimates, and there is no bias.
MC_DRAWS = 200
MC_SAMPLES = 150
MC_RATIO_RANGE = (0.8, 1.25)
#: Largest |mean error| in standard errors of the Monte Carlo mean.
MC_BIAS_TOL_SE = 3.5


@pytest.mark.parametrize('case', ['estimated_noise', 'given_covariance_refined'])
def test_monte_carlo_sigma_matches_spread_and_is_unbiased(case):
    rng = np.random.default_rng(2013)
    given = case == 'given_covariance_refined'
    config = EstimatorConfig(refine=given)
    estimates, sigmas = [], []
    for _ in range(MC_DRAWS):
        d = draw(rng, MC_SAMPLES, with_covariance=given, heteroscedastic=given)
        r = calibrate(d.samples, config)
        estimates.append(r.estimate.params)
        sigmas.append(r.estimate.std)
    estimates, sigmas = np.array(estimates), np.array(sigmas)
    ratio = estimates.std(axis=0, ddof=1) / sigmas.mean(axis=0)
    assert np.all((ratio > MC_RATIO_RANGE[0]) & (ratio < MC_RATIO_RANGE[1])), ratio
    standard_error = estimates.std(axis=0, ddof=1) / np.sqrt(MC_DRAWS)
    bias = (estimates.mean(axis=0) - TRUE_PARAMS) / standard_error
    assert np.all(np.abs(bias) < MC_BIAS_TOL_SE), bias


def test_refinement_does_not_move_a_converged_closed_form_much():
    d = draw(np.random.default_rng(15), 300)
    r = calibrate(d.samples, EstimatorConfig(refine=True))
    assert np.all(np.abs(r.estimate.params - r.closed_form.params) < 0.5 * r.estimate.std)


def test_result_dict_has_documented_keys_in_si_units():
    d = draw(np.random.default_rng(16), 200)
    out = calibrate(d.samples).to_dict()
    for key in ('wheel_radius_left', 'wheel_radius_right', 'wheel_base', 'laser_x', 'laser_y',
                'laser_yaw', 'covariance', 'samples', 'inliers', 'noise', 'observability'):
        assert key in out
    assert np.array(out['covariance']).shape == (6, 6)
    assert out['samples'] == 200
    assert abs(out['laser_yaw'] - TRUE_PARAMS[5]) < 0.01  # radians, not degrees


def test_config_is_frozen_and_replaceable():
    cfg = EstimatorConfig()
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.outlier_iterations = 1  # type: ignore[misc]
    assert dataclasses.replace(cfg, outlier_iterations=1).outlier_iterations == 1


def test_optimistic_scan_covariances_are_scaled_up_by_the_residuals():
    """Covariances 4× too small (σ halved): χ²/dof ≈ 4, and the reported σ still match the
    ones from the true covariances."""
    d = draw(np.random.default_rng(17), 400, with_covariance=True)
    honest = calibrate(d.samples)
    s = d.samples
    optimistic = calibrate(MotionSamples(s.steps, s.offsets, s.laser_motion,
                                         s.laser_covariance / 4.0, s.start_ns))
    assert optimistic.noise.chi2_per_dof == pytest.approx(4.0, rel=0.15)
    assert np.allclose(optimistic.estimate.std, honest.estimate.std, rtol=0.1)

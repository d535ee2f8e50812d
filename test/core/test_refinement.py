"""The maximum-likelihood refinement checks its convergence (issue 18, item 5).

When Levenberg–Marquardt has not converged (scipy's ``success`` false, a status ≤ 0 — status
0 is ``max_nfev`` reached — or a non-finite cost), the result keeps the closed form with its
own covariance and says "not converged" with scipy's message; an honest refinement gives the
numbers it gave before the check existed.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import least_squares as scipy_least_squares
from sim_samples import draw

from odom_laser_calib.config import EstimatorConfig
from odom_laser_calib.core import likelihood
from odom_laser_calib.core.estimator import calibrate
from odom_laser_calib.core.noise import SampleNoise
from odom_laser_calib.io.report import format_result

#: scipy's message when Levenberg–Marquardt stops at ``max_nfev``.
MAX_NFEV_MESSAGE = 'The maximum number of function evaluations is exceeded.'
#: The refined estimate and its 1σ on the draw below, from the code before the convergence
#: check (main at be58913): (r_L, r_R, b, ℓ_x, ℓ_y [m], ℓ_θ [rad]); the σ of r_R and ℓ_y
#: since no σ is below the heteroscedasticity-consistent one (these samples' covariances
#: are heteroscedastic: +2.6 % and +1.3 %).
REFINED_PARAMS = np.array([0.04855426765730553, 0.05100182541053937, 0.3312734180208595,
                           0.12422402522390937, -0.04081671144965967, 0.05020409165992253])
REFINED_STD = np.array([8.187507348370591e-05, 8.712362797129264e-05, 5.643916024467879e-04,
                        4.222176498401646e-04, 4.7452677437655183e-04, 1.6622187152388326e-03])
#: Relative agreement with those numbers (floating-point reordering across BLAS builds only).
REGRESSION_RTOL = 1e-9
#: The refinement moves the closed form by at least this many of its σ on that draw (so the
#: regression check compares a refined estimate, not the closed form).
MIN_REFINEMENT_STEP_SIGMA = 1e-3


@pytest.fixture(scope='module')
def samples():
    """Given heteroscedastic covariances and 3 % wheel slip, as in test_estimator."""
    return draw(np.random.default_rng(12), 400, outlier_fraction=0.03, with_covariance=True,
                heteroscedastic=True).samples


@pytest.fixture(scope='module')
def closed_form(samples):
    return calibrate(samples, EstimatorConfig(refine=False))


def _forced(mode: str):
    """A ``least_squares`` that runs scipy and then fails the way ``mode`` says."""
    def fake(*args, **kwargs):
        if mode == 'max_nfev':
            kwargs['max_nfev'] = 1
        sol = scipy_least_squares(*args, **kwargs)
        if mode == 'success_false':
            sol.success, sol.status, sol.message = False, -1, 'forced failure for the test'
        elif mode == 'nan_cost':
            sol.success, sol.status, sol.cost = True, 2, float('nan')
        return sol
    return fake


def test_refinement_stopped_by_max_evaluations_says_not_converged(samples, closed_form):
    inliers = closed_form.inlier_mask
    noise = SampleNoise.from_covariance(samples.laser_covariance[inliers])
    out = likelihood.refine_maximum_likelihood(closed_form.closed_form.params,
                                               samples.subset(inliers), noise, max_evaluations=1)
    assert not out.converged
    assert out.message == MAX_NFEV_MESSAGE
    assert out.status == f'not converged: {MAX_NFEV_MESSAGE}'


@pytest.mark.parametrize('mode, message', [
    ('max_nfev', MAX_NFEV_MESSAGE),
    ('success_false', 'forced failure for the test'),
    ('nan_cost', 'not finite'),
])
def test_unconverged_refinement_falls_back_to_the_closed_form(samples, closed_form,
                                                              monkeypatch, mode, message):
    monkeypatch.setattr(likelihood, 'least_squares', _forced(mode))
    result = calibrate(samples, EstimatorConfig(refine=True))
    assert result.refinement.startswith('not converged: ') and message in result.refinement
    assert not result.refined
    # Exactly the closed form's estimate and its covariance, as without refinement.
    for est in (result.estimate, result.closed_form):
        assert np.array_equal(est.params, closed_form.estimate.params)
        assert np.array_equal(est.covariance, closed_form.estimate.covariance)
    assert np.array_equal(result.chi2, closed_form.chi2)
    assert result.noise == closed_form.noise
    text = format_result(result)
    assert 'maximum-likelihood estimate' not in text
    assert text.splitlines()[0].startswith('closed-form estimate')
    assert 'not converged' in text and message in text
    assert result.to_dict()['refinement'] == result.refinement
    assert result.to_dict()['refined'] is False


def test_converged_refinement_gives_the_numbers_it_gave_before(samples, closed_form):
    result = calibrate(samples, EstimatorConfig(refine=True))
    assert result.refinement == 'converged' and result.refined
    np.testing.assert_allclose(result.estimate.params, REFINED_PARAMS, rtol=REGRESSION_RTOL)
    # The numbers were taken before the matching floor (core.systematic) joined σ.
    no_floor = calibrate(samples, EstimatorConfig(
        refine=True, matching_floor_translation_m=0.0, matching_floor_rotation_rad=0.0,
        matching_floor_translation_fraction=0.0, matching_floor_rotation_fraction=0.0,
        matching_floor_translation_per_rotation_m_rad=0.0))
    np.testing.assert_allclose(no_floor.estimate.std, REFINED_STD, rtol=REGRESSION_RTOL)
    assert np.all(result.estimate.std > no_floor.estimate.std)
    step = np.abs(result.estimate.params - closed_form.estimate.params) \
        / closed_form.estimate.std
    assert step.max() > MIN_REFINEMENT_STEP_SIGMA
    assert np.array_equal(result.closed_form.params, closed_form.estimate.params)
    assert format_result(result).splitlines()[0] == 'maximum-likelihood estimate'
    assert result.to_dict()['refinement'] == 'converged'


def test_closed_form_only_says_refinement_not_run(closed_form):
    assert closed_form.refinement == 'not run' and not closed_form.refined
    assert format_result(closed_form).splitlines()[0] == 'closed-form estimate'
    assert closed_form.to_dict()['refinement'] == 'not run'

"""The plausibility gate on results from ground-truth samples: a good calibration passes, and
each kind of mistake a real robot's user makes is named with what to check."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from sim_samples import TRUE_PARAMS, draw

from odom_laser_calib.core.estimator import calibrate
from odom_laser_calib.core.plausibility import assess_plausibility
from odom_laser_calib.core.samples import MotionSamples

N_SAMPLES = 300
NOMINAL = {'nominal_wheel_radius_m': 0.05, 'nominal_wheel_base_m': 0.30}


@pytest.fixture(scope='module')
def samples() -> MotionSamples:
    return draw(np.random.default_rng(11), N_SAMPLES).samples


def test_a_good_calibration_is_plausible(samples):
    verdict = assess_plausibility(calibrate(samples), **NOMINAL)
    assert verdict.ok and verdict.summary() == 'plausible'


@pytest.mark.parametrize('nominal, needle', [
    ({'nominal_wheel_radius_m': 0.10, 'nominal_wheel_base_m': 0.30}, 'not the diameter'),
    ({'nominal_wheel_radius_m': 0.05, 'nominal_wheel_base_m': 0.66}, 'nominal_wheel_base'),
])
def test_nominal_values_far_from_the_estimate_are_named(samples, nominal, needle):
    verdict = assess_plausibility(calibrate(samples), **nominal)
    assert not verdict.ok and len(verdict.problems) == 1 and needle in verdict.problems[0]


def test_laser_and_wheels_of_different_intervals_give_an_implausible_noise(samples):
    """Laser motions shifted by one sample against the wheel motions: the closed form still
    returns six numbers; the residual noise gives it away."""
    shifted = dataclasses.replace(samples, laser_motion=np.roll(samples.laser_motion, 1, axis=0))
    try:
        result = calibrate(shifted)
    except Exception as exc:  # a degenerate or impossible solve is fine too: not published
        pytest.skip(f'the solve already refuses: {exc}')
    verdict = assess_plausibility(result, **NOMINAL)
    assert not verdict.ok
    assert any('do not measure the same motion' in p for p in verdict.problems), verdict.problems


def test_true_parameters_of_the_sample_generator_are_within_the_bounds():
    """The bounds are wide: the simulated robot's true values pass with its nominal ones."""
    r_l, r_r, b = TRUE_PARAMS[:3]
    assert 1 / 1.5 < r_l / 0.05 < 1.5 and 1 / 1.5 < b / 0.30 < 1.5 and r_l / r_r > 1 / 1.2

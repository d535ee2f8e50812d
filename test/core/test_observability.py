"""The observability advice: driving advice only for parameters above the precision a user
needs (``PrecisionConfig``), a plain statement when every 1σ is below it."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from sim_samples import draw

from odom_laser_calib.config import PrecisionConfig
from odom_laser_calib.core.estimator import CalibrationResult, calibrate
from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.core.observability import (
    ADVICE,
    ObservabilityReport,
    assess_observability,
    target_std,
)
from odom_laser_calib.core.samples import MotionSamples

#: Scan-matching noise of a good laser [m, m, rad]: 400 samples of it determine every
#: parameter to about half its target or better.
LOW_NOISE_STD = np.array([0.0005, 0.0005, 0.0005])
#: The default targets as the report words them.
TARGETS_TEXT = 'radius 0.1 %, base 0.5 %, laser 5 mm and 0.2°'


@pytest.fixture(scope='module')
def precise() -> CalibrationResult:
    return calibrate(draw(np.random.default_rng(9), 400, noise_std=LOW_NOISE_STD).samples)


def _noisy_samples() -> MotionSamples:
    """2 mm / 2 mrad noise: the radii about 1.6 times their target, the rest below."""
    return draw(np.random.default_rng(9), 400).samples


@pytest.fixture(scope='module')
def radii_above_target() -> CalibrationResult:
    return calibrate(_noisy_samples())


def _ratios(result: CalibrationResult) -> dict[str, float]:
    targets = target_std(result.estimate.params, PrecisionConfig())
    return dict(zip(PARAM_NAMES, result.estimate.std / targets))


def _reassess(result: CalibrationResult, precision: PrecisionConfig) -> ObservabilityReport:
    """The report of ``radii_above_target`` against other targets."""
    return assess_observability(_noisy_samples(), result.inlier_mask, result.estimate.params,
                                result.estimate.covariance,
                                linear_condition=result.observability.linear_condition,
                                noise_std=np.asarray(result.noise.std), precision=precision)


def test_targets_are_relative_for_the_odometry_and_absolute_for_the_laser():
    params = np.array([0.05, 0.1, 0.4, 1.0, -2.0, 0.3])
    assert np.allclose(target_std(params, PrecisionConfig()),
                       [5e-5, 1e-4, 2e-3, 5e-3, 5e-3, np.deg2rad(0.2)], rtol=1e-4)


def test_a_well_determined_result_gets_no_driving_advice(precise):
    assert max(_ratios(precise).values()) < 1.0, _ratios(precise)
    report = precise.observability
    assert report.sufficient and report.advice == () and report.weak_parameters == ()
    assert report.summary() == \
        f'all parameters determined to better than the targets ({TARGETS_TEXT})'
    assert dataclasses.replace(report, recorded=True).summary() == report.summary()


def test_a_poorly_determined_result_names_the_parameters_above_target(radii_above_target):
    ratios = _ratios(radii_above_target)
    above = tuple(n for n in PARAM_NAMES if ratios[n] > 1.0)
    assert above == ('wheel_radius_left', 'wheel_radius_right'), ratios
    report = radii_above_target.observability
    assert report.weak_parameters == above
    # The radii's scale shows in translation: straight runs, not turns in place.
    assert ADVICE['translation'] in report.advice and ADVICE['rotation'] not in report.advice
    assert report.summary() == (f'to improve wheel radius left, wheel radius right (1σ targets: '
                                f'{TARGETS_TEXT}): ' + '; '.join(report.advice))


def test_the_targets_decide_what_is_weak(radii_above_target):
    loose = _reassess(radii_above_target, PrecisionConfig(wheel_radius_std_fraction=0.002))
    assert loose.sufficient, loose.to_dict()
    assert loose.summary().startswith('all parameters determined to better than the targets '
                                      '(radius 0.2 %,')
    laser_std_m = radii_above_target.estimate.std[3:5]
    tight = _reassess(radii_above_target, PrecisionConfig(
        wheel_radius_std_fraction=0.002, laser_position_std_m=0.5 * float(laser_std_m.min())))
    assert tight.weak_parameters == ('laser_x', 'laser_y'), tight.to_dict()
    assert tight.summary().startswith('to improve laser x, laser y (1σ targets: radius 0.2 %, '
                                      'base 0.5 %, laser ')


def test_appended_advice_keeps_its_place_and_the_recording_wording(precise):
    """What core.time_offset appends (a weak 'time_offset' and its advice) is said too."""
    report = dataclasses.replace(precise.observability, weak_parameters=('time_offset',),
                                 advice=('drive starts and stops',))
    assert not report.sufficient
    assert report.summary() == 'to improve time offset: drive starts and stops'
    assert dataclasses.replace(report, recorded=True).summary() == \
        'to improve time offset, in the next recording: drive starts and stops'


def test_a_recording_is_told_what_to_record_next_time(radii_above_target):
    live = radii_above_target.observability
    recorded = radii_above_target.recorded().observability
    assert recorded.recorded and not live.recorded
    assert recorded.advice == live.advice and recorded.weak_parameters == live.weak_parameters
    assert recorded.summary() == (f'to improve wheel radius left, wheel radius right (1σ '
                                  f'targets: {TARGETS_TEXT}), in the next recording: '
                                  + '; '.join(live.advice))

"""When to stop (every 1σ below its target) and the upside-down laser, on saved and simulated
samples with their ground truth."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from repo import ROOT

from odom_laser_calib.config import ConvergenceConfig
from odom_laser_calib.core.convergence import assess_convergence, target_std
from odom_laser_calib.core.estimator import calibrate
from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.core.mounting import rotation_signs, upside_down_advice
from odom_laser_calib.core.samples import MotionSamples
from odom_laser_calib.errors import ImplausibleResultError
from odom_laser_calib.io.samples_file import read_samples

#: Round values near the demo samples' true ones (48.5 / 51 mm, 331 mm) [m].
NOMINAL_RADIUS_M, NOMINAL_BASE_M = 0.05, 0.30


@pytest.fixture(scope='module')
def demo():
    packed, _ = read_samples(ROOT / 'data' / 'demo_samples.jsonl')
    return packed, calibrate(packed)


def _mirrored(samples: MotionSamples) -> MotionSamples:
    """What an upside-down laser measures: the mirror image (x, −y, −θ) of every motion."""
    return dataclasses.replace(samples, laser_motion=samples.laser_motion * [1.0, -1.0, -1.0])


def _targets(result, factors: dict[str, float]) -> ConvergenceConfig:
    """Targets at the result's own σ times a factor per group (the larger σ of the group)."""
    std = dict(zip(PARAM_NAMES, result.estimate.std))
    return ConvergenceConfig(
        min_samples=0, wheel_radius_std_m=factors['radius'] * max(std['wheel_radius_left'],
                                                   std['wheel_radius_right']),
        wheel_base_std_m=factors['base'] * std['wheel_base'],
        laser_position_std_m=factors['position'] * max(std['laser_x'], std['laser_y']),
        laser_yaw_std_rad=factors['yaw'] * std['laser_yaw'])


def test_converged_exactly_when_every_sigma_is_below_its_target(demo):
    _, result = demo
    loose = _targets(result, {'radius': 1.01, 'base': 1.01, 'position': 1.01, 'yaw': 1.01})
    c = assess_convergence(result, loose)
    assert c.converged and c.remaining == () and c.more_samples == 0
    assert c.summary().startswith('call ~/save')
    assert np.allclose([c.ratios[n] for n in PARAM_NAMES],
                       result.estimate.std / target_std(loose))

    yaw_short = _targets(result, {'radius': 1.01, 'base': 1.01, 'position': 1.01, 'yaw': 0.5})
    c = assess_convergence(result, yaw_short)
    assert not c.converged and c.remaining == ('laser_yaw',)
    assert c.advice, 'says what to drive for the remaining parameter'
    # σ ∝ 1/√N: halving σ takes three times the samples again.
    assert c.more_samples == pytest.approx(3 * result.n_inliers, rel=0.01)
    assert 'laser_yaw' in c.summary() and 'to reach it' in c.summary()


def test_defaults_are_reached_by_the_demo_drive_but_not_by_a_tenth_of_it(demo):
    packed, result = demo
    assert assess_convergence(result).converged, result.estimate.std
    short = calibrate(packed.subset(np.arange(40)))
    c = assess_convergence(short)
    assert not c.converged and c.more_samples > 0
    loose = dataclasses.replace(_targets(short, {'radius': 2, 'base': 2, 'position': 2,
                                                 'yaw': 2}), min_samples=100)
    c = assess_convergence(short, loose)
    assert c.remaining == () and not c.converged, 'too few samples'
    assert c.more_samples == 100 - short.n_inliers and 'convergence.min_samples' in c.summary()


def test_an_upside_down_laser_turns_against_the_wheels(demo):
    packed, _ = demo
    upright = rotation_signs(packed, wheel_radius_m=NOMINAL_RADIUS_M,
                             wheel_base_m=NOMINAL_BASE_M)
    mirrored = rotation_signs(_mirrored(packed), wheel_radius_m=NOMINAL_RADIUS_M,
                              wheel_base_m=NOMINAL_BASE_M)
    assert upright.decided and not upright.laser_opposite and upright.opposite == 0
    assert mirrored.laser_opposite and mirrored.turning == upright.turning
    first = rotation_signs(_mirrored(packed.subset(np.arange(30))),
                           wheel_radius_m=NOMINAL_RADIUS_M, wheel_base_m=NOMINAL_BASE_M)
    assert first.laser_opposite, 'the first 30 samples suffice'
    assert 'set scan.upside_down true' in upside_down_advice(mirrored, upside_down=False,
                                                             source='odom')
    assert 'set scan.upside_down false' in upside_down_advice(mirrored, upside_down=True,
                                                              source='odom')
    assert 'wheel joints' in upside_down_advice(mirrored, upside_down=False,
                                                source='joint_states')
    assert upside_down_advice(upright, upside_down=False, source='odom') == ''


def test_the_estimator_names_the_upside_down_laser_for_two_negative_radii(demo):
    packed, _ = demo
    with pytest.raises(ImplausibleResultError, match='upside down.*scan.upside_down true'):
        calibrate(_mirrored(packed))

"""The plausibility gate on samples from the node's pipeline: it passes honest but noisy data
(stamps that jitter, odometry that lags) and refuses every kind of input whose laser and wheel
motions are not the same motion, each with its cause. Every case starts from one simulated
drive through the pipeline; the wrong ones are made from it as a user's mistake makes them."""
from __future__ import annotations

import numpy as np
import pytest
from sim_feed import z_scores
from wrong_inputs import WRONG_CASES, pipeline_samples, scan_stamps_moved

from odom_laser_calib.config import EstimatorConfig, TimeOffsetConfig
from odom_laser_calib.core.plausibility import assess_plausibility
from odom_laser_calib.core.samples import MotionSamples
from odom_laser_calib.core.time_offset import calibrate_with_time_offset
from odom_laser_calib.errors import ImplausibleResultError
from odom_laser_calib.sim import SimConfig, generate

DRIVE_S = 240.0
CONFIG = SimConfig(seed=3, scan_beams=180)
NOMINAL = {'nominal_wheel_radius_m': CONFIG.nominal_wheel_radius_m,
           'nominal_wheel_base_m': CONFIG.nominal_wheel_base_m}
#: Honest noisy data: every parameter within this many σ of the truth.
SIGMA_TOL = 3.0
#: Scan stamps jitter by up to ± this (uniform), as a driver stamping on receipt does [s].
JITTER_S = 0.015
#: A laser clock this far ahead of the odometry's (beyond time_offset.max) [s].
OTHER_CLOCK_S = 0.5
#: ... shown on this much of the drive (its ~180 samples show the offset at the range's end) [s].
OTHER_CLOCK_DRIVE_S = 120.0


@pytest.fixture(scope='module')
def stream():
    return generate(DRIVE_S, CONFIG)


@pytest.fixture(scope='module')
def samples(stream) -> MotionSamples:
    return pipeline_samples(stream)


def _solve(samples: MotionSamples):
    return calibrate_with_time_offset(samples, EstimatorConfig(), TimeOffsetConfig())


def test_honest_samples_pass(samples, stream):
    result = _solve(samples)
    assert assess_plausibility(result, **NOMINAL).ok
    assert np.all(np.abs(z_scores(result, stream)) < SIGMA_TOL)


def test_stamps_that_jitter_are_noisy_but_pass(stream):
    """Receive-time stamps: ±15 ms of jitter on every scan raise the noise several times,
    mostly with speed; the result is honest and passes."""
    rng = np.random.default_rng(5)
    jittered = pipeline_samples(scan_stamps_moved(
        stream, lambda _: int(rng.uniform(-JITTER_S, JITTER_S) * 1e9)))
    result = _solve(jittered)
    verdict = assess_plausibility(result, **NOMINAL)
    assert verdict.ok, verdict.summary()
    assert np.all(np.abs(z_scores(result, stream)) < SIGMA_TOL)
    fit = result.fit
    assert max(fit.speed_share_translation, fit.turn_share_rotation) > 0.5


@pytest.mark.parametrize('case', list(WRONG_CASES))
def test_wrong_inputs_are_refused_with_their_cause(samples, case):
    make, needle = WRONG_CASES[case]
    wrong, nominal = make(samples, NOMINAL)
    try:
        verdict = assess_plausibility(_solve(wrong), **nominal)
    except ImplausibleResultError as exc:
        assert needle in str(exc)
        return
    assert not verdict.ok and needle in verdict.summary(), verdict.summary()


def _first(stream, duration_s: float):
    """The events of the first ``duration_s`` of the drive."""
    end_ns = stream.start_ns + int(duration_s * 1e9)
    return (ev for ev in stream if ev.stamp_ns < end_ns)


def test_scans_on_another_clock_are_refused(stream):
    """On the first OTHER_CLOCK_DRIVE_S of the drive: with its scan stamps moved, the
    pipeline takes about 4x as long as on the honest drive (11 s of the whole drive's)."""
    moved = scan_stamps_moved(_first(stream, OTHER_CLOCK_DRIVE_S),
                              lambda _: int(OTHER_CLOCK_S * 1e9))
    wrong = pipeline_samples(moved)
    verdict = assess_plausibility(_solve(wrong), **NOMINAL)
    assert not verdict.ok and 'end of its search range' in verdict.summary()

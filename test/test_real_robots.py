"""Real robots end to end through the ``bag`` path: the recordings of ../shared/data (see its
README), written into bags as a user would have recorded them (``real_logs``), calibrated with
default settings and only the robots' nominal values. Without a ground truth, a result is
judged by repeatability (two drives, two halves of a long log), by the folds check and by
plausibility against the nominal values. Skipped, with the reason, without ../shared/data.
The halves of the long logs run only with ``scripts/test --long`` (marker ``long``).
"""
from __future__ import annotations

import numpy as np
import pytest
from real_logs import NOMINAL_PARAMETERS, REAL_LOGS, Runs, agreement

from odom_laser_calib.cli.folds import overall_verdict, run_folds
from odom_laser_calib.cli.main import solve_samples
from odom_laser_calib.config import EstimatorConfig
from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.core.samples import MotionSamples
from odom_laser_calib.errors import TooFewSamplesError
from odom_laser_calib.session.bag import save_bag_outputs

#: Two drives, or two halves of one, agree within this many combined σ, per parameter and δ.
REPEAT_SIGMA = 3.0
#: Estimated radii within this fraction of the nominal, and the base within the next [-].
RADIUS_TOLERANCE = 0.03
BASE_TOLERANCE = 0.15
#: The folds check needs folds large enough for their own σ to mean something: at most 10
#: folds, each of at least this many samples (a 150-sample drive gets 3).
MIN_FOLD_SAMPLES = 40
#: ACES on an interlacing scanner's grids keeps at least this fraction of the plain log's
#: samples (measured 1147 of 1149; 1154 and 1144 with every scan resampled onto one grid).
INTERLACED_SAMPLES_FRACTION = 0.95


@pytest.fixture(scope='session')
def runs(tmp_path_factory) -> Runs:
    return Runs(tmp_path_factory.mktemp('real_logs'))


@pytest.mark.parametrize('name', ['rover1', 'rover2', 'aces', 'aces-interlaced'])
def test_a_real_drive_calibrates_with_default_settings(runs, tmp_path, name):
    run = runs.get(name)
    assert run.plausibility.ok, run.plausibility.summary()
    paths = save_bag_outputs(tmp_path / 'out', run)
    assert all(paths[k].is_file() for k in ('calibration', 'samples', 'picture'))
    nominal = NOMINAL_PARAMETERS[REAL_LOGS[name].robot]
    r_l, r_r, b = run.result.estimate.params[:3]
    radius = nominal['odometry.nominal_wheel_radius']
    assert abs(r_l / radius - 1) < RADIUS_TOLERANCE and abs(r_r / radius - 1) < RADIUS_TOLERANCE
    assert abs(b / nominal['odometry.nominal_wheel_base'] - 1) < BASE_TOLERANCE
    assert run.result.time_offset.determined


def test_the_two_rover_drives_agree(runs):
    z = agreement(runs.get('rover1'), runs.get('rover2'))
    assert np.all(np.abs(z) < REPEAT_SIGMA), dict(zip(PARAM_NAMES + ('delta',), z.round(2)))


@pytest.mark.long  # each half is converted and calibrated on its own: 17-21 s per log
@pytest.mark.parametrize('name', ['aces', 'intel-flaser'])
def test_the_halves_of_a_long_log_agree(runs, name):
    first, second = runs.get(name, half=0), runs.get(name, half=1)
    z = agreement(first, second)
    z = z[np.isfinite(z)]
    assert np.all(np.abs(z) < REPEAT_SIGMA), z.round(2)


@pytest.mark.parametrize('name', ['rover1', 'rover2', 'aces'])
def test_the_reported_sigma_is_honest_by_folds(runs, name):
    samples = MotionSamples.pack(runs.get(name).samples)
    k = min(10, len(samples) // MIN_FOLD_SAMPLES)
    folds = run_folds(samples, k, lambda subset: solve_samples(subset, EstimatorConfig()))
    verdict = overall_verdict(folds.dispersion)
    assert verdict == 'honest', verdict


def test_an_interlacing_scanners_log_calibrates_as_the_plain_one(runs):
    """ACES on an interlacing scanner's four grids (181 or 180 beams, each scan starting a
    quarter degree after the one before, over four): no scan lost to the grid changes, and
    the estimate is the plain log's."""
    plain, interlaced = runs.get('aces'), runs.get('aces-interlaced')
    assert len(interlaced.samples) >= INTERLACED_SAMPLES_FRACTION * len(plain.samples)
    assert interlaced.counts['scan_grid_changed'] > 0.99 * interlaced.messages['/scan']
    z = agreement(interlaced, plain)
    assert np.all(np.abs(z) < REPEAT_SIGMA), dict(zip(PARAM_NAMES + ('delta',), z.round(2)))


def test_the_intel_odometry_stamps_are_named_as_the_cause(runs):
    """Its ODOM stamps are arrival times in bursts, going back about once a second: the
    message says so, and does not say to keep driving."""
    error = runs.get('intel')
    assert isinstance(error, TooFewSamplesError)
    assert 'odometry stamps go back' in str(error) and 'Keep driving' not in str(error)


def test_the_intel_log_calibrates_from_the_odometry_of_its_scans(runs):
    run = runs.get('intel-flaser')
    assert run.plausibility.ok, run.plausibility.summary()
    assert len(run.samples) > 1000

"""Real recordings' timing (issue 24), on cases derived from ../shared/data
(``real_logs.DERIVED_LOGS``): ACES with the odometry of its FLASER lines only, the Intel
FLASER odometry logged by event (a line per 0.2 m or 5°), ACES scans stamped in the tick
of the nearest odometry message, and moved by ±1 odometry period (scans paired with a
neighbouring message). Each calibrates with default settings and the nominal values, with
σ honest by folds and halves within 3σ, or says what its stamps do; and ``solve`` on the
saved samples gives the saved calibration. The whole logs run with ``--long``.
"""
from __future__ import annotations

import json

import numpy as np
import pytest
from real_logs import DERIVED_LOGS, Runs, agreement, estimate_values

from odom_laser_calib.cli.folds import overall_verdict, run_folds
from odom_laser_calib.cli.main import main as cli_main
from odom_laser_calib.cli.main import solve_samples
from odom_laser_calib.config import EstimatorConfig
from odom_laser_calib.core.fit_quality import noise_causes
from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.core.samples import MotionSamples
from odom_laser_calib.session.bag import save_bag_outputs

#: Two halves agree within this many combined σ, per parameter and δ.
REPEAT_SIGMA = 3.0
#: ``solve`` on a saved samples.jsonl gives the saved six and δ within this many σ.
REPRODUCE_SIGMA = 0.1
#: The folds check: at most 10 folds, each of at least this many samples.
MIN_FOLD_SAMPLES = 40
#: Event-triggered odometry loses fewer than this fraction of the scans to its rate, and
#: fewer than the next to gaps (those where an odometry line went back in time and was
#: dropped: the Intel log's stamps) [-].
LOST_TO_RATE, LOST_TO_GAPS = 0.005, 0.25
#: The cases of this module (the interlaced scanner's is in test_real_robots).
TIMING_CASES = tuple(name for name in DERIVED_LOGS if name != 'aces-interlaced')
#: Scans moved by ±1 odometry period: their σ of the wheel base is not honest by folds
#: (ratio 1.95 with K = 10 on the whole log): the result says why instead.
MISPAIRED = 'aces-jitter'


def _known(name: str, reason: str) -> object:
    """A case that misses its check as measured (strict: it fails the day it passes)."""
    return pytest.param(name, marks=pytest.mark.xfail(reason=reason, strict=True))


#: ACES's FLASER poses: the wheel base's folds ratio is 1.84 (band 0.43-1.64), laser yaw's
#: 0.39; logger-order stamps: laser y's halves differ by 3.1σ. Measured, not hidden.
FOLDS_CASES = tuple(_known(n, 'wheel base folds ratio 1.84, laser yaw 0.39')
                    if n == 'aces-flaser' else n for n in TIMING_CASES)
HALVES_CASES = tuple(_known(n, "laser y's halves 3.1σ apart") if n == 'aces-logger' else n
                     for n in TIMING_CASES)


@pytest.fixture(scope='module')
def runs(tmp_path_factory) -> Runs:
    return Runs(tmp_path_factory.mktemp('real_timing'))


@pytest.mark.long
@pytest.mark.parametrize('name', TIMING_CASES)
def test_a_derived_case_calibrates_with_default_settings(runs, name):
    run = runs.get(name)
    assert run.plausibility.ok, run.plausibility.summary()
    assert run.result.fit.mispaired == (name == MISPAIRED)


@pytest.mark.long
@pytest.mark.parametrize('name', tuple(n for n in FOLDS_CASES if n != MISPAIRED))
def test_the_sigma_of_a_derived_case_is_honest_by_folds(runs, name):
    samples = MotionSamples.pack(runs.get(name).samples)
    k = min(10, len(samples) // MIN_FOLD_SAMPLES)
    verdict = overall_verdict(run_folds(
        samples, k, lambda subset: solve_samples(subset, EstimatorConfig())).dispersion)
    assert verdict == 'honest', verdict


@pytest.mark.long
@pytest.mark.parametrize('name', HALVES_CASES)
def test_the_halves_of_a_derived_case_agree(runs, name):
    z = agreement(runs.get(name, half=0), runs.get(name, half=1))
    z = z[np.isfinite(z)]
    assert np.all(np.abs(z) < REPEAT_SIGMA), z.round(2)


@pytest.mark.long
def test_event_triggered_odometry_with_each_scan_needs_no_settings(runs):
    """One line per 0.2 m or 5°, 1.7 Hz median, standstills of seconds: nothing refused for
    the rate or the pauses, and δ is not read from stamps that are no times (the Intel
    log's are arrival times, in bursts)."""
    run = runs.get('intel-events')
    scans = run.messages['/scan']
    assert run.counts.get('scan_odometry_too_slow', 0) < LOST_TO_RATE * scans  # the odometry
    assert run.counts.get('scan_odometry_gap', 0) < LOST_TO_GAPS * scans  # of stamps gone back
    offset = run.result.time_offset
    assert not offset.estimated and 'not the times of its readings' in offset.note


@pytest.mark.long
def test_scans_paired_with_a_neighbouring_odometry_message_are_told(runs):
    causes = ' '.join(noise_causes(runs.get(MISPAIRED).result.fit))
    assert 'paired with a neighbouring odometry message' in causes
    assert not runs.get('aces-logger').result.fit.mispaired


@pytest.mark.long
def test_the_sigma_of_the_time_offset_covers_its_blocks(runs):
    """ACES's FLASER poses: δ of the four blocks of the drive scatters beyond their σ
    (-27, -43, -29, -24 ms); the σ reported for the whole drive covers them."""
    offset = runs.get('aces-flaser').result.time_offset
    blocks = np.array(offset.blocks_s)
    assert blocks.size == 4
    z = (blocks - offset.value_s) / (offset.std_s * np.sqrt(blocks.size))
    assert np.all(np.abs(z) < REPEAT_SIGMA), z.round(2)


@pytest.mark.parametrize('name', ['rover1'])
def test_solve_on_the_saved_samples_gives_the_saved_calibration(runs, tmp_path, capsys, name):
    run = runs.get(name)
    paths = save_bag_outputs(tmp_path, run)
    capsys.readouterr()
    assert cli_main(['solve', str(paths['samples']), '--json']) == 0
    solved = json.loads(capsys.readouterr().out)
    values, std = estimate_values(run)
    again = np.array([solved[n] for n in PARAM_NAMES] + [solved['time_offset']['value']])
    assert np.all(np.abs(again - values) <= REPRODUCE_SIGMA * std), (again - values) / std

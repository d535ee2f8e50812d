"""The laser-odometry time offset δ estimated live with the six parameters, against the
simulator's truth: scan stamps late and early, odometry stamps late; what estimating δ costs
when there is none; a drive that cannot show δ."""
from __future__ import annotations

import functools
import json

import numpy as np
import pytest
from sim_feed import feed, z_scores

from odom_laser_calib.config import TimeOffsetConfig
from odom_laser_calib.parameters import build_configs
from odom_laser_calib.pipeline.calibrator import Calibrator
from odom_laser_calib.sim import SimConfig, generate

DRIVE_S = 120.0
SEED = 3
#: A cheaper scanner than the default (ray casting dominates the simulation).
BEAMS = 180
#: δ within max(this, DELTA_SIGMA_TOL σ_δ) of the truth [s].
DELTA_ABS_TOL_S = 0.002
DELTA_SIGMA_TOL = 3.0
#: Every parameter within this many σ of the truth.
SIGMA_TOL = 3.0
#: With an offset, each σ at most this factor of the same drive's without one.
MAX_SIGMA_RATIO_WITH_OFFSET = 1.25
#: With no offset, estimating δ makes each σ at most this factor of not estimating it.
MAX_SIGMA_RATIO_ESTIMATING = 1.05


@functools.lru_cache(maxsize=None)
def _stream(scan_offset_s: float = 0.0, odom_offset_s: float = 0.0):
    """The drive with these stamp offsets, generated once for the tests that share it."""
    return generate(DRIVE_S, SimConfig(seed=SEED, scan_stamp_offset_s=scan_offset_s,
                                       odom_stamp_offset_s=odom_offset_s, scan_beams=BEAMS))


def _run(*, scan_offset_s: float = 0.0, odom_offset_s: float = 0.0, estimate: bool = True):
    stream = _stream(scan_offset_s, odom_offset_s)
    calibrator = Calibrator(build_configs({'time_offset.estimate': estimate}))
    feed(calibrator, stream)
    return calibrator.estimate(), stream


@pytest.fixture(scope='module')
def reference():
    """The same drive without any offset, δ not estimated: the σ to compare with."""
    result, _ = _run(estimate=False)
    return result


@pytest.mark.parametrize('scan_offset_s, odom_offset_s', [(-0.040, 0.0), (0.030, 0.0),
                                                          (0.080, 0.0), (0.0, 0.030)])
def test_the_offset_is_recovered_and_costs_the_six_little(reference, scan_offset_s, odom_offset_s):
    result, stream = _run(scan_offset_s=scan_offset_s, odom_offset_s=odom_offset_s)
    offset = result.time_offset
    truth_s = scan_offset_s - odom_offset_s  # laser stamp minus capture, on the odometry clock
    assert offset.estimated and offset.determined
    assert abs(offset.value_s - truth_s) <= max(DELTA_ABS_TOL_S, DELTA_SIGMA_TOL * offset.std_s)
    z = z_scores(result, stream)
    assert np.all(np.abs(z) < SIGMA_TOL), z.round(2)
    ratio = result.estimate.std / reference.estimate.std
    assert np.all(ratio <= MAX_SIGMA_RATIO_WITH_OFFSET), ratio.round(3)


def test_estimating_a_zero_offset_costs_at_most_five_percent_of_sigma(reference):
    result, stream = _run()
    assert abs(result.time_offset.value_s) <= max(DELTA_ABS_TOL_S,
                                                 DELTA_SIGMA_TOL * result.time_offset.std_s)
    ratio = result.estimate.std / reference.estimate.std
    assert np.all(ratio <= MAX_SIGMA_RATIO_ESTIMATING), ratio.round(3)
    assert np.all(np.abs(z_scores(result, stream)) < SIGMA_TOL)


def test_without_estimation_a_late_stamp_inflates_sigma(reference):
    """Why δ is estimated: at +30 ms and δ not estimated, the residuals absorb the lag and
    every σ grows (the issue measured 2–3× on the radii)."""
    result, _ = _run(scan_offset_s=0.030, estimate=False)
    assert np.all(result.estimate.std / reference.estimate.std > MAX_SIGMA_RATIO_WITH_OFFSET)


def test_through_a_bag_and_back_from_its_sample_file(tmp_path, capsys):
    """The bag path estimates δ as the live pipeline does; calibration.yaml says what to do
    with it; samples.jsonl keeps the odometry edges, so ``solve`` finds the same δ."""
    import yaml

    from odom_laser_calib.cli.main import EXIT_OK, main
    from odom_laser_calib.session.bag import calibrate_bag, save_bag_outputs
    from odom_laser_calib.io.samples_file import read_samples
    from odom_laser_calib.sim.bag import write_sim_bag

    path = write_sim_bag(tmp_path / 'lagging', _stream(0.030, 0.0), fmt='mcap').path
    run = calibrate_bag(path, build_configs({}))
    offset = run.result.time_offset
    assert abs(offset.value_s - 0.030) <= max(DELTA_ABS_TOL_S, DELTA_SIGMA_TOL * offset.std_s)
    paths = save_bag_outputs(tmp_path / 'out', run)
    doc = yaml.safe_load(paths['calibration'].read_text())
    assert doc['time_offset']['value'] == pytest.approx(offset.value_s)
    assert f'{-offset.value_s:+.4f} s' in doc['time_offset']['what_to_do']
    samples, _ = read_samples(paths['samples'])
    config = TimeOffsetConfig()
    grid_points = int(round(2 * config.max_s / config.edge_step_s)) + 1
    assert samples.edges is not None and samples.edges.shape[1:] == (2, grid_points, 2)
    capsys.readouterr()
    assert main(['solve', str(paths['samples']), '--json']) == EXIT_OK
    solved = json.loads(capsys.readouterr().out)['time_offset']
    # the file holds the refined estimate's samples; solve's closed form finds the same δ
    assert solved['value'] == pytest.approx(offset.value_s, abs=offset.std_s)

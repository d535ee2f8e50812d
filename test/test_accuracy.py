"""Long simulated drives, end to end, against the simulator's ground truth (issue 9).

Each drive runs for 20 simulated minutes through the node's pipeline (a Calibrator fed in
order, as ``odom-laser-calib bag`` does). Two things are checked:

- the front end is unbiased: the mean error of the scan-matched laser motion of the samples
  against the true laser motion of the same interval (the simulator's trajectory at the
  samples' start and end stamps), per axis, relative to the mean distance travelled per
  interval; intervals within a sweep of a wheel-slip episode are left out (their deskew uses
  the slipping odometry, which is the estimator's outlier rejection's business);
- the calibration is right: each of the six parameters within SIGMA_TOL reported σ of the
  truth.

The matrix (about 40 s each on an idle machine, the simulation taking most of it) runs only
with ``scripts/test --long`` (marker ``long``): a 270° 1081-beam scanner with its sweep in the
default room and at 20 Hz as in issue 9, 270° without sweep among corners, a 360° scanner
without sweep among corners and with its sweep in the default room.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from sim_feed import feed

from odom_laser_calib.core import se2
from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.parameters import build_configs
from odom_laser_calib.pipeline.calibrator import Calibrator
from odom_laser_calib.sim import world as world_mod
from odom_laser_calib.sim.config import LIDAR_270_40HZ, SimConfig
from odom_laser_calib.sim.stream import iter_chunks, join_trajectories, laser_poses

DRIVE_S = 20 * 60.0
#: Every parameter within this many reported σ of the truth.
SIGMA_TOL = 3.0
#: Mean scan-matching error along the laser's x and y per interval, as a fraction of the
#: mean distance travelled per interval (issue 9: 0.02 %, about 0.028 mm here; the standard
#: error of the mean of ~1900 intervals is about 0.02 mm, so this is close to what 20 minutes
#: can resolve; before the fixes the error along x was +0.17 mm, 0.13 %).
MAX_MEAN_ERROR_FRACTION = 2.0e-4

SCANNER_270 = dict(LIDAR_270_40HZ)
DRIVES = {
    '270-sweep-default-room': (dict(SCANNER_270, scan_rate_hz=10.0), 'default'),
    '360-no-sweep-corner-room': (dict(sweep_time_fraction=0.0), 'corner'),
    '270-20Hz-sweep-default-room': (dict(SCANNER_270, scan_rate_hz=20.0), 'default'),
    '270-no-sweep-corner-room': (dict(SCANNER_270, scan_rate_hz=10.0, sweep_time_fraction=0.0),
                                 'corner'),
    '360-sweep-default-room': (dict(), 'default'),
}
#: Every test here is a 20-minute drive: run only with ``--long`` (test/conftest.py).
pytestmark = pytest.mark.long


def _drive(config: SimConfig, world: np.ndarray):
    """Feed the drive to a Calibrator; returns (result, samples, trajectory, slip episodes)."""
    calibrator = Calibrator(build_configs({
        'odometry.nominal_wheel_radius': config.nominal_wheel_radius_m,
        'odometry.nominal_wheel_base': config.nominal_wheel_base_m}), threaded=False)
    pieces, slips = [], []
    for chunk in iter_chunks(DRIVE_S, config, world=world):
        pieces.append(chunk.trajectory)
        slips += chunk.slip_episodes
        feed(calibrator, chunk.events)
    samples = calibrator.samples(wait=False)
    return calibrator.estimate(), samples, join_trajectories(pieces), slips


def _matching_errors(samples, trajectory, slips, config: SimConfig):
    """Scan-matched minus true laser motion (N, 3) and the true motions (N, 3) of the samples
    clear of slip episodes."""
    sweep_ns = int(config.scan_beams * config.time_increment_s * 1e9)
    errors, truths = [], []
    for s in samples:
        end_ns = s.start_ns + int(round(float(np.sum(s.wheel_steps[:, 2])) * 1e9))
        if any(ep.start_ns <= end_ns + sweep_ns and s.start_ns <= ep.end_ns for ep in slips):
            continue
        a, b = laser_poses(trajectory.pose_at(np.array([s.start_ns, end_ns])), config)
        truth = se2.between(a, b)
        error = np.asarray(s.laser_motion) - truth
        error[2] = math.remainder(error[2], 2.0 * math.pi)
        errors.append(error)
        truths.append(truth)
    return np.array(errors), np.array(truths)


@pytest.mark.parametrize('name', list(DRIVES))
def test_a_long_drive_is_unbiased_and_calibrates_within_three_sigma(name):
    scanner, room = DRIVES[name]
    config = SimConfig(seed=3, **scanner)
    world = world_mod.corner_world() if room == 'corner' else world_mod.default_world()
    result, samples, trajectory, slips = _drive(config, world)

    errors, truths = _matching_errors(samples, trajectory, slips, config)
    assert len(errors) >= 0.9 * len(samples) and len(errors) > 1000
    travelled_m = float(np.mean(np.hypot(truths[:, 0], truths[:, 1])))
    mean_error = errors[:, :2].mean(axis=0)
    assert np.all(np.abs(mean_error) < MAX_MEAN_ERROR_FRACTION * travelled_m), (mean_error, travelled_m)

    truth = np.array([config.truth()[n] for n in PARAM_NAMES])
    z = (result.estimate.params - truth) / result.estimate.std
    assert np.all(np.abs(z) < SIGMA_TOL), dict(zip(PARAM_NAMES, np.round(z, 2)))

"""Several lasers, 10-minute drives against the ground truth (``--long``): a front 270°
scanner (1081 beams, 40 Hz, sweeps over the whole period), a rear 270° one at 15 Hz and a
360° one at 12 Hz on one robot. Every stage is checked: each laser's scan matching against
its true motion (mean error), every parameter of the joint estimate within SIGMA_TOL of the
truth, the joint wheels sharper than the best single laser's, and the cross-check of the
relative poses. ``-s`` prints the table of the closing note."""
from __future__ import annotations

import math

import numpy as np
import pytest

from odom_laser_calib.core import se2
from odom_laser_calib.parameters import build_configs
from odom_laser_calib.pipeline.lasers import LaserSet
from odom_laser_calib.sim.config import LIDAR_270_40HZ, SimConfig, with_lasers
from odom_laser_calib.sim.stream import OdomEvent, ScanEvent, iter_chunks, join_trajectories
from odom_laser_calib.sim.stream import laser_poses

DRIVE_S = 10 * 60.0
SIGMA_TOL = 3.0
#: Largest mean scan-matching error along x and y, as a fraction of the mean travel.
MAX_MEAN_ERROR_FRACTION = 2.0e-4
pytestmark = pytest.mark.long


def _drive(n: int):
    config = with_lasers(SimConfig(seed=11, **LIDAR_270_40HZ), n)
    truths = config.laser_truths()
    topics = [t['topic'] for t in truths.values()]
    guesses = [round(t[k], 1) for t in list(truths.values())[1:]
               for k in ('laser_x', 'laser_y', 'laser_yaw')]
    lasers = LaserSet(build_configs({
        'odometry.nominal_wheel_radius': config.nominal_wheel_radius_m,
        'odometry.nominal_wheel_base': config.nominal_wheel_base_m,
        'scan.topics': topics, 'initial.laser_poses': guesses}), topics=topics)
    pieces = []
    for chunk in iter_chunks(DRIVE_S, config):
        pieces.append(chunk.trajectory)
        for ev in chunk.events:
            if isinstance(ev, OdomEvent):
                for lane in lasers.lanes:
                    lane.add_odometry_pose(ev.stamp_ns, ev.pose)
            elif isinstance(ev, ScanEvent):
                lasers.lanes[topics.index(ev.topic)].add_scan(ev.scan)
    return config, lasers, lasers.estimate(), join_trajectories(pieces)


def _mean_matching_error(samples, trajectory, config) -> tuple[np.ndarray, float]:
    errors, travel = [], []
    for s in samples:
        end_ns = s.start_ns + int(round(float(np.sum(s.wheel_steps[:, 2])) * 1e9))
        a, b = laser_poses(trajectory.pose_at(np.array([s.start_ns, end_ns])), config)
        truth = se2.between(a, b)
        errors.append(np.asarray(s.laser_motion)[:2] - truth[:2])
        travel.append(math.hypot(*truth[:2]))
    return np.mean(errors, axis=0), float(np.mean(travel))


@pytest.mark.parametrize('n', [2, 3])
def test_a_long_drive_with_several_lasers_calibrates_within_three_sigma(n: int) -> None:
    config, lasers, result, trajectory = _drive(n)
    joint = result.joint
    truths = config.laser_truths()
    assert joint is not None and joint.used == tuple(truths)
    samples = lasers.samples(wait=False)
    for i, frame in enumerate(truths):
        mean, travel = _mean_matching_error([s for s in samples if s.laser == frame],
                                            trajectory, config.laser_config(i))
        assert np.all(np.abs(mean) < MAX_MEAN_ERROR_FRACTION * travel), (frame, mean, travel)
    true = {'wheel_radius_left': config.true_wheel_radius_left_m,
            'wheel_radius_right': config.true_wheel_radius_right_m,
            'wheel_base': config.true_wheel_base_m}
    true.update({f'{f}.{k}': t[k] for f, t in truths.items()
                 for k in ('laser_x', 'laser_y', 'laser_yaw')})
    std = np.sqrt(np.diag(joint.covariance))
    z = {}
    for name, value, s in zip(joint.names, joint.params, std):
        z[name] = math.remainder(value - true[name], 2 * math.pi) / s \
            if name.endswith('yaw') else (value - true[name]) / s
    singles = np.array([o.result.estimate.std[:3] for o in joint.lasers])
    print(f'\n{n} lasers, {DRIVE_S:.0f} s: ' + ', '.join(f'{k} {v:+.2f}σ' for k, v in z.items()))
    print('wheel σ joint / best single laser: ' + ', '.join(
        f'{a / b:.2f}' for a, b in zip(std[:3], singles.min(axis=0))))
    for check in joint.cross_checks:
        print(check.summary())
    assert all(abs(v) < SIGMA_TOL for v in z.values()), z
    assert np.all(std[:3] < singles.min(axis=0))
    assert joint.cross_checks and all(c.agree is not False for c in joint.cross_checks)

"""Several lasers on one simulated robot, through the node's pipeline (pipeline.lasers) and a
bag: every parameter of every laser against the ground truth, the joint wheels against the
best single laser, a wrong laser named and left out while the others calibrate, two topics of
one frame refused, and the same estimate from the bag and from its saved samples file."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from odom_laser_calib.cli.main import solve_samples
from odom_laser_calib.core.joint import POSE_NAMES
from odom_laser_calib.io.samples_file import read_samples
from odom_laser_calib.parameters import build_configs
from odom_laser_calib.pipeline.calibrator import mirrored_scan
from odom_laser_calib.pipeline.lasers import LaserSet
from odom_laser_calib.session.bag import calibrate_bag, save_bag_outputs
from odom_laser_calib.sim import SimConfig, iter_events
from odom_laser_calib.sim.bag import write_sim_bag
from odom_laser_calib.sim.config import with_lasers
from odom_laser_calib.sim.stream import OdomEvent, ScanEvent

DURATION_S = 150.0
TOPICS = ('/scan', '/scan_rear', '/scan_top')
#: The rear and top lasers' pose guesses (x, y, yaw) for the first matches.
GUESSES = {'initial.laser_poses': [-0.2, 0.0, 3.1, 0.0, 0.0, -0.5]}
#: |error| / σ allowed for every parameter of every laser.
MAX_Z = 3.0
#: How far [σ] the estimate from the saved samples file may differ from the bag's.
FILE_ROUNDING_SIGMA = 1e-4


def _configs() -> dict:
    return build_configs({'scan.topics': list(TOPICS), **GUESSES})


def _feed(lasers: LaserSet, events, *, change=None) -> None:
    """Odometry poses to every lane, each scan to its topic's lane (``change(event)`` may
    swap a scan)."""
    for ev in events:
        if isinstance(ev, OdomEvent):
            for lane in lasers.lanes:
                lane.add_odometry_pose(ev.stamp_ns, ev.pose)
        elif isinstance(ev, ScanEvent):
            scan = ev.scan if change is None else change(ev)
            if scan is not None:
                lasers.lanes[TOPICS.index(ev.topic)].add_scan(scan)


@pytest.fixture(scope='module')
def config() -> SimConfig:
    return with_lasers(SimConfig(), 3)


@pytest.fixture(scope='module')
def events(config):
    return list(iter_events(DURATION_S, config))


@pytest.fixture(scope='module')
def three(events):
    lasers = LaserSet(_configs(), topics=TOPICS)
    _feed(lasers, events)
    return lasers, lasers.estimate(refine=False)


def _z(joint, truths) -> dict[str, float]:
    out = {}
    truth = {'wheel_radius_left': 0.0485, 'wheel_radius_right': 0.0510, 'wheel_base': 0.331}
    for frame in joint.used:
        for name in POSE_NAMES:
            truth[f'{frame}.{name}'] = truths[frame][name]
    std = np.sqrt(np.diag(joint.covariance))
    for name, value, s in zip(joint.names, joint.params, std):
        err = value - truth[name]
        if name.endswith('yaw'):
            err = (err + math.pi) % (2 * math.pi) - math.pi
        out[name] = err / s
    return out


def test_three_lasers_every_parameter_within_its_sigma(three, config) -> None:
    _, result = three
    joint = result.joint
    assert joint is not None and joint.used == ('laser', 'laser_rear', 'laser_top')
    sim_truth = {'wheel_radius_left': config.true_wheel_radius_left_m}
    assert sim_truth['wheel_radius_left'] == 0.0485
    z = _z(joint, config.laser_truths())
    assert all(abs(v) < MAX_Z for v in z.values()), z


def test_the_joint_wheels_are_sharper_than_the_best_single_laser(three) -> None:
    _, result = three
    joint = result.joint
    joint_std = np.sqrt(np.diag(joint.covariance)[:3])
    singles = np.array([o.result.estimate.std[:3] for o in joint.lasers])
    assert np.all(joint_std < singles.min(axis=0)), (joint_std, singles)


def test_a_wrong_laser_is_named_and_the_others_calibrate(events, config) -> None:
    other = {id(ev): ev for ev in iter_events(DURATION_S, dataclasses.replace(
        config, seed=config.seed + 1)) if isinstance(ev, ScanEvent)}
    other_scans = [ev for ev in other.values() if ev.topic == '/scan_top']

    def change(ev: ScanEvent):
        if ev.topic == '/scan_rear':  # mounted upside down, and nobody said so
            return mirrored_scan(ev.scan)
        if ev.topic == '/scan_top':  # another robot's top laser
            return other_scans.pop(0).scan if other_scans else None
        return ev.scan

    lasers = LaserSet(_configs(), topics=TOPICS)
    _feed(lasers, events, change=change)
    joint = lasers.estimate(refine=False).joint
    assert joint.used == ('laser',)
    assert joint.outcome('laser_rear').left_out
    assert joint.outcome('laser_top').left_out
    z = _z(joint, config.laser_truths())
    assert all(abs(v) < MAX_Z for v in z.values()), z


def test_two_topics_of_one_frame_the_second_is_refused() -> None:
    from types import SimpleNamespace

    lasers = LaserSet(build_configs({'scan.topics': ['scan', 'scan_copy']}),
                      topics=('scan', 'scan_copy'))
    lasers.lanes[0]._frames['scan'] = 'laser'  # the first topic's scans came from 'laser'
    msg = SimpleNamespace(header=SimpleNamespace(frame_id='laser'))
    problem = lasers.add_scan_message(msg, 'scan_copy')
    assert 'each laser needs its own frame_id' in problem
    assert lasers.all_counts()['scan_frame_of_other_topic'] == 1


def test_a_bag_and_its_samples_file_give_the_same_joint_estimate(tmp_path, config) -> None:
    bag = write_sim_bag(tmp_path / 'bag', iter_events(60.0, with_lasers(SimConfig(), 2)),
                        config=with_lasers(SimConfig(), 2)).path
    configs = build_configs({'scan.topics': ['scan', 'scan_rear'], **GUESSES})
    run = calibrate_bag(bag, configs, scan_topic=['/scan', '/scan_rear'])
    joint = run.result.joint
    assert joint is not None and joint.used == ('laser', 'laser_rear')
    assert [o.topic for o in joint.lasers] == ['/scan', '/scan_rear']
    paths = save_bag_outputs(tmp_path / 'out', run)
    samples, meta = read_samples(paths['samples'])
    again = solve_samples(samples, *meta_settings(meta))
    # The file rounds the odometry edges: the estimates agree to far below their σ.
    std = np.sqrt(np.diag(joint.covariance))
    assert np.all(np.abs(again.joint.params - joint.params) < FILE_ROUNDING_SIGMA * std)
    again_std = np.sqrt(np.diag(again.joint.covariance))
    np.testing.assert_allclose(again_std, std, rtol=1e-4)
    np.testing.assert_allclose(again.joint.covariance / np.outer(again_std, again_std),
                               joint.covariance / np.outer(std, std), atol=1e-4)


def meta_settings(meta):
    from odom_laser_calib.io.samples_file import settings_from_meta

    estimator, time_offset, _ = settings_from_meta(meta)
    return estimator, time_offset


def test_the_first_laser_left_out_the_files_show_the_next(events, config, tmp_path) -> None:
    from odom_laser_calib.io.outputs import save_outputs
    import yaml

    lasers = LaserSet(_configs(), topics=TOPICS)
    _feed(lasers, events, change=lambda ev: mirrored_scan(ev.scan) if ev.topic == '/scan'
          else ev.scan)
    samples = lasers.samples()
    result = lasers.final_estimate(samples, refine=False)
    assert result.joint.used == ('laser_rear', 'laser_top')
    assert 'upside down' in result.joint.outcome('laser').left_out
    paths = save_outputs(tmp_path, result, samples, lasers.context(source='test'))
    doc = yaml.safe_load(paths['calibration'].read_text())
    assert doc['frames']['laser'] == doc['static_transform']['child'] == 'laser_rear'
    assert doc['laser_x'] == doc['lasers']['laser_rear']['laser_x']
    assert 'left_out' in doc['lasers']['laser']


def test_a_rear_laser_said_upside_down_calibrates_and_its_transform_rolls(events, config,
                                                                          tmp_path) -> None:
    from odom_laser_calib.io.outputs import save_outputs
    import yaml

    lasers = LaserSet(build_configs({'scan.topics': list(TOPICS), **GUESSES,
                                     'scan.upside_down_lasers': [True]}), topics=TOPICS)
    _feed(lasers, events, change=lambda ev: mirrored_scan(ev.scan) if ev.topic == '/scan_rear'
          else ev.scan)
    samples = lasers.samples()
    result = lasers.final_estimate(samples, refine=False)
    assert result.joint.used == ('laser', 'laser_rear', 'laser_top')
    z = _z(result.joint, config.laser_truths())
    assert all(abs(v) < MAX_Z for v in z.values()), z
    doc = yaml.safe_load(save_outputs(tmp_path, result, samples, lasers.context(
        source='test'))['calibration'].read_text())
    assert doc['lasers']['laser_rear']['static_transform']['roll'] == pytest.approx(math.pi)
    assert doc['lasers']['laser_top']['static_transform']['roll'] == 0.0

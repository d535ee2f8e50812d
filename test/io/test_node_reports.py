"""What the node says without ROS: the diagnostics content, missing inputs, the live paths."""
from __future__ import annotations

import numpy as np
import pytest
from repo import ROOT

from odom_laser_calib.core import se2
from odom_laser_calib.core.convergence import assess_convergence
from odom_laser_calib.core.estimator import calibrate
from odom_laser_calib.core.likelihood import predict_laser_motion
from odom_laser_calib.session.status import ERROR, OK, WARN, calibration_status
from odom_laser_calib.ros.input_watch import (
    BEST_EFFORT,
    RELIABLE,
    Publisher,
    StreamFacts,
    stream_problem,
)
from odom_laser_calib.session.paths import AFTER, BEFORE, LASER, PoseHistory, laser_paths
from odom_laser_calib.io.samples_file import read_samples
from odom_laser_calib.pipeline.worker import WorkerStatus

#: Poses composed in different orders agree to this [m, rad].
POSE_TOL = 1e-9


@pytest.fixture(scope='module')
def demo():
    samples, _ = read_samples(ROOT / 'data' / 'demo_samples.jsonl')
    return samples, calibrate(samples)


def _status(result=None, *, n=0, error='') -> WorkerStatus:
    return WorkerStatus(sequence=1, result=result, plausibility=None, error=error, n_samples=n,
                        counts={}, queued=0, last_stamp_ns=0)


def _report(status, **kw):
    args = dict(frozen=False, counts={'scan_odometry_timeout': 3}, received={'scan': 40},
                missing={}, ignored={}, worker_alive=True)
    args.update(kw)
    return calibration_status(status, **args)


def test_keys_once_no_doubled_state_and_frozen_scans_are_ignored_not_rejected(demo):
    _, result = demo
    for report in (_report(_status(n=3)), _report(_status(result, n=400)),
                   _report(_status(result, n=400), frozen=True,
                           ignored={'scans_while_frozen': 7})):
        keys = [k for k, _ in report.values]
        assert len(keys) == len(set(keys)), keys
        assert not report.summary.startswith(f'{report.state}: {report.state}:')
    values = dict(report.values)
    assert values['ignored.scans_while_frozen'] == '7'
    assert not any(k.startswith('rejected.') and 'frozen' in k for k in values)
    first = _report(_status(n=3))
    assert first.state == 'collecting' and first.summary.startswith('collecting: 3 samples')


def test_states_converged_waiting_for_input_and_the_upside_down_laser(demo):
    _, result = demo
    convergence = assess_convergence(result)
    assert convergence.converged
    done = _report(_status(result, n=400), convergence=convergence)
    assert (done.state, done.level) == ('converged', OK)
    assert done.summary.startswith('converged: call ~/save')
    missing = 'no odometry on /odom (nav_msgs/msg/Odometry): nothing in 9 s; it has no publisher'
    waiting = _report(_status(n=0), input_problems=[missing],
                      inputs={'odometry': '/odom: no publisher'})
    assert (waiting.state, waiting.level) == ('waiting_for_input', WARN)
    assert waiting.summary == f'waiting_for_input: {missing}'
    assert dict(waiting.values)['input.odometry'] == '/odom: no publisher'
    frozen = _report(_status(n=0), input_problems=[missing], frozen=True)
    assert frozen.state == 'frozen', 'a frozen node needs no input'
    upside = _report(_status(n=20, error='Both wheel radii came out negative'),
                     mounting='set scan.upside_down true')
    assert upside.level == ERROR and upside.summary.startswith(
        'collecting: set scan.upside_down true (')


def _facts(**kw) -> StreamFacts:
    args = dict(what='odometry', topic='/robot1/odom',
                type_name='nav_msgs/msg/Odometry', remap_from='odom',
                launch_argument='odom_topic', subscription_reliability=RELIABLE,
                publishers=(), received=0, silent_s=6.0)
    args.update(kw)
    return StreamFacts(**args)


def test_a_missing_input_names_its_topic_publishers_and_the_fix():
    assert stream_problem(_facts(silent_s=4.9), timeout_s=5.0) == ''
    wrong_topic = stream_problem(_facts(same_type_topics=('/robot1/odom', '/wheel/odom')),
                                 timeout_s=5.0)
    assert '/robot1/odom' in wrong_topic and 'no publisher' in wrong_topic
    assert '-r odom:=/wheel/odom' in wrong_topic and 'odom_topic:=/wheel/odom' in wrong_topic
    other_source = stream_problem(_facts(alternative='set odometry.source joint_states'),
                                  timeout_s=5.0)
    assert other_source.endswith('or set odometry.source joint_states')
    qos = stream_problem(_facts(publishers=(Publisher('/driver', BEST_EFFORT),
                                            Publisher('/other', RELIABLE))), timeout_s=5.0)
    assert '1 of its 2 publishers (/driver)' in qos
    assert 'odometry.reliability best_effort' in qos
    quiet = stream_problem(_facts(publishers=(Publisher('/driver', RELIABLE),), received=10,
                                  silent_s=30.0), timeout_s=5.0)
    assert 'nothing for 30 s (after 10 messages)' in quiet and '1 publisher (/driver)' in quiet
    best_effort_sub = stream_problem(_facts(subscription_reliability=BEST_EFFORT,
                                            publishers=(Publisher('/driver', BEST_EFFORT),)),
                                     timeout_s=5.0)
    assert 'QoS' not in best_effort_sub and 'reliable' not in best_effort_sub


def test_paths_start_at_the_anchor_and_follow_the_odometry_before_and_after(demo):
    samples, result = demo
    nominal = np.array([0.05, 0.05, 0.30, 0.0, 0.0, 0.0])
    anchor = np.array([2.0, -1.0, 0.7])
    paths = laser_paths(samples, before_params=nominal, after_params=result.estimate.params,
                        inlier_mask=result.inlier_mask, anchor_pose=anchor)
    n = len(samples)
    assert all(p.shape == (n + 1, 3) for p in paths.values())
    laser_start = se2.compose(anchor, result.estimate.params[3:6])
    assert np.allclose(paths[LASER][0], laser_start, atol=POSE_TOL)
    assert np.allclose(paths[AFTER][0], laser_start, atol=POSE_TOL)
    assert np.allclose(paths[BEFORE][0], anchor, atol=POSE_TOL)  # initial laser pose 0
    # Each step of a path is its sample's motion, in the laser frame of the step before: the
    # prediction over inliers, the scan matching over the outliers (wheel slip) it bridges.
    steps = se2.between(paths[AFTER][:-1], paths[AFTER][1:])
    expected = predict_laser_motion(result.estimate.params, samples)
    outliers = ~result.inlier_mask
    assert outliers.any()
    expected[outliers] = samples.laser_motion[outliers]
    assert np.allclose(steps, expected, atol=POSE_TOL)
    end = {k: float(np.hypot(*(p[-1, :2] - paths[LASER][-1, :2]))) for k, p in paths.items()}
    assert end[AFTER] < 0.5 * end[BEFORE], end


def test_pose_history_interpolates_and_restarts_when_time_goes_back():
    h = PoseHistory(period_ns=100)
    for t in range(0, 1000, 10):
        h.add(t, (t * 1e-3, 0.0, np.pi - 0.01 if t < 500 else -np.pi + 0.01))
    assert h.at(-1) is None and h.at(2000) is None
    x, _, yaw = h.at(350)
    assert x == pytest.approx(0.35) and yaw == pytest.approx(np.pi - 0.01)
    _, _, yaw = h.at(450)  # across ±π: the short way round
    assert abs(abs(yaw) - np.pi) < 0.02
    h.add(5, (9.0, 9.0, 0.0))
    assert h.at(5) == (9.0, 9.0, 0.0) and h.at(450) is None

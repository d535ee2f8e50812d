"""Several lasers on the calibration node over real rclpy and DDS.

The node runs in namespace /robot1 with ``scan.topics`` [scan_front, scan_rear, scan_dup],
scan_rear remapped to /robot1/rear/scan. The driver publishes the simulated drive's scans on
scan_front, a copy of each in another frame (laser_rear) on the remapped scan_rear, and from
the sixth scan on a copy in scan_front's own frame on scan_dup, which the node refuses (each
laser needs its own frame_id). One drive and one ~/save serve every assertion. The copy
makes the rear laser's truth the front laser's: the wiring is tested here, the accuracy of
several lasers in test/pipeline.
"""
from __future__ import annotations

import importlib.util
import math
import re

import pytest
import yaml
from geometry_msgs.msg import PoseWithCovarianceStamped
from rcl_interfaces.msg import Log
from rclpy.qos import qos_profile_sensor_data
from ros_harness import LATCHED, Harness, node_overrides
from sensor_msgs.msg import LaserScan

from odom_laser_calib.sim.config import SimConfig
from odom_laser_calib.sim.node import laser_scan_message
from odom_laser_calib.sim.stream import ScanEvent, generate

DRIVE_S = 40.0
RATE = 5.0
SIGMA_TOL = 4.0
NS = '/robot1'
TOPICS = ['scan_front', 'scan_rear', 'scan_dup']
FRONT, REAR = 'laser', 'laser_rear'
#: Scans published on scan_front alone first, so that it has its frame before scan_dup.
DUP_AFTER_SCANS = 5
#: A drive long enough for input.timeout (1 s) to call the silent topic missing [s].
MISSING_DRIVE_S = 2.0
#: /tf_static needs tf2_msgs (not every install has it; test_startup checks the refusal).
HAS_TF2_MSGS = importlib.util.find_spec('tf2_msgs') is not None
#: Two lasers fed the same scans have the same pose: their relative pose is this close to
#: identity [m, rad] (rounding only).
SAME_POSE_TOL = 1e-9


class CopiedScans:
    """The harness's publisher, each of its scans also published on other topics in other
    frames: ``copies`` (publisher, frame_id, scans of the original before the first copy)."""

    def __init__(self, inner, copies: list[tuple[object, str, int]]) -> None:
        self._inner, self._copies = inner, copies
        self._scans = self._copied = 0

    @property
    def counts(self) -> dict[str, int]:
        return {**self._inner.counts, 'copies': self._copied}

    def publish(self, event) -> None:
        self._inner.publish(event)
        if not isinstance(event, ScanEvent):
            return
        self._scans += 1
        for pub, frame, after in self._copies:
            if self._scans > after:
                msg = laser_scan_message(event.scan)
                msg.header.frame_id = frame
                pub.publish(msg)
                self._copied += 1


@pytest.fixture(scope='module')
def run(tmp_path_factory):
    """(harness, the drive, the calibration.yaml ~/save wrote, the /rosout messages) after
    the drive and the save; the node is still up."""
    stream = generate(DRIVE_S, SimConfig(seed=5))
    out = tmp_path_factory.mktemp('lasers')
    overrides = node_overrides(stream, out, **{'scan.topics': TOPICS,
                                               'tf.publish_calibrated': HAS_TF2_MSGS})
    topics = [f'{NS}/odom', f'{NS}/scan_front', f'{NS}/rear/scan', f'{NS}/scan_dup']
    with Harness(overrides, ros_args=['-r', f'__ns:={NS}', '-r', 'scan_rear:=/robot1/rear/scan'],
                 odom_topic=topics[0], scan_topic=topics[1], wait_for=topics) as h:
        rosout = h.subscribe(Log, '/rosout', 100)
        for frame in (FRONT, REAR):
            h.received[frame] = h.subscribe(PoseWithCovarianceStamped,
                                            f'{h.fqn}/laser_pose/{frame}')
        if HAS_TF2_MSGS:
            from tf2_msgs.msg import TFMessage
            h.received['tf'] = h.subscribe(TFMessage, '/tf_static')
        copies = [(h.driver.create_publisher(LaserScan, t, qos_profile_sensor_data), frame, n)
                  for t, frame, n in ((topics[2], REAR, 0), (topics[3], FRONT, DUP_AFTER_SCANS))]
        assert h.wait_for(lambda: all(pub.get_subscription_count() for pub, _, _ in copies))
        h.publisher = CopiedScans(h.publisher, copies)
        h.play(stream, rate=RATE)
        response = h.save()
        assert response.success, response.message
        doc = yaml.safe_load(open(response.message))
        # the status published after the save (its advice starts with 'saved')
        assert h.wait_for(lambda: h.values().get('advice', '').startswith('saved'), 5.0)
        yield h, stream, doc, rosout


def test_both_lasers_calibrated_in_one_estimate(run):
    h, stream, doc, _ = run
    lasers = doc['lasers']
    assert lasers[FRONT]['topic'] == 'scan_front' and lasers[REAR]['topic'] == 'scan_rear'
    for frame in (FRONT, REAR):
        for name in ('laser_x', 'laser_y', 'laser_yaw'):
            err = lasers[frame][name] - stream.truth[name]
            assert abs(err) < SIGMA_TOL * lasers[frame]['std'][name], (frame, name, err)
        assert f'--child-frame-id {frame}' in \
            lasers[frame]['static_transform']['static_transform_publisher']
    rel = doc['relative_poses'][f'{REAR}_in_{FRONT}']
    assert max(abs(rel['x']), abs(rel['y']), abs(rel['yaw'])) < SAME_POSE_TOL, rel
    assert doc['laser_x'] == pytest.approx(lasers[FRONT]['laser_x'])


def test_each_scan_topic_is_watched_and_each_laser_in_the_status(run):
    h, _, doc, _ = run
    values = h.values()
    for topic, resolved in (('scan_front', f'{NS}/scan_front'),
                            ('scan_rear', f'{NS}/rear/scan'), ('scan_dup', f'{NS}/scan_dup')):
        line = values[f'input.scan.{topic}']
        assert line.startswith(f'{resolved}: 1 publisher'), line
        assert int(re.search(r'(\d+) received', line).group(1)) > 0, line
    assert 'input.scan' not in values
    for frame, topic in ((FRONT, 'scan_front'), (REAR, 'scan_rear')):
        line = values[f'laser.{frame}']
        assert line.endswith(f'({topic})') and line.count('±') == 3, line
        x_mm = float(re.match(r'x (\S+) ±', line).group(1))
        assert x_mm == pytest.approx(doc['lasers'][frame]['laser_x'] * 1e3, abs=1e-3)
    assert values['laser.scan_dup'].startswith('left out: '), values['laser.scan_dup']


def test_each_laser_pose_on_its_topic(run):
    h, _, doc, _ = run
    for frame in (FRONT, REAR):
        assert h.wait_for(lambda: h.received[frame], 5.0), frame
        pose = h.received[frame][-1]
        assert pose.header.frame_id == 'base_link'
        assert pose.pose.pose.position.x == pytest.approx(doc['lasers'][frame]['laser_x'])
        yaw = 2 * math.atan2(pose.pose.pose.orientation.z, pose.pose.pose.orientation.w)
        assert yaw == pytest.approx(doc['lasers'][frame]['laser_yaw'])
        assert pose.pose.covariance[0] == pytest.approx(doc['lasers'][frame]['std']['laser_x'] ** 2)
    assert h.received['laser_pose'][-1].pose.pose.position.x == pytest.approx(doc['laser_x'])


@pytest.mark.skipif(not HAS_TF2_MSGS, reason='tf2_msgs is not installed')
def test_each_laser_on_tf_static(run):
    h, _, doc, _ = run
    assert h.wait_for(lambda: h.received['tf'], 5.0)
    transforms = {t.child_frame_id: t for t in h.received['tf'][-1].transforms}
    assert set(transforms) == {f'{FRONT}_calibrated', f'{REAR}_calibrated'}
    for frame in (FRONT, REAR):
        t = transforms[f'{frame}_calibrated']
        assert t.header.frame_id == 'base_link'
        assert t.transform.translation.x == pytest.approx(doc['lasers'][frame]['laser_x'])


def test_a_topic_with_another_topics_frame_is_refused_and_said(run):
    h, _, doc, rosout = run
    assert int(h.values()['rejected.scan_frame_of_other_topic']) > 0
    said = [m.msg for m in rosout if 'scan_frame' in m.msg or "frame_id 'laser'" in m.msg]
    assert any(m.startswith("LaserScan on scan_dup has frame_id 'laser', the frame of the "
                            'scans on scan_front') and m.endswith('scan ignored')
               for m in said), said
    assert 'left_out' in doc['lasers']['scan_dup'] and 'laser_x' not in doc['lasers']['scan_dup']


def test_reset_puts_nan_on_every_laser_pose(run):
    """Last of the tests on the shared node: ~/reset drops its estimate."""
    h = run[0]
    assert h.reset().success
    for topic in ('laser_pose', FRONT, REAR):
        assert h.wait_for(lambda: math.isnan(h.received[topic][-1].pose.pose.position.x), 5.0)


def test_a_missing_scan_topic_is_named_by_its_topic(tmp_path):
    """scan.topics [scan, scan_rear], only /scan published: /scan_rear is said missing, with
    the remapping of its own name (the launch file has no argument for it), and not the
    other laser's topic as the fix."""
    stream = generate(MISSING_DRIVE_S, SimConfig(seed=5))
    overrides = node_overrides(stream, tmp_path, **{'scan.topics': ['scan', 'scan_rear'],
                                                    'input.timeout': 1.0})
    with Harness(overrides) as h:
        h.play(stream, rate=1.0)
        assert h.wait_for(lambda: h.values().get('state') == 'waiting_for_input', 10.0), \
            h.values()
        message = h.status().message
        assert message.startswith('waiting_for_input: no scans on /scan_rear '
                                  '(sensor_msgs/msg/LaserScan): nothing in '), message
        assert '-r scan_rear:=' in message and 'launch:' not in message, message
        assert 'scan_rear:=/scan ' not in message and not message.endswith('scan_rear:=/scan')
        values = h.values()
        assert values['input.scan.scan'].startswith('/scan: 1 publisher (/test_driver)')
        assert values['input.scan.scan_rear'].endswith('nothing received yet')


def test_list_parameters_from_a_params_file(tmp_path):
    """`--params-file` with scan.topics [scan, scan_rear]: typed arrays, one subscription per
    topic, the integers of initial.laser_poses read as doubles; a set is refused."""
    from rclpy.parameter import Parameter
    from ros_harness import node_from_params_file

    with node_from_params_file(tmp_path, {
            "scan.topics: ['scan']": 'scan.topics: [scan, scan_rear]',
            'initial.laser_poses: [0.0, 0.0, 0.0]': 'initial.laser_poses: [-1, 0, 3]'}) as node:
        topics = node.get_parameter('scan.topics')
        assert topics.type_ == Parameter.Type.STRING_ARRAY
        assert list(topics.value) == ['scan', 'scan_rear']
        poses = node.get_parameter('initial.laser_poses')
        assert poses.type_ == Parameter.Type.DOUBLE_ARRAY
        assert list(poses.value) == [-1.0, 0.0, 3.0]
        assert node.describe_parameter('initial.laser_poses').additional_constraints == \
            'each element in [-100, 100]'
        assert [s.topic_name for s in node._inputs.scan_subscriptions] == \
            ['/scan', '/scan_rear']
        assert node.session.pipeline.topics == ('scan', 'scan_rear')
        for value in (['scan'], 'scan'):
            result = node.set_parameters([Parameter('scan.topics', value=value)])[0]
            assert not result.successful

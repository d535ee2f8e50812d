"""The calibration node over real rclpy and DDS, fed by the simulated robot.

A driver node publishes the simulator's /odom (or /joint_states) and /scan at 5–10× real
time; the test calls ~/save and checks the YAML against the simulator's ground truth within
SIGMA_TOL of the reported σ, the ~/calibration message, the result parameters through a
parameter client, ~/laser_pose and /diagnostics.
"""
from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticStatus
from nav_msgs.msg import Odometry
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ros_harness import Harness, node_overrides

from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.io.picture import IMAGE_SIZE
from odom_laser_calib.io.samples_file import read_samples
from odom_laser_calib.sim.config import SimConfig
from odom_laser_calib.sim.stream import OdomEvent, ScanEvent, generate

SIGMA_TOL = 4.0
DRIVE_S = 60.0
RESULT_NAMES = [f'calibration.{n}' for n in PARAM_NAMES]
#: Enough of the drive for an estimate that the plausibility gate can refuse [s].
IMPLAUSIBLE_DRIVE_S = 30.0


@pytest.fixture(scope='module')
def stream():
    return generate(DRIVE_S, SimConfig(seed=5))


def _check_against_truth(path, stream) -> dict:
    doc = yaml.safe_load(open(path))
    for name in PARAM_NAMES:
        err = doc[name] - stream.truth[name]
        assert abs(err) < SIGMA_TOL * doc['std'][name], (name, err, doc['std'][name])
    cov = np.array(doc['covariance'])
    assert cov.shape == (6, 6) and np.allclose(np.sqrt(np.diag(cov)),
                                               [doc['std'][n] for n in PARAM_NAMES])
    return doc


def _status_values(diagnostics_msg) -> dict[str, str]:
    return {kv.key: kv.value for kv in diagnostics_msg.status[0].values}


def test_live_calibration_over_dds_then_save(tmp_path, stream):
    with Harness(node_overrides(stream, tmp_path / 'out')) as h:
        h.play(stream, rate=5.0)
        response = h.save()
        assert response.success, response.message
        doc = _check_against_truth(response.message, stream)
        assert doc['samples_used'] > 50
        assert doc['frames'] == {'base': 'base_link', 'laser': 'laser'}
        ddc = doc['diff_drive_controller']
        assert ddc['wheel_radius'] * ddc['left_wheel_radius_multiplier'] == \
            pytest.approx(doc['wheel_radius_left'])
        assert '--frame-id base_link --child-frame-id laser' in \
            doc['static_transform']['static_transform_publisher']

        # ~/calibration: 7×6, row 0 the saved estimate, rows 1–6 its covariance.
        assert h.wait_for(lambda: h.received['calibration'])
        msg = h.received['calibration'][-1]
        assert [(d.label, d.size, d.stride) for d in msg.layout.dim] == \
            [('rows', 7, 42), ('r_L,r_R,b,l_x,l_y,l_theta', 6, 6)]
        data = np.array(msg.data).reshape(7, 6)
        assert np.allclose(data[0], [doc[n] for n in PARAM_NAMES])
        assert np.allclose(data[1:], doc['covariance'])

        # The read-only result parameters, through the standard parameter services.
        got = h.get_parameters(RESULT_NAMES + ['calibration.covariance', 'calibration.samples'])
        assert [got[f'calibration.{n}'] for n in PARAM_NAMES] == \
            pytest.approx([doc[n] for n in PARAM_NAMES])
        assert len(got['calibration.covariance']) == 36
        assert got['calibration.samples'] == doc['samples_used']
        assert not h.set_parameter('calibration.wheel_base', 1.0)  # read-only from outside

        pose = h.received['laser_pose'][-1]
        assert pose.header.frame_id == 'base_link'
        assert pose.pose.pose.position.x == pytest.approx(doc['laser_x'])
        assert 2 * math.atan2(pose.pose.pose.orientation.z, pose.pose.pose.orientation.w) == \
            pytest.approx(doc['laser_yaw'])
        assert pose.pose.covariance[0] == pytest.approx(doc['std']['laser_x'] ** 2)
        assert pose.pose.covariance[35] == pytest.approx(doc['std']['laser_yaw'] ** 2)

        # A status published while the save was writing says 'frozen' without 'saved':
        # wait for one published after it.
        assert h.wait_for(lambda: h.received['diagnostics'] and _status_values(
            h.received['diagnostics'][-1]).get('advice', '').startswith('saved'), 5.0)
        values = _status_values(h.received['diagnostics'][-1])
        assert values['state'] == 'frozen'
        assert int(values['samples_used']) == doc['samples_used']
        assert values['wheel_base'].endswith(' mm') and '±' in values['wheel_base']
        assert values['advice'] == f'saved {response.message}; {doc["observability"]}'
        assert doc['observability'].startswith('all parameters determined to better than the '
                                               'targets'), doc['observability']
        assert values['worker'] == 'running'

        samples, meta = read_samples(tmp_path / 'out' / 'samples.jsonl')
        assert len(samples) == int(values['samples_collected'])
        assert meta['nominal'] == doc['nominal']
        picture = cv2.imread(str(tmp_path / 'out' / 'calibration.png'))
        assert picture is not None and picture.shape == (*IMAGE_SIZE[::-1], 3)


def test_joint_states_with_reliable_scans(tmp_path, stream):
    reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    overrides = node_overrides(stream, tmp_path, **{'odometry.source': 'joint_states'})
    with Harness(overrides, odometry_source='joint_states', scan_qos=reliable) as h:
        h.play(stream, rate=10.0)
        response = h.save()
        assert response.success, response.message
        _check_against_truth(response.message, stream)


def test_an_implausible_estimate_is_reported_not_published_and_saved_only_when_forced(
        tmp_path, stream):
    """The wheel diameter given as the nominal radius, with joint states (absolute wheel
    angles): the diagnostics say ERROR and what to check, ~/calibration stays silent, ~/save
    refuses until output.save_implausible is set, and then writes the files but publishes
    nothing (the result parameters, set before ~/save answers, stay NaN)."""
    reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    overrides = node_overrides(stream, tmp_path, **{'odometry.source': 'joint_states',
                                                'odometry.nominal_wheel_radius': 0.1})
    t0 = stream.events[0].stamp_ns
    with Harness(overrides, odometry_source='joint_states', scan_qos=reliable) as h:
        h.play([ev for ev in stream if ev.stamp_ns - t0 < IMPLAUSIBLE_DRIVE_S * 1e9], rate=10.0)
        assert h.wait_for(lambda: h.node.session.pipeline.status().result is not None, 10.0)
        h.received['diagnostics'].clear()
        assert h.wait_for(lambda: h.received['diagnostics'], 5.0)
        status = h.received['diagnostics'][-1].status[0]
        values = _status_values(h.received['diagnostics'][-1])
        assert status.level == DiagnosticStatus.ERROR and values['state'] == 'implausible'
        assert 'not the diameter' in status.message
        assert h.received['calibration'] == []
        response = h.save()
        assert not response.success and 'output.save_implausible' in response.message
        assert not (tmp_path / 'calibration.yaml').exists()
        assert h.set_parameter('output.save_implausible', True)
        response = h.save()
        assert response.success, response.message
        assert response.message.startswith(f'{tmp_path / "calibration.yaml"}: saved although '
                                           'implausible: ') and 'not published' in response.message
        assert (tmp_path / 'calibration.yaml').is_file()
        assert math.isnan(h.get_parameters(['calibration.wheel_radius_left'])[
            'calibration.wheel_radius_left'])
        assert h.received['calibration'] == []


def test_use_sim_time_with_clock(tmp_path, stream):
    """Recorded-data style: /clock drives the node's clock; the calibration only uses stamps."""
    overrides = node_overrides(stream, tmp_path, use_sim_time=True)
    with Harness(overrides, publish_clock=True) as h:
        h.play(stream, rate=10.0)
        end_s = stream.events[-1].stamp_ns // 1_000_000_000

        def stamped_at_the_end() -> bool:  # the node's clock is /clock: the stream's time
            return bool(h.received['diagnostics']) and \
                abs(h.received['diagnostics'][-1].header.stamp.sec - end_s) <= 2
        assert h.wait_for(stamped_at_the_end, 10.0)
        response = h.save()
        assert response.success, response.message
        _check_against_truth(response.message, stream)


def _with_bad_input(stream) -> list:
    """The stream with NaN/inf scans, a beam-count change, a 1 s odometry gap and, after
    45 s, a jump back in time (the recording loops to its start)."""
    t0 = stream.events[0].stamp_ns
    out = []
    for ev in stream:
        t = (ev.stamp_ns - t0) * 1e-9
        if isinstance(ev, OdomEvent) and 20.0 <= t < 21.0:
            continue  # odometry gap
        if isinstance(ev, ScanEvent) and 10.0 <= t < 10.5:
            ranges = np.array(ev.scan.ranges_m)
            ranges[::2], ranges[1::2] = np.nan, np.inf
            ev = dataclasses.replace(ev, scan=dataclasses.replace(ev.scan, ranges_m=ranges))
        if isinstance(ev, ScanEvent) and 30.0 <= t < 31.0:  # 10 scans: best effort may lose some
            s = ev.scan
            ev = dataclasses.replace(ev, scan=dataclasses.replace(
                s, ranges_m=np.repeat(s.ranges_m, 2), angle_increment_rad=s.angle_increment_rad / 2,
                time_increment_s=s.time_increment_s / 2))
        out.append(ev)
        if t > 45.0:
            break
    return out + [ev for ev in stream if (ev.stamp_ns - t0) * 1e-9 < 15.0]


def test_bad_input_is_counted_and_a_failed_save_loses_nothing(tmp_path, stream):
    blocker = tmp_path / 'not_a_directory'
    with Harness(node_overrides(stream, blocker / 'out')) as h:
        blocker.write_text('x')  # after start-up, which refuses a directory under a file
        wrong = h.driver.create_publisher(Odometry, '/odom', 10)
        bad = Odometry()
        bad.child_frame_id = 'wrong_frame'
        wrong.publish(bad)
        h.play(_with_bad_input(stream), rate=8.0)

        response = h.save()
        assert not response.success
        assert 'not saved' in response.message and 'samples are kept' in response.message
        assert 'output.directory' in response.message
        kept = h.node.session.pipeline.status().n_samples  # frozen since that save
        assert f'the {kept} samples are kept' in response.message

        assert h.set_parameter('output.directory', str(tmp_path / 'good'))
        response = h.save()
        assert response.success, response.message
        doc = yaml.safe_load(open(response.message))
        samples, _ = read_samples(tmp_path / 'good' / 'samples.jsonl')
        assert len(samples) == kept and kept >= doc['samples_used'] > 30

        assert h.wait_for(lambda: h.received['diagnostics'], 5.0)
        h.received['diagnostics'].clear()
        assert h.wait_for(lambda: h.received['diagnostics'], 5.0)
        values = _status_values(h.received['diagnostics'][-1])
        for key in ('rejected.odom_wrong_frame', 'rejected.scan_beam_count_changed',
                    'invalid_beams.nan', 'invalid_beams.inf'):
            assert int(values.get(key, 0)) >= 1, (key, sorted(values.items()))
        assert int(values.get('rejected.odometry_time_backwards', 0)) + \
            int(values.get('rejected.scan_time_backwards', 0)) >= 1, values
        assert int(values.get('rejected.interval_odometry_gap', 0)) + \
            int(values.get('rejected.scan_odometry_gap', 0)) + \
            int(values.get('rejected.scan_odometry_timeout', 0)) >= 1, values


def test_params_file_is_read_as_with_ros2_run(tmp_path):
    """`ros2 run odom_laser_calib calibration_node --ros-args --params-file FILE`."""
    from ros_harness import node_from_params_file

    with node_from_params_file(tmp_path, {'odometry.nominal_wheel_base: 0.3 ':
                                          'odometry.nominal_wheel_base: 0.41 '}) as node:
        assert node.get_parameter('odometry.nominal_wheel_base').value == 0.41
        assert node.get_parameter('scan.max_range').value == math.inf
        assert node.describe_parameter('odometry.nominal_wheel_base').read_only

"""What a ROS 2 user meets first (issue 11), over real rclpy and DDS with the simulated robot:
missing inputs, QoS, names and directories per node, stale results, typos, the upside-down
laser, convergence and the RViz outputs."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import PoseWithCovarianceStamped, TransformStamped
from nav_msgs.msg import Path
from rclpy.qos import QoSProfile, ReliabilityPolicy
from ros_harness import Harness, node_overrides
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import Float64MultiArray

import odom_laser_calib.ros.results as results_module
from odom_laser_calib.core import se2
from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.io.samples_file import read_samples
from odom_laser_calib.parameters import RESULT_PARAMETERS
from odom_laser_calib.sim.config import SimConfig
from odom_laser_calib.sim.stream import OdomEvent, ScanEvent, generate

DRIVE_S = 60.0
#: |estimate − truth| within this many reported σ (the simulated drives give at most ~1.5σ).
SIGMA_TOL = 3.0
#: Generous waits for a loaded machine [s].
WAIT_S = 30.0
#: The 'before' path follows the robot's own odometry to this [m] (interpolating both).
PATH_TOL_M = 2e-3
BEST_EFFORT = QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)
#: convergence.min_samples for the 60 s drives (about 85 samples; the default is 100).
MIN_SAMPLES = 40
#: The freeze and reset test: collecting until FREEZE_S, frozen until RESUME_S (a pause
#: shorter than a jump of the scans' timeline), collecting until RESET_DRIVE_S [s of data].
FREEZE_S, RESUME_S, RESET_DRIVE_S = 4.0, 10.0, 30.0
#: Scans the sensor-data QoS (best effort) may really lose on a loaded machine, as a
#: fraction of those published.
TRANSPORT_LOSS_FRACTION = 0.05
#: After a latched ~/calibration reached a late subscriber, how long its /tf_static
#: subscription (created with it) is given to receive an old transform [s].
LATE_TF_GRACE_S = 1.0


@pytest.fixture(scope='module')
def stream():
    return generate(DRIVE_S, SimConfig(seed=5))


def _first_seconds(stream, seconds: float) -> list:
    return _seconds(stream, 0.0, seconds)


def _seconds(stream, start_s: float, end_s: float) -> list:
    """The events from ``start_s`` to ``end_s`` of the drive [s after its first event]."""
    t0 = stream.events[0].stamp_ns
    return [ev for ev in stream if start_s * 1e9 <= ev.stamp_ns - t0 < end_s * 1e9]


def _mirrored(events) -> list:
    """What an upside-down laser reports: beam i at −θ_i (angle_min and increment negated)."""
    out = []
    for ev in events:
        if isinstance(ev, ScanEvent):
            s = ev.scan
            ev = dataclasses.replace(ev, scan=dataclasses.replace(
                s, angle_min_rad=-s.angle_min_rad, angle_increment_rad=-s.angle_increment_rad))
        out.append(ev)
    return out


def _errors_in_sigma(doc, stream) -> dict[str, float]:
    return {n: (doc[n] - stream.truth[n]) / doc['std'][n] for n in PARAM_NAMES}


# -- 1. missing inputs and QoS -------------------------------------------------------------
def test_odometry_on_another_topic_is_named_with_the_remapping(tmp_path, stream, capfd):
    """Scans arrive, odometry goes to /wheel_odom while the node listens on /odom."""
    overrides = node_overrides(stream, **{'input.timeout': 1.0, 'output.directory': str(tmp_path)})
    with Harness(overrides, odom_topic='/wheel_odom', wait_for=['/scan']) as h:
        h.play(_first_seconds(stream, 3.0), rate=1.0)
        assert h.wait_for(lambda: h.values().get('state') == 'waiting_for_input'
                          and '/wheel_odom' in h.status().message, WAIT_S), h.values()
        status = h.status()
        assert status.level == DiagnosticStatus.WARN
        assert status.message.startswith('waiting_for_input: no odometry on /odom '
                                         '(nav_msgs/msg/Odometry)')
        assert 'no publisher' in status.message and '-r odom:=/wheel_odom' in status.message
        assert 'launch: odom_topic:=/wheel_odom' in status.message
        values = h.values()
        assert values['input.scan'].startswith('/scan: 1 publisher (/test_driver)')
        assert int(values['received.scan']) > 0 and 'received.odometry' not in values
    assert 'no odometry on /odom' in capfd.readouterr().err, 'and a warning in the log'


def test_a_best_effort_publisher_to_a_reliable_subscription_says_what_to_set(tmp_path,
                                                                             stream):
    overrides = node_overrides(stream, **{'input.timeout': 1.0, 'output.directory': str(tmp_path),
                                      'odometry.reliability': 'reliable'})
    odometry = [ev for ev in _first_seconds(stream, 2.0) if isinstance(ev, OdomEvent)]
    with Harness(overrides, odom_qos=BEST_EFFORT, wait_for=['/scan']) as h:
        h.play(odometry, rate=1.0)
        assert h.wait_for(lambda: 'best-effort' in (h.status().message if h.status() else ''),
                          WAIT_S), h.values()
        message = h.status().message
        assert '1 of its 1 publishers (/test_driver) offer best-effort QoS' in message
        assert 'set odometry.reliability best_effort' in message
        assert 'no scans on /scan' in message and 'check that it is publishing' in message
        assert 'received.odometry' not in h.values(), 'nothing crossed the QoS mismatch'


def test_best_effort_odometry_renamed_node_own_directory_auto_save(tmp_path, stream,
                                                                   monkeypatch, capfd):
    """A best-effort /robot1/odom (odometry.reliability auto), the node as /robot1/calib with
    the default output directory under $ROS_HOME, convergence.auto_save."""
    monkeypatch.setenv('ROS_HOME', str(tmp_path / 'ros_home'))
    overrides = node_overrides(stream, **{'convergence.auto_save': True,
                                      'convergence.min_samples': MIN_SAMPLES})
    ros_args = ['-r', '__ns:=/robot1', '-r', '__node:=calib']
    with Harness(overrides, ros_args=ros_args, odom_qos=BEST_EFFORT,
                 odom_topic='/robot1/odom', scan_topic='/robot1/scan') as h:
        assert h.fqn == '/robot1/calib'
        h.play(stream, rate=10.0)
        saved = tmp_path / 'ros_home' / 'odom_laser_calib' / 'robot1' / 'calib'
        assert h.wait_for(lambda: h.values().get('last_save'), WAIT_S), h.values()
        status = h.status()
        assert status.name == '/robot1/calib: calibration'
        assert status.hardware_id == '/robot1/calib'
        values = h.values()
        assert values['state'] == 'frozen' and values['output_directory'] == str(saved)
        assert values['last_save'] == str(saved / 'calibration.yaml')
        assert 'best_effort' in values['input.odometry']
        doc = yaml.safe_load((saved / 'calibration.yaml').read_text())
        errors = _errors_in_sigma(doc, stream)
        assert all(abs(z) < SIGMA_TOL for z in errors.values()), errors
        assert all(doc['std'][n] < limit for n, limit in
                   (('wheel_radius_left', 1e-4), ('wheel_base', 1e-3), ('laser_x', 2e-3),
                    ('laser_yaw', 0.0035))), 'saved once converged'
        samples, meta = read_samples(saved / 'samples.jsonl')
        assert meta['source'] == '/robot1/calib ~/save' and len(samples) >= MIN_SAMPLES

    err = capfd.readouterr().err
    assert 'has a best-effort publisher (/test_driver): subscribed best effort' in err
    assert 'converged: saved' in err


def _check_paths(paths: dict[str, Path], samples, stream, doc, inliers) -> None:
    """Frame odom; the 'before' path starts at the robot's own odometry at the first sample
    and steps, over every inlier (the paths bridge outliers with the scan matching), as that
    odometry moved over the sample's interval; the laser path starts at the laser's estimated
    pose there; 'after' ends nearer the scan-matched laser path than 'before'."""
    assert {p.header.frame_id for p in paths.values()} == {'odom'}
    poses = {k: np.array([(q.pose.position.x, q.pose.position.y,
                           2 * math.atan2(q.pose.orientation.z, q.pose.orientation.w))
                          for q in p.poses]) for k, p in paths.items()}
    n = len(poses['odometry_before']) - 1
    assert n == len(samples) == len(inliers) and all(len(v) == n + 1 for v in poses.values())
    odom = [ev for ev in stream if isinstance(ev, OdomEvent)]
    stamps = np.array([ev.stamp_ns for ev in odom], dtype=float)
    track = np.array([ev.pose for ev in odom])
    track[:, 2] = np.unwrap(track[:, 2])

    def odom_at(stamp_ns: int) -> np.ndarray:
        return np.array([np.interp(stamp_ns, stamps, track[:, j]) for j in range(3)])

    before = poses['odometry_before']
    assert np.hypot(*(before[0, :2] - odom_at(samples[0].start_ns)[:2])) < PATH_TOL_M
    checked = 0
    for i in np.flatnonzero(inliers):
        start, end = samples[i].start_ns, samples[i].start_ns + round(samples[i].duration_s * 1e9)
        moved = se2.between(odom_at(start), odom_at(end))
        step = se2.between(before[i], before[i + 1])
        assert np.hypot(*(step[:2] - moved[:2])) < PATH_TOL_M, i
        checked += 1
    assert checked >= MIN_SAMPLES
    laser_start = se2.compose(before[0], [doc['laser_x'], doc['laser_y'], doc['laser_yaw']])
    assert np.allclose(poses['laser'][0, :2], laser_start[:2], atol=PATH_TOL_M)
    end = {k: float(np.hypot(*(v[-1, :2] - poses['laser'][-1, :2]))) for k, v in poses.items()}
    assert end['odometry_after'] < end['odometry_before'], end


# -- 2. and 5. ~/freeze and ~/reset as the topics, parameters and diagnostics show them ------
def _transform_stand_in(node, qos):
    """tf.publish_calibrated's publisher with geometry_msgs/TransformStamped in place of
    tf2_msgs/TFMessage (no wheel of tf2_msgs exists for this venv): what a late subscriber
    of the transient-local /tf_static gets does not depend on the type."""
    def first_transform(*, transforms):
        return transforms[0]
    return first_transform, node.create_publisher(TransformStamped, '/tf_static', qos)


def test_freeze_and_reset_as_the_topics_parameters_and_diagnostics_show_them(
        tmp_path, stream, monkeypatch):
    """The wiring of the session's freeze and reset (their logic: test/session): scans of a
    freeze mid-drive are ignored.scans_while_frozen in /diagnostics, not missing; after
    ~/reset, late subscribers of the latched ~/calibration and ~/laser_pose get NaN and one
    of /tf_static no old transform, the result parameters are NaN, the status says 0
    samples."""
    monkeypatch.setattr(results_module, 'tf_static_publisher', _transform_stand_in)
    parts = [_seconds(stream, lo, hi) for lo, hi in
             ((0.0, FREEZE_S), (FREEZE_S, RESUME_S), (RESUME_S, RESET_DRIVE_S))]
    n_frozen = sum(isinstance(ev, ScanEvent) for ev in parts[1])
    n_scans = sum(isinstance(ev, ScanEvent) for part in parts for ev in part)
    names = [name for name, _ in RESULT_PARAMETERS]
    with Harness(node_overrides(stream, tmp_path, **{'tf.publish_calibrated': True})) as h:
        h.play(parts[0], rate=10.0)
        assert h.freeze(True).success
        h.play(parts[1], rate=10.0)
        assert h.wait_for(lambda: int(h.values().get('ignored.scans_while_frozen', 0)) >=
                          (1 - TRANSPORT_LOSS_FRACTION) * n_frozen, WAIT_S), h.values()
        status = h.status()
        keys = [kv.key for kv in status.values]
        assert len(keys) == len(set(keys)), keys
        assert status.message.startswith('frozen: ') and 'frozen: frozen' not in status.message
        assert not any(k.startswith('rejected.') and 'frozen' in k for k in keys)
        assert h.freeze(False).success
        h.play(parts[2], rate=10.0)
        assert h.wait_for(lambda: h.received['calibration'] and
                          not math.isnan(h.received['calibration'][-1].data[0]), WAIT_S)
        values = h.values()
        assert int(values.get('missing.scan', 0)) <= TRANSPORT_LOSS_FRACTION * n_scans, values
        early = h.subscribe(TransformStamped, '/tf_static')
        assert h.wait_for(lambda: early, WAIT_S), 'a late subscriber gets the estimate'
        assert early[-1].child_frame_id == 'laser_calibrated'
        assert h.get_parameters(names)['calibration.wheel_base'] == pytest.approx(
            stream.truth['wheel_base'], abs=0.01)  # set by the node through public API

        assert h.reset().success
        late = h.subscribe(Float64MultiArray, f'{h.fqn}/calibration')
        late_pose = h.subscribe(PoseWithCovarianceStamped, f'{h.fqn}/laser_pose')
        late_tf = h.subscribe(TransformStamped, '/tf_static')
        assert h.wait_for(lambda: late and late_pose, WAIT_S)
        assert len(late[-1].data) == 42 and all(math.isnan(v) for v in late[-1].data)
        assert math.isnan(late_pose[-1].pose.pose.position.x)
        h.wait_for(lambda: late_tf, LATE_TF_GRACE_S)
        assert late_tf == [], 'a late subscriber got the old calibrated transform'
        got = h.get_parameters(names)
        assert math.isnan(got['calibration.wheel_base']) and got['calibration.samples'] == 0
        assert h.wait_for(lambda: h.values().get('samples_collected') == '0', WAIT_S)
        assert h.status().message.startswith('collecting: 0 samples so far')


# -- 7. the upside-down laser, and convergence -----------------------------------------------
def test_an_upside_down_laser_is_diagnosed(tmp_path, stream):
    with Harness(node_overrides(stream, **{'output.directory': str(tmp_path)})) as h:
        h.play(_mirrored(stream), rate=8.0)
        assert h.wait_for(lambda: 'set scan.upside_down true' in h.values().get('mounting', ''),
                          WAIT_S), h.values()
        status = h.status()
        assert status.level == DiagnosticStatus.ERROR
        assert 'the laser is probably mounted upside down' in status.message
        assert h.received['calibration'] == [], 'nothing published'


def test_an_upside_down_laser_calibrates_with_scan_upside_down(tmp_path, stream):
    """The same mirrored drive with scan.upside_down: within SIGMA_TOL of the truth, roll π
    in the outputs, 'converged' with the default targets before ~/save; the paths and the
    scan at the calibrated pose while it runs (reliable odometry: nothing lost, so the
    'before' path is the robot's odometry)."""
    overrides = node_overrides(stream, **{'output.directory': str(tmp_path),
                                      'scan.upside_down': True,
                                      'convergence.min_samples': MIN_SAMPLES})
    with Harness(overrides) as h:
        paths = {k: h.subscribe(Path, f'/odom_laser_calib/paths/{k}')
                 for k in ('laser', 'odometry_before', 'odometry_after')}
        clouds = h.subscribe(PointCloud2, '/odom_laser_calib/scan_calibrated', 10)
        h.play(_mirrored(stream), rate=5.0)
        assert h.wait_for(lambda: h.values().get('state') == 'converged', WAIT_S), h.values()
        status = h.status()
        assert status.level == DiagnosticStatus.OK
        assert status.message.startswith('converged: call ~/save')
        for got in (*paths.values(), clouds):
            got.clear()
        response = h.save()
        assert response.success, response.message
        doc = yaml.safe_load(open(response.message))
        errors = _errors_in_sigma(doc, stream)
        assert all(abs(z) < SIGMA_TOL for z in errors.values()), errors
        st = doc['static_transform']
        assert st['roll'] == pytest.approx(math.pi) and st['pitch'] == 0.0
        assert '--roll 3.141593' in st['static_transform_publisher']
        assert h.wait_for(lambda: h.received['laser_pose'], WAIT_S)
        q = h.received['laser_pose'][-1].pose.pose.orientation
        yaw = doc['laser_yaw']  # Rz(yaw)·Rx(π)
        assert (q.x, q.y, q.z, q.w) == pytest.approx(
            (math.cos(yaw / 2), math.sin(yaw / 2), 0.0, 0.0), abs=1e-6)

        saved_ns = h.node.get_clock().now().nanoseconds

        def published_after_save() -> dict[str, Path] | None:
            """The three paths of one publication after ~/save (they share its stamp)."""
            last = {k: v[-1] for k, v in paths.items() if v}
            stamps = {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in last.values()}
            ok = len(last) == 3 and len(stamps) == 1 and stamps.pop() >= saved_ns
            return last if ok else None

        assert h.wait_for(lambda: published_after_save() and clouds, WAIT_S)
        pipeline = h.node.session.pipeline
        _check_paths(published_after_save(), pipeline.samples(wait=False), stream, doc,
                     pipeline.status().result.inlier_mask)
        cloud = clouds[-1]
        assert cloud.header.frame_id == 'base_link' and cloud.width > 100
        xyz = np.frombuffer(bytes(cloud.data), dtype=np.float32).reshape(-1, 3)
        r = np.hypot(xyz[:, 0] - doc['laser_x'], xyz[:, 1] - doc['laser_y'])
        assert r.min() >= 0.05 - 1e-4 and r.max() <= 12.0 + 1e-3, 'ranges from the laser'


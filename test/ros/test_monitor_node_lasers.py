"""The drift monitor node with two scan topics over real rclpy and DDS: each laser watched
against its entry in a several-laser reference.

The reference is a simulated front-and-rear drive calibrated jointly (as ``odom-laser-calib
bag`` saves it), its rear laser's yaw then knocked by ``KNOCK_RAD``; the driver publishes
another drive of the same robot on /odom, /scan and /scan_rear. One drive serves every
assertion: a DiagnosticStatus per laser, the front laser OK and the rear one's alarm logged
once naming it, ``~/drift/<frame>`` per laser (``~/drift`` the first's), ~/accept refused,
~/reset clearing both.
"""
from __future__ import annotations

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticStatus
from rcl_interfaces.msg import Log
from ros_harness import Harness
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from odom_laser_calib.parameters import build_configs
from odom_laser_calib.ros.monitor_node import MonitorNode
from odom_laser_calib.session.bag import calibrate_bag, save_bag_outputs
from odom_laser_calib.sim import SimConfig, iter_events
from odom_laser_calib.sim.bag import write_sim_bag
from odom_laser_calib.sim.config import with_lasers
from odom_laser_calib.sim.node import StreamPublisher
from odom_laser_calib.sim.stream import generate

#: The reference's drive and the monitored drive [s].
REFERENCE_DRIVE_S, DRIVE_S = 90.0, 60.0
RATE = 8.0
#: Test blocks [s] and their fewest samples: several blocks in the drive.
BLOCK_S, MIN_BLOCK_SAMPLES = 10.0, 5
#: Seconds to wait for the node to finish the queued keyframes after playback.
SETTLE_S = 30.0
FRAMES = ('laser', 'laser_rear')
#: The reference's rear laser yaw is knocked by this [rad] (2.3 design sizes of 0.25°: a
#: warning; a larger knock shows in the residuals and takes longer to be found).
KNOCK_RAD = 0.01
YAW = 5
CONFIG = with_lasers(SimConfig(seed=5), 2)


@pytest.fixture(scope='module')
def run(tmp_path_factory):
    """(harness, ~/drift/<frame> messages by frame, /rosout) after the drive; the node is
    still up."""
    tmp = tmp_path_factory.mktemp('monitor_lasers')
    reference_sim = with_lasers(SimConfig(seed=2), 2)
    bag = write_sim_bag(tmp / 'bag', iter_events(REFERENCE_DRIVE_S, reference_sim),
                        config=reference_sim).path
    calibration = calibrate_bag(bag, build_configs({'initial.laser_poses': [-0.2, 0.0, 3.1]}),
                                scan_topic=['/scan', '/scan_rear'])
    reference = save_bag_outputs(tmp / 'out', calibration)['calibration']
    doc = yaml.safe_load(reference.read_text())
    doc['lasers'][FRAMES[1]]['laser_yaw'] += KNOCK_RAD
    reference.write_text(yaml.safe_dump(doc, sort_keys=False))
    stream = generate(DRIVE_S, CONFIG)
    overrides = {'odometry.nominal_wheel_radius': stream.nominal['wheel_radius'],
                 'odometry.nominal_wheel_base': stream.nominal['wheel_base'],
                 'monitor.reference': str(reference), 'monitor.block': BLOCK_S,
                 'monitor.min_block_samples': MIN_BLOCK_SAMPLES,
                 'scan.topics': ['scan', 'scan_rear']}
    with Harness(overrides, node_class=MonitorNode,
                 wait_for=['/odom', '/scan', '/scan_rear']) as h:
        h.publisher = StreamPublisher(h.driver, odometry_source='odom', names=CONFIG)
        drift = {frame: h.subscribe(Float64MultiArray, f'{h.fqn}/drift/{frame}')
                 for frame in FRAMES}
        drift['first'] = h.subscribe(Float64MultiArray, f'{h.fqn}/drift')
        rosout = h.subscribe(Log, '/rosout', 100)
        h.play(stream, rate=RATE)
        h.session.pipeline.wait_idle(SETTLE_S)
        assert h.wait_for(lambda: all(s.state() is not None and s.state().blocks >= 2
                                      for s in h.session.sessions.values()), SETTLE_S), \
            {f: s.pending_samples() for f, s in h.session.sessions.items()}
        assert h.wait_for(lambda: h.session.sessions[FRAMES[1]].state().alarms, SETTLE_S)
        yield h, drift, rosout


def test_a_status_per_laser_with_its_own_scan_topic(run):
    h, _, _ = run
    h.received['diagnostics'].clear()
    names = [f'{h.fqn}: drift monitor {frame}' for frame in FRAMES]
    assert h.wait_for(lambda: all(h.status(n) is not None for n in names), 5.0)
    for name, topic, level in zip(names, ('scan', 'scan_rear'),
                                  (DiagnosticStatus.OK, DiagnosticStatus.WARN)):
        status = h.status(name)
        assert status.level == level, status.message
        values = {kv.key: kv.value for kv in status.values}
        inputs = {k for k in values if k.startswith('input_')}
        assert inputs == {'input_odometry', f'input_scan.{topic}'}, values
    assert 'laser yaw' in status.message, status.message  # the rear laser's
    assert h.status(f'{h.fqn}: drift monitor') is None


def test_each_laser_s_drift_on_its_topic_and_the_first_s_on_drift(run):
    h, drift, _ = run
    alarms = {FRAMES[0]: np.zeros(6), FRAMES[1]: -np.eye(6)[YAW]}  # the rear laser's yaw only
    for frame in FRAMES:
        state = h.session.sessions[frame].state()
        assert h.wait_for(lambda: drift[frame] and np.array_equal(
            [p.change for p in state.parameters], drift[frame][-1].data[:6]), 5.0), frame
        np.testing.assert_array_equal(np.array(drift[frame][-1].data).reshape(4, 6)[3],
                                      alarms[frame])
    assert drift['first'][-1].data == drift[FRAMES[0]][-1].data


def test_the_alarm_is_logged_once_naming_the_laser(run):
    h, _, rosout = run
    logged = [m.msg for m in list(rosout) if m.level == Log.WARN and 'laser yaw' in m.msg]
    assert len(logged) == 1 and logged[0].startswith(f'laser {FRAMES[1]}: '), logged


def test_accept_is_refused_and_reset_clears_every_laser(run):
    h, drift, _ = run
    response = h.call('accept', Trigger, Trigger.Request())
    assert not response.success and 'recalibrate with calibration_node' in response.message
    assert h.reset().success
    assert all(s.state() is None for s in h.session.sessions.values())
    for frame in FRAMES:
        assert h.wait_for(lambda: np.all(np.isnan(drift[frame][-1].data)), 5.0), frame

"""The drift monitor of several lasers (session/monitor.py's MonitorSet) over a simulated
drive with a front and a rear laser: the reference is that drive calibrated jointly (as
``odom-laser-calib bag`` with two scan topics saves it); the bag's messages are fed to the
set as the node's inputs hand them on (each scan with its topic). Against that reference no
laser raises an alarm; with the rear laser's yaw knocked in it, the rear laser alone does.
The same drive and reference as test/cli/test_lasers_cli.py's monitor test."""
from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from odom_laser_calib.io.bag import InputBag
from odom_laser_calib.io.reference_file import read_reference
from odom_laser_calib.parameters import build_configs, build_monitor_configs
from odom_laser_calib.session.bag import calibrate_bag, save_bag_outputs
from odom_laser_calib.pipeline.lasers import same_topic
from odom_laser_calib.session.monitor import MonitorSet
from odom_laser_calib.session.status import OK
from odom_laser_calib.sim import SimConfig, iter_events
from odom_laser_calib.sim.bag import write_sim_bag
from odom_laser_calib.sim.config import with_lasers

DRIVE_S = 150.0
TOPICS = ['/scan', '/scan_rear']
FRONT, REAR = 'laser', 'laser_rear'
#: The knocked reference's rear laser yaw [rad] (about 0.6°, many σ).
KNOCK_RAD = 0.01
#: Blocks short enough for five in the drive.
MONITOR = {'monitor.block': 25.0, 'monitor.min_block_samples': 5}
#: Fewest blocks each laser's test must have run.
MIN_BLOCKS = 4


@pytest.fixture(scope='module')
def drive(tmp_path_factory):
    """(the bag, the saved calibration.yaml of its joint calibration)."""
    tmp = tmp_path_factory.mktemp('monitor_lasers')
    config = with_lasers(SimConfig(seed=2), 2)
    bag = write_sim_bag(tmp / 'bag', iter_events(DRIVE_S, config), config=config).path
    run = calibrate_bag(bag, build_configs({'initial.laser_poses': [-0.2, 0.0, 3.1]}),
                        scan_topic=TOPICS)
    return bag, save_bag_outputs(tmp / 'out', run)['calibration']


def _monitor(bag: Path, reference: Path, topics=('scan', 'scan_rear')) -> MonitorSet:
    """The set over the bag, its topics configured as the node's relative names."""
    configs, monitor = build_monitor_configs(MONITOR)
    _, doc = read_reference(reference)
    watched = MonitorSet(configs, monitor, doc, reference, topics=topics, threaded=False)
    with InputBag(bag, joint_states=False, scan_topic=TOPICS) as messages:
        for topic, msg in messages.messages():
            problem = watched.add_odometry_message(msg)[0] if topic == '/odom' else \
                watched.add_scan_message(msg, topic)
            assert not problem.startswith('scan from'), problem
    return watched


def test_no_laser_drifts_against_the_drive_s_own_calibration(drive) -> None:
    watched = _monitor(*drive)
    assert list(watched.sessions) == [FRONT, REAR]
    for frame, session in watched.sessions.items():
        state = session.state()
        assert state is not None and state.blocks >= MIN_BLOCKS, frame
        assert not state.alarms, (frame, state.alarms)
        assert session.report().level == OK, frame
    received = watched.pipeline.received_counts()
    assert received['scan'] == sum(s.pipeline.received_counts()['scan']
                                   for s in watched.sessions.values())
    assert received['odometry'] == watched.sessions[REAR].pipeline.received_counts()['odometry']


def test_a_knocked_rear_laser_alarms_alone(drive, tmp_path) -> None:
    bag, reference = drive
    doc = yaml.safe_load(reference.read_text())
    doc['lasers'][REAR]['laser_yaw'] += KNOCK_RAD
    knocked = tmp_path / 'calibration.yaml'
    knocked.write_text(yaml.safe_dump(doc, sort_keys=False))
    states = _monitor(bag, knocked).states()
    assert not states[FRONT].alarms, states[FRONT].alarms
    assert [a.name for a in states[REAR].alarms] == ['laser_yaw']
    assert states[REAR].parameters[5].alarm.sign == -1  # the robot's yaw is below the reference's


def test_topics_that_do_not_fit_the_reference_are_refused_by_name(drive, tmp_path) -> None:
    _, reference = drive
    configs, monitor = build_monitor_configs(MONITOR)
    _, doc = read_reference(reference)
    with pytest.raises(ValueError, match=r'no calibrated laser on scan_side \(scan topics '
                                         r'scan, scan_side; its lasers: laser on /scan, '
                                         r'laser_rear on /scan_rear\)'):
        MonitorSet(configs, monitor, doc, reference, topics=['scan', 'scan_side'], threaded=False)
    one = {k: v for k, v in doc.items() if k not in ('lasers', 'relative_poses',
                                                      'joint_covariance')}
    with pytest.raises(ValueError, match=r'scan topics scan, scan_rear are 2 lasers, but '
                                         r'\S+ calibrates one'):
        MonitorSet(configs, monitor, one, tmp_path / 'one.yaml', topics=['scan', 'scan_rear'],
                   threaded=False)


def test_same_topic_strips_the_slash_and_matches_under_a_namespace() -> None:
    assert same_topic('/scan', 'scan') and same_topic('/robot1/scan', 'scan')
    assert same_topic('scan', '/robot1/scan')
    assert not same_topic('/scan_rear', 'scan') and not same_topic('/rear/scan2', 'scan')

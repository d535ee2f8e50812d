"""The drift monitor's session (session/monitor.py) over a simulated navigation drive: its
status against a right and a wrong reference, accepting a new calibration set, and the
reference file's errors."""
from __future__ import annotations

import dataclasses
import errno
import math
import os
import re
import threading

import numpy as np
import pytest
import yaml

from odom_laser_calib.config import MonitorConfig
from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.io import reference_file
from odom_laser_calib.io.reference_file import (
    MAX_REFERENCE_BYTES,
    ReferenceFileError,
    read_reference,
)
from odom_laser_calib.parameters import build_configs
from odom_laser_calib.session.monitor import MonitorSession, monitor_configs
from odom_laser_calib.session.status import ERROR, OK
from odom_laser_calib.sim.config import SimConfig
from odom_laser_calib.sim.stream import OdomEvent, ScanEvent, iter_events
from sim_feed import odometry_message, scan_message

DRIVE_S = 240.0
SIM = SimConfig(seed=4, driver='navigation')
TRUTH = np.array([SIM.truth()[n] for n in PARAM_NAMES])
#: The reference's σ per parameter [m, m, m, m, m, rad]: a good calibration.
REFERENCE_STD = np.array([5e-5, 5e-5, 3e-4, 1e-3, 1e-3, math.radians(0.05)])
#: Blocks short enough that a 4-minute drive has several.
MONITOR = MonitorConfig(block_s=20.0, min_block_samples=5)
#: The wrong reference's laser yaw error [rad].
YAW_ERROR_RAD = math.radians(2.0)
#: The drift estimate is within this many σ of the truth.
Z_TOLERANCE = 4.0


#: The simulator's noise level (σ_x, σ_y [m], σ_θ [rad]) as a calibration of it finds it.
SIM_NOISE_STD = (1.2e-3, 1.15e-3, 3.2e-4)
#: Another robot's reference: the wheel radii this many times the truth.
OTHER_ROBOT_RADIUS_FACTOR = 2.0
#: How long a threaded session may take to answer an accept [s].
ANSWER_TIMEOUT_S = 30.0


def _document(params: np.ndarray, noise: tuple[float, float, float] | None = None) -> dict:
    doc = {n: float(v) for n, v in zip(PARAM_NAMES, params)}
    doc['covariance'] = np.diag(REFERENCE_STD ** 2).tolist()
    doc['save_id'] = '20261201T100000Z-abcdef'
    doc['frames'] = {'base': 'base_link', 'laser': 'laser'}
    doc['nominal'] = {'wheel_radius': SIM.nominal_wheel_radius_m,
                      'wheel_base': SIM.nominal_wheel_base_m}
    if noise is not None:
        doc['noise'] = dict(zip(('std_x', 'std_y', 'std_theta'), noise))
    return doc


def _write(path, params: np.ndarray, noise: tuple[float, float, float] | None = None):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(_document(params, noise)))
    return path


@pytest.fixture(scope='module')
def events():
    return list(iter_events(DRIVE_S, SIM))


def _monitor(events, path) -> MonitorSession:
    reference, doc = read_reference(path)
    session = MonitorSession(build_configs({}), MONITOR, reference, doc, threaded=False)
    for ev in events:
        if isinstance(ev, OdomEvent):
            session.pipeline.add_odometry_pose(ev.stamp_ns, ev.pose)
        elif isinstance(ev, ScanEvent):
            session.pipeline.add_scan(ev.scan)
    return session


@pytest.fixture(scope='module')
def right(events, tmp_path_factory):
    path = _write(tmp_path_factory.mktemp('right') / 'calibration.yaml', TRUTH)
    return _monitor(events, path)


@pytest.fixture(scope='module')
def wrong(events, tmp_path_factory):
    params = TRUTH.copy()
    params[5] += YAW_ERROR_RAD
    path = _write(tmp_path_factory.mktemp('wrong') / 'cal' / 'calibration.yaml', params)
    return _monitor(events, path)


def test_the_right_reference_is_ok_and_the_drift_is_zero_within_sigma(right):
    state = right.state()
    assert state is not None and state.blocks >= 5 and not state.alarms
    for p in state.parameters:
        assert abs(p.change) < Z_TOLERANCE * p.std, (p.name, p.change / p.std)
    report = right.report()
    assert report.level == OK and report.state == 'monitoring'
    assert '2026-12-01 10:00 UTC' in report.summary


def test_a_wrong_laser_yaw_is_found_named_and_measured(wrong):
    state = wrong.state()
    assert [a.name for a in state.alarms] == ['laser_yaw']
    yaw = state.parameters[5]
    assert yaw.alarm.sign == -1
    assert abs(yaw.change + YAW_ERROR_RAD) < Z_TOLERANCE * yaw.std
    report = wrong.report()
    # 2° is eight design sizes: beyond error_factor (4), an ERROR.
    assert report.level == ERROR and report.state == 'drift'
    said = re.search(r'laser yaw ([-+]\d+\.\d+)° since', report.summary)
    assert said and abs(math.radians(float(said.group(1))) + YAW_ERROR_RAD) < \
        Z_TOLERANCE * yaw.std, report.summary
    assert 'mount' in report.summary
    assert 'calibration of 2026-12-01 10:00 UTC' in report.summary


def test_accepting_writes_a_new_set_and_keeps_the_old(wrong):
    old = wrong.reference
    before = open(old.source).read()
    answer = wrong.accept()
    assert answer.success, answer.message
    assert open(old.source).read() == before
    assert str(answer.path.parent.parent) == os.path.dirname(old.source)
    new, doc = read_reference(answer.path)
    assert abs(new.params[5] - TRUTH[5]) < Z_TOLERANCE * math.sqrt(new.covariance[5, 5])
    assert doc['monitor']['previous']['file'] == old.source
    assert wrong.reference.source == str(answer.path)
    # The set is its file alone, and nothing is left beside it (written aside, renamed).
    assert os.listdir(answer.path.parent) == ['calibration.yaml']
    assert not [n for n in os.listdir(answer.path.parent.parent) if n.endswith('.tmp')]
    assert wrong.state() is None  # monitoring afresh against the new set
    assert 'last_accepted' in dict(wrong.report().values)


def test_accepting_before_a_block_or_into_an_unwritable_place_fails_and_goes_on(
        right, tmp_path):
    fresh = MonitorSession(build_configs({}), MONITOR, right.reference, threaded=False)
    answer = fresh.accept()
    assert not answer.success and 'no block' in answer.message
    blocked = tmp_path / 'file'
    blocked.write_text('x')
    stuck = MonitorSession(build_configs({}), MonitorConfig(
        block_s=20.0, min_block_samples=5, output_directory=str(blocked / 'sub')),
        right.reference, threaded=False)
    stuck._drift = right._drift  # the state of the drive, without driving it again
    answer = stuck.accept()
    assert not answer.success and 'still monitoring' in answer.message
    assert stuck.state() is not None and stuck.reference is right.reference


def _stuck_with(drift_of: MonitorSession, directory, *, threaded: bool = False
                ) -> MonitorSession:
    """A session writing into ``directory`` with the drift state of ``drift_of``, without
    driving again."""
    session = MonitorSession(build_configs({}), dataclasses.replace(
        MONITOR, output_directory=str(directory)), drift_of.reference, threaded=threaded)
    session._drift = drift_of._drift
    return session


def test_a_failed_write_leaves_no_set_directory_and_goes_on(right, tmp_path, monkeypatch):
    def full_disk(document):
        raise OSError(errno.ENOSPC, 'No space left on device')

    monkeypatch.setattr(reference_file, 'calibration_yaml', full_disk)
    session = _stuck_with(right, tmp_path / 'out')
    answer = session.accept()
    assert not answer.success and 'No space left on device' in answer.message, answer.message
    assert '\n' not in answer.message and 'still monitoring' in answer.message
    assert os.listdir(tmp_path / 'out') == []
    assert session.reference is right.reference


def test_accept_runs_in_the_session_s_thread_without_the_drift_lock(right, tmp_path,
                                                                    monkeypatch):
    """~/accept is off the executor: queued, written in the session's thread while the
    worker could still take the drift lock, answered through ``done``."""
    session = _stuck_with(right, tmp_path, threaded=True)
    seen = {}
    write = reference_file.calibration_yaml

    def watched(document):
        seen['writer'] = threading.current_thread().name
        seen['lock_free'] = session._drift_lock.acquire(blocking=False)
        if seen['lock_free']:
            session._drift_lock.release()
        return write(document)

    monkeypatch.setattr(reference_file, 'calibration_yaml', watched)
    answered = threading.Event()
    results = []
    try:
        session.request_accept(lambda result: (results.append(result), answered.set()))
        assert answered.wait(ANSWER_TIMEOUT_S)
    finally:
        session.stop()
    assert results[0].success, results[0].message
    assert seen == {'writer': 'odom_laser_calib_monitor_session', 'lock_free': True}
    assert session.reference.source == str(results[0].path)


def test_accept_is_refused_while_the_samples_do_not_fit(events, tmp_path):
    """Another robot's reference (radii ×2): not_fitting, and ~/accept writes nothing."""
    params = TRUTH.copy()
    params[:2] *= OTHER_ROBOT_RADIUS_FACTOR
    path = _write(tmp_path / 'other' / 'calibration.yaml', params, noise=SIM_NOISE_STD)
    session = _monitor(events, path)
    report = session.report()
    assert (report.level, report.state) == (ERROR, 'not_fitting'), report.summary
    answer = session.accept()
    assert not answer.success and 'do not fit the calibration' in answer.message
    assert 'still monitoring' in answer.message and '\n' not in answer.message
    assert os.listdir(path.parent) == ['calibration.yaml'] and not session.accepted


def test_the_monitor_takes_the_reference_s_time_offset_and_nominal_values(right):
    reference, doc = right.reference, {'nominal': {'wheel_radius': 0.07, 'wheel_base': 0.5}}
    configs = monitor_configs(build_configs({}), reference, doc)
    assert configs['time_offset'].estimate is False
    assert configs['time_offset'].initial_s == reference.time_offset_s
    assert configs['odometry'].nominal_wheel_radius_m == 0.07
    assert configs['odometry'].nominal_wheel_base_m == 0.5


@pytest.mark.parametrize('content, words', [
    (None, 'cannot read'),
    ('a: [', 'not valid YAML'),
    ('- 1\n- 2\n', 'not a calibration.yaml'),
    ('wheel_radius_left: 0.05\n', 'wheel_radius_right'),
])
def test_a_bad_reference_file_says_what_is_wrong(tmp_path, content, words):
    path = tmp_path / 'calibration.yaml'
    if content is not None:
        path.write_text(content)
    with pytest.raises(ReferenceFileError, match=words):
        read_reference(path)


def test_a_reference_with_a_negative_radius_or_a_bad_covariance_is_refused(tmp_path):
    doc = _document(TRUTH)
    doc['wheel_radius_left'] = -0.05
    (tmp_path / 'calibration.yaml').write_text(yaml.safe_dump(doc))
    with pytest.raises(ReferenceFileError, match='positive'):
        read_reference(tmp_path)  # a directory: its calibration.yaml
    doc = _document(TRUTH)
    doc['covariance'] = [[1.0, 2.0]]
    (tmp_path / 'calibration.yaml').write_text(yaml.safe_dump(doc))
    with pytest.raises(ReferenceFileError, match='6x6'):
        read_reference(tmp_path)


def _indefinite() -> list:
    cov = np.diag(REFERENCE_STD ** 2)
    cov[0, 1] = cov[1, 0] = 1e-6  # |off-diagonal| far above the diagonals' product
    return cov.tolist()


def _asymmetric() -> list:
    cov = np.diag(REFERENCE_STD ** 2)
    cov[3, 4] = 1e-7
    return cov.tolist()


def _negative_diagonal() -> list:
    cov = np.diag(REFERENCE_STD ** 2)
    cov[2, 2] = -1e-8
    return cov.tolist()


@pytest.mark.parametrize('change, words', [
    ({'covariance': _indefinite()}, 'not positive semi-definite'),
    ({'covariance': _asymmetric()}, 'not symmetric'),
    ({'covariance': np.zeros((6, 6)).tolist()}, 'all zeros'),
    ({'covariance': _negative_diagonal()}, 'negative diagonal'),
    ({'std': {'laser_x': float('nan')}}, 'std.laser_x is nan'),
    ({'std': {'wheel_base': -1e-3}}, 'std.wheel_base is -0.001, not >= 0'),
    ({'laser_yaw': 100.0}, r'laser_yaw is 100 rad, outside \[-pi, pi\]'),
    ({'time_offset': {'value': 1e9}}, 'time_offset.value is 1e\\+09 s, beyond 10 s'),
    ({'time_offset': {'value': 'soon'}}, "time_offset.value is 'soon'"),
    ({'nominal': {'wheel_radius': -0.05, 'wheel_base': 0.3}}, 'nominal.wheel_radius is -0.05'),
    ({'nominal': {'wheel_base': 0.3}}, 'nominal.wheel_radius is None'),
    ({'nominal': None}, 'nominal.wheel_radius is None'),
])
def test_a_reference_with_impossible_values_is_refused_in_one_line(tmp_path, change, words):
    doc = {**_document(TRUTH), **change}
    path = tmp_path / 'calibration.yaml'
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ReferenceFileError, match=words) as raised:
        read_reference(path)
    assert '\n' not in str(raised.value) and str(path) in str(raised.value)


def test_a_reference_over_the_size_limit_is_refused_before_it_is_parsed(tmp_path):
    path = tmp_path / 'calibration.yaml'
    text = yaml.safe_dump(_document(TRUTH))
    path.write_text(text + '#' * (MAX_REFERENCE_BYTES - len(text)))
    assert read_reference(path)[0].params.tolist() == pytest.approx(TRUTH.tolist())
    path.write_text(text + '#' * (MAX_REFERENCE_BYTES + 1 - len(text)))
    with pytest.raises(ReferenceFileError, match=r'MB, not a calibration.yaml'):
        read_reference(path)


def test_driving_again_at_old_stamps_starts_a_new_epoch_that_is_tested(events, right):
    """use_sim_time and a /clock that restarts: the same stamps come again with driving.
    The pipeline would drop it all as replayed while the status stayed "no change since";
    a new epoch starts instead, tested afresh, and the status says why."""
    reference, doc = read_reference(right.reference.source)
    session = MonitorSession(build_configs({}), MONITOR, reference, doc, threaded=False)
    first = None
    for drive in range(2):
        for ev in events:
            if isinstance(ev, OdomEvent):
                session.add_odometry_message(odometry_message(ev))
            elif isinstance(ev, ScanEvent):
                session.add_scan_message(scan_message(ev))
        if first is None:
            first = session.state()
            assert first is not None and session.restarts == 0
    again = session.state()
    assert session.restarts == 1 and again is not None and again is not first
    assert again.blocks >= first.blocks - 1, (again.blocks, first.blocks)
    assert session.pipeline.all_counts().get('samples_replayed', 0) == 0
    report = session.report()
    assert report.level == OK and report.state == 'monitoring', report.summary
    assert 'jumped back' in dict(report.values)['restarted']

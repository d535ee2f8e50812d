"""The drift monitor node over real rclpy and DDS, fed by the simulated robot.

The reference is a calibration.yaml as ~/save writes it: the simulator's truth (or the truth
with the laser yaw off by ``YAW_ERROR_RAD``) with a small covariance. A driver node publishes
the simulator's /odom and /scan; the test reads /diagnostics, ``~/drift`` and calls
``~/accept`` and ``~/reset``. Start-up refusals run the node as a process, as ``ros2 run``
does.
"""
from __future__ import annotations

import math
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import rclpy
import rclpy.executors
import yaml
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.context import Context
from rclpy.parameter import Parameter
from repo import ROOT
from ros_harness import DOMAIN_ID, Harness, node_process_env
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.io.calibration_file import calibration_yaml, parameter_document
from odom_laser_calib.parameters import MONITOR_PARAMETERS
from odom_laser_calib.ros import monitor_node
from odom_laser_calib.ros.monitor_node import MonitorNode, same_name_count
from odom_laser_calib.sim.config import SimConfig
from odom_laser_calib.sim.stream import generate

#: Test blocks [s] and their fewest samples: enough for a block's own fit (a 3° error is
#: taken for outliers at the reference).
BLOCK_S, MIN_BLOCK_SAMPLES = 10.0, 10
#: Simulated driving per run [s].
DRIVE_S = 90.0
#: Playback speed [× real time].
RATE = 8.0
#: The reference's laser yaw is the truth plus this [rad].
YAW_ERROR_RAD = math.radians(3.0)
#: The reference's σ (PARAM_NAMES order; m, rad): small, a long calibration's.
REFERENCE_STD = np.array([1e-4, 1e-4, 3e-4, 1e-3, 1e-3, math.radians(0.05)])
#: The honest scan-matching noise of the simulator (σ_x, σ_y [m], σ_θ [rad]).
REFERENCE_NOISE = (0.002, 0.002, 0.0004)
#: The yaw change the test is tuned to [rad]. The default 0.25° finds 3° only after about
#: 37 blocks here: the 3° error is in the residuals, so the noise level the monitor measures
#: is several times the honest one, and the test's sensitivity falls with its square.
DETECT_YAW_RAD = math.radians(2.0)
#: |z| of the yaw drift against the wrong reference at least (measured: 7).
Z_FOUND = 4.0
#: |z| of every observable parameter against the true reference at most.
Z_QUIET = 4.0
#: The accepted laser yaw within this of the truth [rad] (measured offline: 0.06°).
ACCEPTED_YAW_TOL_RAD = math.radians(0.3)
#: A monitor process imports numpy, scipy and cv2: slow on a loaded machine [s].
PROCESS_TIMEOUT_S = 120
#: Seconds to wait for the node to finish the queued keyframes after playback.
SETTLE_S = 30.0
YAW = PARAM_NAMES.index('laser_yaw')
#: The duplicate-name look-up after start-up in the test [s], and discovery's time on top [s].
DUPLICATE_CHECK_TEST_S = 1.0
DISCOVERY_S = 5.0


@pytest.fixture(scope='module')
def stream():
    return generate(DRIVE_S, SimConfig(seed=5))


def _truth(stream) -> np.ndarray:
    return np.array([stream.truth[n] for n in PARAM_NAMES])


def _write_reference(directory, stream, params) -> str:
    """A calibration.yaml as ~/save writes it (made 2026-12-01 10:00 UTC); its path."""
    doc = {'save_id': '20261201T100000Z-0a1b2c'}
    doc.update(parameter_document(
        params, np.diag(REFERENCE_STD ** 2), nominal_wheel_radius_m=stream.nominal['wheel_radius'],
        nominal_wheel_base_m=stream.nominal['wheel_base'], base_frame='base_link',
        laser_frame='laser', upside_down=False, samples_used=800, samples_rejected=10))
    doc['noise'] = dict(zip(('std_x', 'std_y', 'std_theta'), REFERENCE_NOISE), estimated=True)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / 'calibration.yaml'
    path.write_text(calibration_yaml(doc))
    return str(path)


def _overrides(stream, reference: str) -> dict:
    return {'odometry.nominal_wheel_radius': stream.nominal['wheel_radius'],
            'odometry.nominal_wheel_base': stream.nominal['wheel_base'],
            'monitor.reference': reference, 'monitor.block': BLOCK_S,
            'monitor.min_block_samples': MIN_BLOCK_SAMPLES,
            'monitor.detect.laser_yaw': DETECT_YAW_RAD}


class MonitorHarness(Harness):
    """The Harness with a MonitorNode; ``drift`` collects ``~/drift``."""

    def __init__(self, overrides: dict) -> None:
        super().__init__(overrides, node_class=MonitorNode)
        self.drift = self.subscribe(Float64MultiArray, f'{self.fqn}/drift')

    def monitor_status(self):
        return self.status(f'{self.fqn}: drift monitor')

    def drift_rows(self) -> np.ndarray | None:
        return np.array(self.drift[-1].data).reshape(4, 6) if self.drift else None


def _statuses(h: MonitorHarness) -> list:
    name = f'{h.fqn}: drift monitor'
    return [s for msg in list(h.received['diagnostics']) for s in msg.status if s.name == name]


def test_a_wrong_laser_yaw_is_found_named_and_accepted(tmp_path, stream, capfd):
    truth = _truth(stream)
    wrong = truth + np.eye(6)[YAW] * YAW_ERROR_RAD
    reference = _write_reference(tmp_path / 'calib', stream, wrong)
    before = open(reference, 'rb').read()
    with MonitorHarness(_overrides(stream, reference)) as h:
        h.play(stream, rate=RATE)

        def alarmed() -> bool:
            rows = h.drift_rows()
            return rows is not None and rows[3, YAW] != 0
        assert h.wait_for(alarmed, SETTLE_S), (h.drift_rows(), h.monitor_status())
        rows = h.drift_rows()
        layout = h.drift[-1].layout
        assert [(d.label, d.size, d.stride) for d in layout.dim] == \
            [('change,std,z,alarm', 4, 24), (','.join(PARAM_NAMES), 6, 6)]
        # The reference is 3° above the truth: the robot's yaw is below it.
        assert rows[3, YAW] == -1 and rows[2, YAW] < -Z_FOUND, rows
        assert rows[0, YAW] == pytest.approx(-YAW_ERROR_RAD, abs=ACCEPTED_YAW_TOL_RAD)
        assert np.all(rows[3, np.arange(6) != YAW] == 0), rows  # nothing else moved

        assert h.wait_for(lambda: (s := h.monitor_status()) is not None
                          and s.level >= DiagnosticStatus.WARN
                          and 'laser yaw' in s.message, 5.0), h.monitor_status()
        status = h.monitor_status()
        assert re.search(r'laser yaw -\d\.\d\d° since the calibration of 2026-12-01 10:00 UTC',
                         status.message), status.message
        values = {kv.key: kv.value for kv in status.values}
        assert values['state'] == 'drift' and values['laser_yaw'].endswith('CHANGED')

        response = h.call('accept', Trigger, Trigger.Request())
        assert response.success, response.message
        path = re.match(r'wrote (\S+/calibration\.yaml) ', response.message).group(1)
        assert re.fullmatch(rf'{tmp_path}/calib/\d{{8}}T\d{{6}}Z-\w+/calibration\.yaml', path)
        accepted = yaml.safe_load(open(path))
        assert abs(accepted['laser_yaw'] - truth[YAW]) < ACCEPTED_YAW_TOL_RAD, \
            math.degrees(accepted['laser_yaw'] - truth[YAW])
        assert open(reference, 'rb').read() == before  # the old set is kept as it was
        # Monitoring against the accepted set: no block of it yet, ~/drift all NaN.
        assert h.wait_for(lambda: np.all(np.isnan(h.drift_rows())), 5.0)
        assert h.wait_for(lambda: {kv.key: kv.value for kv in h.monitor_status().values}
                          .get('reference') == path, 5.0)
    logged = [line for line in capfd.readouterr().err.splitlines()
              if 'WARN' in line and 'the laser mount turned?' in line]
    assert len(logged) == 1, logged  # one warning for the one alarm


def test_a_true_reference_stays_ok_and_reset_starts_afresh(tmp_path, stream):
    reference = _write_reference(tmp_path / 'calib', stream, _truth(stream))
    with MonitorHarness(_overrides(stream, reference)) as h:
        h.play(stream, rate=RATE)
        assert h.wait_for(lambda: h.node.session.state() is not None
                          and h.node.session.state().blocks >= 5, SETTLE_S)
        h.node.session.pipeline.wait_idle(SETTLE_S)
        assert not any(s.level == DiagnosticStatus.ERROR or 'CHANGED' in str(s.values)
                       for s in _statuses(h))  # over the whole drive
        h.received['diagnostics'].clear()
        assert h.wait_for(lambda: h.monitor_status() is not None, 5.0)
        status = h.monitor_status()
        assert status.level == DiagnosticStatus.OK, status.message
        assert status.message.startswith('no change since the calibration of 2026-12-01')
        state = h.node.session.state()
        assert not state.alarms
        for p in state.parameters:
            assert not p.observable or abs(p.z) < Z_QUIET, p
        assert h.wait_for(lambda: h.drift_rows() is not None, 5.0)
        assert np.all(h.drift_rows()[3] == 0)

        response = h.reset()
        assert response.success and reference in response.message
        assert h.node.session.state() is None
        assert h.wait_for(lambda: np.all(np.isnan(h.drift_rows())), 5.0)


def _monitor(tmp_path, **overrides) -> tuple[MonitorNode, Context]:
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID)
    try:
        return MonitorNode(context=context, parameter_overrides=[
            Parameter(k, value=v) for k, v in overrides.items()]), context
    except Exception:
        rclpy.try_shutdown(context=context)
        raise


def test_parameters_have_descriptors_and_the_calibration_ones_are_ignored(tmp_path, stream,
                                                                          capfd):
    reference = _write_reference(tmp_path / 'calib', stream, _truth(stream))
    node, context = _monitor(tmp_path, **{'monitor.reference': reference,
                                          'estimator.update_period': 2.0,
                                          'calibration.samples': 812})
    try:
        for name, unit, lo, hi in (('monitor.block', '[s]', 5.0, 3600.0),
                                   ('monitor.detect.laser_yaw', '[rad]', 1e-5, 1.0),
                                   ('monitor.false_alarms_per_hour', '[1/h]', 1e-6, 10.0)):
            d = node.describe_parameter(name)
            assert unit in d.description and d.read_only, (name, d)
            assert (d.floating_point_range[0].from_value,
                    d.floating_point_range[0].to_value) == (lo, hi), name
        d = node.describe_parameter('monitor.min_block_samples')
        assert '[samples]' in d.description and d.integer_range[0].from_value == 3
        assert node.get_parameter('monitor.reference').value == reference
        assert not node.has_parameter('estimator.update_period')
        assert {p.name for p in MONITOR_PARAMETERS} <= set(node.list_parameters([], 0).names)
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    assert 'ignored 2 parameters the calibration node uses' in capfd.readouterr().err
    with pytest.raises(ValueError, match=r'monitor\.blok \(did you mean monitor\.block.*'
                                         r'monitor_node --help'):
        _monitor(tmp_path, **{'monitor.reference': reference, 'monitor.blok': 5.0})


def _start(home, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, '-m', 'odom_laser_calib.ros.monitor_node', *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                            env=node_process_env(home))


def test_start_up_without_a_usable_reference_exits_2_saying_what_to_give(tmp_path):
    """As ros2 run starts it: no monitor.reference, one that cannot be read, one that is not
    a calibration (started together: each process takes seconds to import)."""
    (tmp_path / 'params.yaml').write_text('/**:\n  ros__parameters:\n    a: 1\n')
    cases = {"monitor.reference is ''": (), 'cannot read': ('-p', f'monitor.reference:={tmp_path}/none.yaml'),
             'wheel_radius_left is None': ('-p', f'monitor.reference:={tmp_path}/params.yaml')}
    procs = {says: _start(tmp_path, '--ros-args', *args) for says, args in cases.items()}
    procs['usage'] = _start(tmp_path, '--help')
    for says, proc in procs.items():
        out, err = proc.communicate(timeout=PROCESS_TIMEOUT_S)
        if says == 'usage':
            assert proc.returncode == 0 and out.startswith(
                'usage: ros2 run odom_laser_calib monitor_node'), (out, err)
            assert all(f'  {p.name} = ' in out for p in MONITOR_PARAMETERS)
            continue
        assert proc.returncode == 2, (says, out, err)
        lines = [line for line in err.splitlines() if 'monitor.reference' in line]
        assert len(lines) == 1 and 'Traceback' not in err, (says, err)
        assert says in lines[0] and "'odom-laser-calib bag' wrote" in lines[0], lines
        assert 'bad parameters: monitor.reference' in lines[0], lines


def test_sigint_and_sigterm_end_a_running_monitor_cleanly(tmp_path, stream):
    reference = _write_reference(tmp_path / 'calib', stream, _truth(stream))
    procs = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        log = open(tmp_path / f'{sig.name}.log', 'w+')
        procs[sig] = (log, subprocess.Popen(
            [sys.executable, '-m', 'odom_laser_calib.ros.monitor_node', '--ros-args',
             '-r', f'__node:=monitor_{sig.name.lower()}', '-p', f'monitor.reference:={reference}'],
            stdout=log, stderr=subprocess.STDOUT, text=True, cwd=ROOT,
            env=node_process_env(tmp_path)))
    deadline = time.monotonic() + PROCESS_TIMEOUT_S
    for sig, (log, proc) in procs.items():
        while 'monitoring against' not in (tmp_path / f'{sig.name}.log').read_text():
            assert proc.poll() is None and time.monotonic() < deadline, \
                (tmp_path / f'{sig.name}.log').read_text()
            time.sleep(0.1)
        proc.send_signal(sig)
    for sig, (log, proc) in procs.items():
        try:
            status = proc.wait(timeout=PROCESS_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            raise
        log.close()
        out = (tmp_path / f'{sig.name}.log').read_text()
        assert status == 0 and 'Traceback' not in out, (sig, status, out)


def test_same_name_count_matches_name_and_namespace():
    graph = [('odom_laser_calib_monitor', '/'), ('odom_laser_calib_monitor', '/'),
             ('odom_laser_calib_monitor', '/robot2'), ('calibration_node', '/')]
    assert same_name_count(graph, 'odom_laser_calib_monitor', '/') == 2
    assert same_name_count(graph, 'odom_laser_calib_monitor', '/robot2') == 1
    assert same_name_count(graph, 'other', '/') == 0


def test_two_monitors_with_one_name_warn_at_start_up(tmp_path, stream, monkeypatch, capfd):
    """Over DDS, two real nodes of one name in one process: each finds the other."""
    monkeypatch.setattr(monitor_node, 'DUPLICATE_CHECK_S', DUPLICATE_CHECK_TEST_S)
    reference = _write_reference(tmp_path / 'calib', stream, _truth(stream))
    first, context = _monitor(tmp_path, **{'monitor.reference': reference})
    second = MonitorNode(context=context, parameter_overrides=[
        Parameter('monitor.reference', value=reference)])
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    try:
        for node in (first, second):
            executor.add_node(node)
        deadline = time.monotonic() + DUPLICATE_CHECK_TEST_S + DISCOVERY_S
        while time.monotonic() < deadline and not (first.same_name_nodes and
                                                   second.same_name_nodes):
            executor.spin_once(timeout_sec=0.1)
        assert (first.same_name_nodes, second.same_name_nodes) == (2, 2)
    finally:
        executor.shutdown()
        for node in (first, second):
            node.destroy_node()
        rclpy.try_shutdown(context=context)
    assert '2 nodes are named /odom_laser_calib_monitor' in capfd.readouterr().err

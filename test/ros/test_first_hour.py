"""Issue 17, a new user's first hour with the ros2 CLI, over real rclpy and DDS: no parameter
and no save kills the node; a failed ~/save answers what to do and the diagnostics show the
freeze state it found (the session's saves, failed and not: test/session/test_live_save.py;
~/reset and a late /tf_static subscriber: test_user_experience.py); convergence.min_samples
applies while running; the calibration.* results are described and refused as results; the
node uses only public rclpy API."""
from __future__ import annotations

import ast
import inspect
import math
import subprocess
import sys

import pytest
import rclpy
import rclpy.node
from rclpy.context import Context
from rclpy.parameter import Parameter
from repo import ROOT
from ros_harness import DOMAIN_ID, Harness, node_overrides

import odom_laser_calib.ros.node_parameters as node_parameters
from odom_laser_calib.parameters import RESULT_PARAMETERS
from odom_laser_calib.ros.node import CalibrationNode
from odom_laser_calib.sim.config import SimConfig
from odom_laser_calib.sim.stream import generate

#: A directory name longer than any file system takes (NAME_MAX is 255) [characters].
LONG_NAME_CHARS = 300
#: A node process imports numpy, scipy and cv2: slow on a loaded machine [s].
PROCESS_TIMEOUT_S = 120
#: Drive of the tests that need samples [s of data], played at PLAY_RATE × real time.
DRIVE_S = 30.0
PLAY_RATE = 10.0
#: Fewest samples such a drive gives (about 40 on seed 5).
MIN_DRIVE_SAMPLES = 20
#: How long the diagnostics (twice a second) or a latched message may take to arrive [s].
WAIT_S = 10.0
#: Convergence targets that any estimate of the drive meets [m, rad].
LOOSE_TARGET = 1.0


@pytest.fixture(scope='module')
def stream():
    return generate(DRIVE_S, SimConfig(seed=5))


def _set(h: Harness, name: str, value):
    """(successful, reason) of setting one parameter through the parameter client."""
    assert h.params.wait_for_services(timeout_sec=10.0)
    response = h.wait(h.params.set_parameters([Parameter(name, value=value)]), 10.0)
    return response.results[0].successful, response.results[0].reason


def _fresh_values(h: Harness) -> dict[str, str]:
    """The diagnostics values of a status published after this call."""
    h.received['diagnostics'].clear()
    assert h.wait_for(lambda: h.status() is not None, WAIT_S)
    return h.values()


def _drive(h: Harness, stream) -> int:
    """Play the drive; returns the samples collected (waits for the ICP worker)."""
    h.play(stream, rate=PLAY_RATE)
    assert h.node.session.pipeline.wait_idle(WAIT_S)
    n = h.node.session.pipeline.status().n_samples
    assert n >= MIN_DRIVE_SAMPLES, n
    return n


# -- 1. output.directory: refused at set time and at start-up, never a dead node ------------
def test_a_too_long_output_directory_at_start_up_is_one_line_and_exit_2(tmp_path):
    long_dir = tmp_path / ('d' * LONG_NAME_CHARS)
    proc = subprocess.run(
        [sys.executable, '-m', 'odom_laser_calib.ros.node', '--ros-args', '-p',
         f'output.directory:={long_dir}'], capture_output=True, text=True,
        timeout=PROCESS_TIMEOUT_S, cwd=ROOT,
        env={'ROS_DOMAIN_ID': str(DOMAIN_ID), 'PATH': '/usr/bin:/bin',
             'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'HOME': str(tmp_path),
             'ROS_HOME': str(tmp_path / 'ros')})
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    assert 'Traceback' not in proc.stderr, proc.stderr
    errors = [line for line in proc.stderr.splitlines() if 'output.directory' in line]
    assert len(errors) == 1 and 'bad parameters' in errors[0], proc.stderr
    assert 'too long' in errors[0].lower(), errors[0]


def test_a_too_long_output_directory_in_a_params_file_is_a_value_error(tmp_path):
    params = tmp_path / 'params.yaml'
    params.write_text('/**:\n  ros__parameters:\n    output.directory: '
                      f"'{tmp_path / ('d' * LONG_NAME_CHARS)}'\n")
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID, args=['--ros-args', '--params-file',
                                                          str(params)])
    try:
        with pytest.raises(ValueError, match='output.directory') as raised:
            CalibrationNode(context=context)
        assert 'too long' in str(raised.value).lower()
    finally:
        rclpy.try_shutdown(context=context)


def test_unusable_output_directories_are_refused_at_run_time_and_the_node_lives_on(tmp_path):
    good = tmp_path / 'good'
    with Harness({'output.directory': str(good)}) as h:
        ok, reason = _set(h, 'output.directory', str(tmp_path / ('d' * LONG_NAME_CHARS)))
        assert not ok and 'output.directory' in reason and 'too long' in reason.lower(), reason
        ok, reason = _set(h, 'output.directory', '/proc/nonexistent/x')
        assert not ok and '/proc/nonexistent/x' in reason, reason
        assert h.get_parameters(['output.directory']) == {'output.directory': str(good)}
        assert _set(h, 'output.directory', str(tmp_path / 'other')) == (True, '')
        assert _fresh_values(h)['output_directory'] == str(tmp_path / 'other')


def test_a_check_failing_unexpectedly_refuses_the_value_and_the_node_lives_on(tmp_path,
                                                                              monkeypatch):
    def broken_check(directory, **kwargs):
        raise RuntimeError('unexpected in the check')

    with Harness({}) as h:
        monkeypatch.setattr(node_parameters, 'check_output_directory', broken_check)
        ok, reason = _set(h, 'output.directory', str(tmp_path / 'x'))
        assert not ok and 'RuntimeError: unexpected in the check' in reason, reason
        assert h.get_parameters(['output.directory']) == {'output.directory': ''}
        assert h.save().success is False  # still answering services


# -- 2. a failed ~/save restores the freeze state ----------------------------------------------
def test_a_failed_save_restores_the_freeze_state_it_found_and_says_what_to_do(tmp_path):
    with Harness({'output.directory': str(tmp_path)}) as h:
        response = h.save()  # no samples at all
        assert not response.success and 'motion samples' in response.message
        assert 'collects again' in response.message, response.message
        assert not h.node.session.pipeline.frozen
        assert _fresh_values(h)['state'] != 'frozen'

        assert h.freeze(True).success
        response = h.save()
        assert not response.success and 'stays frozen' in response.message, response.message
        assert '~/freeze false' in response.message
        assert h.node.session.pipeline.frozen
        assert _fresh_values(h)['state'] == 'frozen'


# -- 4. convergence.min_samples while running -----------------------------------------------
def test_convergence_min_samples_applies_while_running(tmp_path, stream):
    loose = {f'convergence.target_std.{n}': LOOSE_TARGET
             for n in ('wheel_radius', 'wheel_base', 'laser_position', 'laser_yaw')}
    with Harness(node_overrides(stream, tmp_path, **{'convergence.min_samples': 1000000},
                            **loose)) as h:
        _drive(h, stream)
        assert h.wait_for(lambda: 'convergence.min_samples' in h.values().get(
            'convergence', ''), WAIT_S), h.values()
        assert 'of the 1000000 convergence.min_samples' in h.values()['convergence']
        assert h.values()['state'] == 'estimating'
        assert _set(h, 'convergence.min_samples', 10) == (True, '')
        assert h.wait_for(lambda: h.values().get('state') == 'converged', WAIT_S), h.values()


# -- 5. public rclpy API: the results, unknown names -----------------------------------------
def test_results_are_described_as_read_only_results_and_refused_from_outside(tmp_path):
    names = [name for name, _ in RESULT_PARAMETERS]
    with Harness({'output.directory': str(tmp_path)}) as h:
        assert h.params.wait_for_services(timeout_sec=10.0)
        described = h.wait(h.params.describe_parameters(names), 10.0).descriptors
        for name, d in zip(names, described):
            assert d.name == name and '(read-only result, set by the node)' in d.description
            assert 'a result the node sets' in d.additional_constraints, d
        ok, reason = _set(h, 'calibration.wheel_base', 0.3)
        assert not ok and 'calibration.wheel_base' in reason and 'result' in reason, reason
        assert math.isnan(h.get_parameters(['calibration.wheel_base'])[
            'calibration.wheel_base'])


def _private_node_members() -> set[str]:
    """Names of rclpy.node.Node's private members: methods and instance attributes."""
    tree = ast.parse(inspect.getsource(rclpy.node))
    names = {n.attr for n in ast.walk(tree) if isinstance(n, ast.Attribute)
             and isinstance(n.value, ast.Name) and n.value.id == 'self'}
    names |= set(dir(rclpy.node.Node))
    return {n for n in names if n.startswith('_') and not n.endswith('__')}


def test_the_node_uses_no_private_member_of_rclpy_node():
    private = _private_node_members()
    assert {'_parameter_overrides', '_set_parameters_atomically_common'} <= private
    for path in sorted((ROOT / 'odom_laser_calib' / 'ros').glob('*.py')):
        tree = ast.parse(path.read_text())
        used = {(n.lineno, n.attr) for n in ast.walk(tree)
                if isinstance(n, ast.Attribute) and n.attr in private}
        used |= {(n.lineno, n.value) for n in ast.walk(tree)
                 if isinstance(n, ast.Constant) and n.value in private}
        assert not used, f'{path.name} uses private rclpy Node members {sorted(used)}'

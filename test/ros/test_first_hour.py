"""Issue 17, a new user's first hour with the ros2 CLI, over real rclpy and DDS: no parameter
and no save kills the node or loses samples; a failed ~/save restores the freeze state it
found and says what to do; ~/reset leaves no old transform for a late /tf_static
subscriber; convergence.min_samples applies while running; the calibration.* results are
described and refused as results; the node uses only public rclpy API."""
from __future__ import annotations

import ast
import errno
import inspect
import math
import subprocess
import sys

import pytest
import rclpy
import rclpy.node
import yaml
from geometry_msgs.msg import TransformStamped
from rclpy.context import Context
from rclpy.parameter import Parameter
from repo import ROOT
from ros_harness import DOMAIN_ID, LATCHED, Harness, node_overrides
from std_msgs.msg import Float64MultiArray

import odom_laser_calib.ros.node_parameters as node_parameters
import odom_laser_calib.ros.results as results_module
import odom_laser_calib.session.save as save_module
from odom_laser_calib.io.samples_file import read_samples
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
#: After a latched ~/calibration reached a late subscriber, how long its /tf_static
#: subscription (created with it) is given to receive an old transform [s].
LATE_TF_GRACE_S = 1.0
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
    assert h.node.session.wait_idle(WAIT_S)
    n = h.node.session.worker_status().n_samples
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


# -- 2. a failed ~/save restores the freeze state; no stale "saved" -------------------------
def test_a_failed_save_restores_the_freeze_state_it_found_and_says_what_to_do(tmp_path):
    with Harness({'output.directory': str(tmp_path)}) as h:
        response = h.save()  # no samples at all
        assert not response.success and 'motion samples' in response.message
        assert 'collects again' in response.message, response.message
        assert not h.node.session.frozen
        assert _fresh_values(h)['state'] != 'frozen'

        assert h.freeze(True).success
        response = h.save()
        assert not response.success and 'stays frozen' in response.message, response.message
        assert '~/freeze false' in response.message
        assert h.node.session.frozen
        assert _fresh_values(h)['state'] == 'frozen'


def test_a_save_failing_for_any_reason_keeps_collecting_and_the_samples(tmp_path, stream,
                                                                        monkeypatch):
    """A disk that fills up while saving (an OSError from inside the writer, which no check
    beforehand can see): the reply says so, the node collects again, the samples stay and a
    later ~/save writes them all. After a manual freeze the status says nothing of the old
    save but keeps last_save."""
    real_save = save_module.save_outputs

    def disk_full(*args, **kwargs):
        raise OSError(errno.ENOSPC, 'No space left on device')

    with Harness(node_overrides(stream, tmp_path / 'out')) as h:
        collected = _drive(h, stream)
        monkeypatch.setattr(save_module, 'save_outputs', disk_full)
        response = h.save()
        assert not response.success and 'No space left on device' in response.message
        assert f'{collected} samples are kept' in response.message, response.message
        assert 'collects again' in response.message, response.message
        assert not h.node.session.frozen
        assert h.node.session.worker_status().n_samples == collected

        monkeypatch.setattr(save_module, 'save_outputs', real_save)
        response = h.save()
        assert response.success, response.message
        samples, _ = read_samples(tmp_path / 'out' / 'samples.jsonl')
        assert len(samples) == collected
        assert yaml.safe_load(open(response.message))['samples_used'] <= collected
        assert _fresh_values(h)['advice'].startswith(f'saved {response.message}')

        assert h.freeze(False).success and h.freeze(True).success  # a freeze, not a save
        values = _fresh_values(h)
        assert values['state'] == 'frozen'
        assert 'saved' not in values['advice'], values['advice']
        assert values['last_save'] == response.message


# -- 3. ~/reset and /tf_static --------------------------------------------------------------
def _transform_stand_in(node, qos):
    """tf.publish_calibrated's publisher with geometry_msgs/TransformStamped in place of
    tf2_msgs/TFMessage (no wheel of tf2_msgs exists for this venv): what a late subscriber
    of the transient-local /tf_static gets does not depend on the type."""
    def first_transform(*, transforms):
        return transforms[0]
    return first_transform, node.create_publisher(TransformStamped, '/tf_static', qos)


def test_after_reset_a_late_tf_static_subscriber_gets_no_old_transform(tmp_path, stream,
                                                                       monkeypatch):
    monkeypatch.setattr(results_module, 'tf_static_publisher', _transform_stand_in)
    names = [name for name, _ in RESULT_PARAMETERS]
    with Harness(node_overrides(stream, tmp_path, **{'tf.publish_calibrated': True})) as h:
        _drive(h, stream)
        assert h.wait_for(lambda: h.received['calibration'] and
                          not math.isnan(h.received['calibration'][-1].data[0]), WAIT_S)
        early = h.subscribe(TransformStamped, '/tf_static')
        assert h.wait_for(lambda: early, WAIT_S), 'a late subscriber gets the estimate'
        assert early[-1].child_frame_id == 'laser_calibrated'
        estimate = h.get_parameters(names)
        assert estimate['calibration.wheel_base'] == pytest.approx(
            stream.truth['wheel_base'], abs=0.01)  # set by the node through public API

        assert h.reset().success
        late_tf = h.subscribe(TransformStamped, '/tf_static')
        late_calibration = h.subscribe(Float64MultiArray, f'{h.fqn}/calibration', LATCHED)
        assert h.wait_for(lambda: late_calibration, WAIT_S)
        assert all(math.isnan(v) for v in late_calibration[-1].data)
        h.wait_for(lambda: late_tf, LATE_TF_GRACE_S)
        assert late_tf == [], 'a late subscriber got the old calibrated transform'
        cleared = h.get_parameters(names)
        assert math.isnan(cleared['calibration.wheel_base']) and \
            cleared['calibration.samples'] == 0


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

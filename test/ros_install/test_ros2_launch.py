"""``ros2 launch odom_laser_calib calibration.launch.py`` as a user types it: ``--show-args``,
Ctrl-C (SIGINT to the launch's process group, as a terminal sends it) stops everything it
started, and ``rviz:=true`` on a robot without rviz2, or a wrong ``mode``, refuses before
starting anything.
Skipped unless a ROS 2 install with this package is sourced (``scripts/ros-check``)."""
from __future__ import annotations

import signal
import subprocess

import pytest
from ros_install.ros_cli import (
    STOP_TIMEOUT_S,
    Started,
    needs_ros_install,
    ros2,
    wait_for_services,
)

pytestmark = needs_ros_install

LAUNCH = ('ros2', 'launch', 'odom_laser_calib', 'calibration.launch.py')


def _rviz2_installed(env) -> bool:
    return ros2(env, 'pkg', 'prefix', 'rviz2', check=False).returncode == 0


def test_show_args_lists_every_argument(env, tmp_path):
    shown = subprocess.run([*LAUNCH, '--show-args'], capture_output=True, text=True, env=env,
                           timeout=60).stdout
    for name in ('mode', 'reference', 'namespace', 'node_name', 'params_file', 'odom_topic',
                 'scan_topic', 'joint_states_topic', 'use_sim_time', 'rviz'):
        assert f"'{name}':" in shown, shown


def test_ctrl_c_of_ros2_launch_stops_the_node_cleanly(env, tmp_path):
    launch = Started(env, [*LAUNCH, 'namespace:=/ctrl_c'], tmp_path, 'launch')
    try:
        wait_for_services(env, ['/ctrl_c/odom_laser_calib/save'], launch)
    except BaseException:
        launch.kill()
        raise
    status = launch.stop(signal.SIGINT, timeout_s=STOP_TIMEOUT_S)
    out = launch.output()
    assert status == 0, out[-3000:]
    assert 'Traceback' not in out and 'process has died' not in out, out[-3000:]


def test_rviz_true_without_rviz2_refuses_and_leaves_nothing_running(env, tmp_path):
    if _rviz2_installed(env):
        pytest.skip('rviz2 is installed here: the refusal is for robots without it')
    launch = Started(env, [*LAUNCH, 'namespace:=/no_rviz', 'rviz:=true'], tmp_path, 'launch')
    try:
        launch.proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        launch.kill()
        raise AssertionError('launch with rviz:=true and no rviz2 is still running:\n'
                             + launch.output()[-3000:])
    assert launch.proc.returncode != 0
    assert 'rviz2 is not installed' in launch.output(), launch.output()[-3000:]
    assert not launch.group_alive(), 'a process of the failed launch is still running'
    assert '/no_rviz/odom_laser_calib/save' not in ros2(env, 'service', 'list').stdout


@pytest.mark.parametrize('mode, says', [
    (('mode:=monitr',), "mode:='monitr': expected calibrate or monitor"),
    (('mode:=monitor',), 'mode:=monitor needs reference:=PATH')])
def test_a_wrong_mode_or_no_reference_refuses_and_leaves_nothing_running(env, tmp_path, mode,
                                                                         says):
    launch = Started(env, [*LAUNCH, 'namespace:=/bad_mode', *mode], tmp_path, 'launch')
    try:
        launch.proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        launch.kill()
        raise AssertionError(f'launch with {mode} is still running:\n'
                             + launch.output()[-3000:])
    assert launch.proc.returncode != 0
    assert says in launch.output(), launch.output()[-3000:]
    assert not launch.group_alive(), 'a process of the failed launch is still running'


def test_mode_monitor_starts_the_monitor_with_its_own_params_file(env, tmp_path):
    import numpy as np

    from odom_laser_calib.io.calibration_file import calibration_yaml, parameter_document

    doc = parameter_document(np.array([0.05, 0.05, 0.3, 0.1, 0.0, 0.0]), np.eye(6) * 1e-8,
                             nominal_wheel_radius_m=0.05, nominal_wheel_base_m=0.3,
                             base_frame='base_link', laser_frame='laser', upside_down=False,
                             samples_used=500, samples_rejected=0)
    reference = tmp_path / 'calibration.yaml'
    reference.write_text(calibration_yaml(doc))
    launch = Started(env, [*LAUNCH, 'namespace:=/mon', 'mode:=monitor',
                           f'reference:={reference}'], tmp_path, 'launch')
    try:
        wait_for_services(env, ['/mon/odom_laser_calib/accept', '/mon/odom_laser_calib/reset'],
                          launch)
        node = '/mon/odom_laser_calib'
        # config/monitor.yaml, not the calibration's: the monitor's keyframes.
        got = ros2(env, 'param', 'get', node, 'keyframes.min_translation').stdout
        assert '0.5' in got, got
        assert str(reference) in ros2(env, 'param', 'get', node, 'monitor.reference').stdout
        assert '/mon/odom_laser_calib/save' not in ros2(env, 'service', 'list').stdout
    except BaseException:
        launch.kill()
        raise
    status = launch.stop(signal.SIGINT, timeout_s=STOP_TIMEOUT_S)
    out = launch.output()
    assert status == 0, out[-3000:]
    assert 'Traceback' not in out, out[-3000:]

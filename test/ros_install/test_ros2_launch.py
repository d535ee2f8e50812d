"""``ros2 launch odom_laser_calib calibration.launch.py`` as a user types it: ``--show-args``,
Ctrl-C (SIGINT to the launch's process group, as a terminal sends it) stops everything it
started, and ``rviz:=true`` on a robot without rviz2 refuses before starting anything.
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
    for name in ('namespace', 'node_name', 'params_file', 'odom_topic', 'scan_topic',
                 'joint_states_topic', 'use_sim_time', 'rviz'):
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

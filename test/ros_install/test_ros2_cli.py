"""The node as a ROS user drives it with the real ``ros2`` command line: ``ros2 run`` with
remaps, ``ros2 param`` and ``ros2 service`` round trips, a restart from ``ros2 param dump``,
the calibrated transform on ``/tf_static`` after a simulated drive, and Ctrl-C / SIGTERM.
Skipped unless a ROS 2 install with this package is sourced (``scripts/ros-check``)."""
from __future__ import annotations

import math
import os
import signal

import yaml
from ros_install.ros_cli import (
    START_TIMEOUT_S,
    Started,
    needs_ros_install,
    ros2,
    wait_for_services,
    wait_until,
)

pytestmark = needs_ros_install

NS, NAME = '/check', 'calib'
NODE = f'{NS}/{NAME}'
#: The simulated robot's true laser pose (SimConfig defaults) and how close the live
#: estimate of a 60 s drive must be: well outside its 1σ of about 3 mm / 0.1°.
TRUE_LASER_XY_M, TRUE_LASER_YAW_RAD = (0.12, -0.04), math.radians(3.0)
TF_TOLERANCE_M, TF_TOLERANCE_RAD = 0.02, math.radians(1.0)


def _node(env, tmp_path, *params: str, name: str = 'node') -> Started:
    args = ['ros2', 'run', 'odom_laser_calib', 'calibration_node', '--ros-args',
            '-r', f'__ns:={NS}', '-r', f'__node:={NAME}',
            '-p', f'output.directory:={tmp_path / "out"}']
    for p in params:
        args += ['-p', p]
    return Started(env, args, tmp_path, name)


def _service_names(node: str) -> list[str]:
    return [f'{node}/{s}' for s in ('save', 'freeze', 'reset')]


def test_param_and_service_round_trips_and_restart_from_a_dump(env, tmp_path):
    node = _node(env, tmp_path, 'convergence.min_samples:=77')
    try:
        wait_for_services(env, _service_names(NODE), node)
        got = ros2(env, 'param', 'get', NODE, 'convergence.min_samples').stdout
        assert '77' in got, got
        # a parameter that can change while running, and one that cannot
        ok = ros2(env, 'param', 'set', NODE, 'output.save_implausible', 'true').stdout
        assert 'successful' in ok.lower(), ok
        refused = ros2(env, 'param', 'set', NODE, 'odometry.nominal_wheel_base', '0.5',
                       check=False)
        assert 'successful' not in refused.stdout.lower(), refused.stdout
        described = ros2(env, 'param', 'describe', NODE, 'odometry.nominal_wheel_base').stdout
        assert 'Description:' in described and 'm' in described, described
        result = ros2(env, 'param', 'describe', NODE, 'calibration.wheel_base').stdout
        assert 'read-only' in result.lower() or 'read only: true' in result.lower(), result
        # the services answer as std_srvs types
        frozen = ros2(env, 'service', 'call', f'{NODE}/freeze', 'std_srvs/srv/SetBool',
                      '{data: true}').stdout
        assert 'success=True' in frozen, frozen
        save = ros2(env, 'service', 'call', f'{NODE}/save', 'std_srvs/srv/Trigger').stdout
        assert 'success=False' in save and 'samples' in save, save
        reset = ros2(env, 'service', 'call', f'{NODE}/reset', 'std_srvs/srv/Trigger').stdout
        assert 'success=True' in reset, reset
        dump = tmp_path / 'dump.yaml'
        dump.write_text(ros2(env, 'param', 'dump', NODE).stdout)
    finally:
        status = node.stop(signal.SIGINT)
    assert status == 0, node.output()[-2000:]
    assert 'Traceback' not in node.output(), node.output()[-3000:]
    dumped = yaml.safe_load(dump.read_text())
    assert dumped[NODE]['ros__parameters']['convergence']['min_samples'] == 77
    # restart from the dump, the installed executable itself (as a service manager starts
    # it, and stops it with SIGTERM; ros2 run does not forward SIGTERM): the same values
    prefix = ros2(env, 'pkg', 'prefix', 'odom_laser_calib').stdout.strip()
    executable = os.path.join(prefix, 'lib', 'odom_laser_calib', 'calibration_node')
    again = Started(env, [executable, '--ros-args', '-r', f'__ns:={NS}', '-r', f'__node:={NAME}',
                          '--params-file', str(dump)], tmp_path, 'again')
    try:
        wait_for_services(env, _service_names(NODE), again)
        got = ros2(env, 'param', 'get', NODE, 'output.save_implausible').stdout
        assert 'True' in got, got
    finally:
        status = again.stop(signal.SIGTERM)
    assert status == 0, again.output()[-2000:]
    assert 'Traceback' not in again.output(), again.output()[-3000:]


def _tf_static(env) -> dict:
    proc = ros2(env, 'topic', 'echo', '--once', '--qos-durability', 'transient_local',
                '--qos-reliability', 'reliable', '/tf_static', 'tf2_msgs/msg/TFMessage',
                timeout_s=30.0)
    return yaml.safe_load(proc.stdout.split('---')[0])


def test_the_calibrated_transform_on_tf_static_after_a_simulated_drive(env, tmp_path):
    node = _node(env, tmp_path, 'tf.publish_calibrated:=true',
                 'odometry.nominal_wheel_radius:=0.05', 'odometry.nominal_wheel_base:=0.3')
    sim = None
    try:
        wait_for_services(env, _service_names(NODE), node)
        sim = Started(env, ['ros2', 'run', 'odom_laser_calib', 'simulated_robot', '--ros-args',
                            '-r', f'__ns:={NS}', '-p', 'duration_s:=60.0',
                            '-p', 'odometry_source:=odom', '-p', 'rate_factor:=4.0',
                            '-p', 'wait_for_subscribers:=true'],
                      tmp_path, 'sim')

        def estimated() -> bool:
            got = ros2(env, 'param', 'get', NODE, 'calibration.samples', check=False).stdout
            return got.startswith('Integer value is:') and int(got.split(':')[1]) > 0
        wait_until(estimated, timeout_s=START_TIMEOUT_S + 60.0, what='a live estimate',
                   started=node, period_s=2.0)
        message = _tf_static(env)
        (transform,) = [t for t in message['transforms']
                        if t['child_frame_id'].endswith('_calibrated')]
        assert transform['header']['frame_id'] == 'base_link'
        xyz, q = transform['transform']['translation'], transform['transform']['rotation']
        yaw = 2.0 * math.atan2(q['z'], q['w'])
        assert abs(xyz['x'] - TRUE_LASER_XY_M[0]) < TF_TOLERANCE_M, xyz
        assert abs(xyz['y'] - TRUE_LASER_XY_M[1]) < TF_TOLERANCE_M, xyz
        assert abs(yaw - TRUE_LASER_YAW_RAD) < TF_TOLERANCE_RAD, yaw
        assert abs(q['x']) < 1e-9 and abs(q['y']) < 1e-9 and xyz['z'] == 0.0
    finally:
        if sim is not None:
            sim.stop(signal.SIGINT)
        status = node.stop(signal.SIGINT)
    assert status == 0, node.output()[-2000:]
    assert 'Traceback' not in node.output(), node.output()[-3000:]

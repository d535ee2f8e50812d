"""``calibration_node --help`` and ``monitor_node --help``: what the node reads, publishes and
offers, and its parameters."""
from __future__ import annotations

from typing import Iterable

from odom_laser_calib.parameters import (
    MONITOR_INPUT_PARAMETERS,
    MONITOR_NODE_NAME,
    MONITOR_PARAMETERS,
    NODE_NAME,
    PARAMETERS,
    ParamSpec,
)


def _value(v: object) -> str:
    return repr(v) if isinstance(v, str) else str(v).lower() if isinstance(v, bool) else str(v)


def _parameter_lines(specs: Iterable[ParamSpec]) -> list[str]:
    lines = []
    for p in specs:
        unit = f' [{p.unit}]' if p.unit else ''
        lines.append(f'  {p.name} = {_value(p.default)}{unit}: {p.description}')
    return lines


def calibration_usage() -> str:
    """The usage text, parameters from :data:`odom_laser_calib.parameters.PARAMETERS`."""
    lines = [
        'usage: ros2 run odom_laser_calib calibration_node [--help] [--ros-args '
        '[--params-file FILE] [-p NAME:=VALUE] [-r FROM:=TO] ...]',
        '',
        'Calibrates a differential-drive robot (wheel radii, wheel base) and its 2D laser pose',
        '(x, y, yaw) from odometry and scans while someone drives it (Censi et al., T-RO 2013).',
        '',
        'examples:',
        '  ros2 run odom_laser_calib calibration_node --ros-args -p '
        'odometry.nominal_wheel_radius:=0.05 -p odometry.nominal_wheel_base:=0.3 '
        '-r odom:=/odom -r scan:=/scan',
        '  ros2 run odom_laser_calib calibration_node --ros-args --params-file '
        'calibration.yaml -r __node:=calib -r __ns:=/robot1',
        '',
        'subscribes: odom (nav_msgs/Odometry) or joint_states (sensor_msgs/JointState), '
        'scan (sensor_msgs/LaserScan)',
        'publishes:  ~/calibration, ~/laser_pose, ~/paths/laser, ~/paths/odometry_before, '
        '~/paths/odometry_after, ~/scan_calibrated, /diagnostics',
        'services:   ~/save (std_srvs/Trigger), ~/freeze (std_srvs/SetBool), ~/reset '
        '(std_srvs/Trigger)',
        f'(~ is the node name, /{NODE_NAME} unless renamed)',
        '',
        'parameters (name, default, unit: description):',
    ]
    lines += _parameter_lines(PARAMETERS)
    lines += ['', 'Unknown parameter names are an error at start-up. Exit status: 0, or 2 for '
              'bad arguments or parameters.']
    return '\n'.join(lines)


def monitor_usage() -> str:
    """The monitor node's usage text, parameters from :data:`MONITOR_INPUT_PARAMETERS` and
    :data:`MONITOR_PARAMETERS`."""
    lines = [
        'usage: ros2 run odom_laser_calib monitor_node [--help] --ros-args -p '
        'monitor.reference:=CALIBRATION_YAML [--params-file FILE] [-p NAME:=VALUE] '
        '[-r FROM:=TO] ...',
        '',
        'Watches a saved calibration (a calibration.yaml written by ~/save or '
        "'odom-laser-calib bag')",
        'during ordinary driving and says when a wheel radius, the wheel base or the laser '
        'pose has drifted',
        'from it (a sequential test at a stated false-alarm rate).',
        '',
        'examples:',
        '  ros2 run odom_laser_calib monitor_node --ros-args -p '
        'monitor.reference:=~/.ros/odom_laser_calib/odom_laser_calib/calibration.yaml',
        '  ros2 launch odom_laser_calib calibration.launch.py mode:=monitor '
        'reference:=/path/calibration.yaml',
        '',
        'subscribes: odom (nav_msgs/Odometry) or joint_states (sensor_msgs/JointState), '
        'scan (sensor_msgs/LaserScan; each of scan.topics)',
        'publishes:  ~/drift (std_msgs/Float64MultiArray), /diagnostics; with several lasers '
        'also ~/drift/<frame> and a status per laser',
        'services:   ~/accept (std_srvs/Trigger): write the monitor\'s estimate as a new '
        'calibration set (one laser only); ~/reset (std_srvs/Trigger)',
        f'(~ is the node name, /{MONITOR_NODE_NAME} unless renamed)',
        '',
        'parameters (name, default, unit: description):',
    ]
    lines += _parameter_lines(MONITOR_INPUT_PARAMETERS + MONITOR_PARAMETERS)
    lines += ['', 'The calibration node\'s other parameters are accepted and ignored (one '
              'params file for both); other names are an error at start-up. Exit status: 0, '
              'or 2 for bad arguments or parameters, or a missing or unreadable '
              'monitor.reference.']
    return '\n'.join(lines)

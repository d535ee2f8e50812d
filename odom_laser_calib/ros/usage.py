"""``calibration_node --help``: what the node reads, publishes and offers, and its parameters."""
from __future__ import annotations

from odom_laser_calib.parameters import NODE_NAME, PARAMETERS


def _value(v: object) -> str:
    return repr(v) if isinstance(v, str) else str(v).lower() if isinstance(v, bool) else str(v)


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
    for p in PARAMETERS:
        unit = f' [{p.unit}]' if p.unit else ''
        lines.append(f'  {p.name} = {_value(p.default)}{unit}: {p.description}')
    lines += ['', 'Unknown parameter names are an error at start-up. Exit status: 0, or 2 for '
              'bad arguments or parameters.']
    return '\n'.join(lines)

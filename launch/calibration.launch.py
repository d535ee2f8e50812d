"""Launch the calibration node (or, with mode:=monitor, the drift monitor) with a params file,
a name, a namespace and topic remappings.

ros2 launch odom_laser_calib calibration.launch.py \
    [mode:=calibrate|monitor] [reference:=/path/calibration.yaml] \
    [namespace:=/robot1] [node_name:=odom_laser_calib] [params_file:=/path/calibration.yaml] \
    [odom_topic:=odom] [scan_topic:=scan] [joint_states_topic:=joint_states] \
    [use_sim_time:=false] [rviz:=false]

`ros2 launch odom_laser_calib calibration.launch.py --show-args` lists the arguments with
their descriptions. Relative topic names resolve in the namespace (/robot1/odom).
"""
import os

from ament_index_python.packages import (
    PackageNotFoundError,
    get_package_prefix,
    get_package_share_directory,
)
from launch import LaunchContext, LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.conditions import IfCondition
from launch.substitutions import EqualsSubstitution, IfElseSubstitution, LaunchConfiguration
from launch_ros.actions import Node

#: What ``mode`` may be: the executable each starts.
MODES = {'calibrate': 'calibration_node', 'monitor': 'monitor_node'}
#: Each mode's params file in the share directory (``params_file:=''``, the default).
PARAMS_FILES = {'calibrate': 'calibration.yaml', 'monitor': 'monitor.yaml'}
#: Launch arguments: name -> (default, description); the share directory is filled in.
ARGUMENTS = {
    'mode': ('calibrate', 'calibrate: start calibration_node (calibrate while someone drives); '
                          'monitor: start monitor_node, which watches the calibration '
                          'reference:= for drift during ordinary driving'),
    'reference': ('', 'with mode:=monitor (required there): the calibration.yaml, or its '
                      'directory, that ~/save or odom-laser-calib bag wrote (monitor.reference)'),
    'namespace': ('', 'namespace of the node, e.g. /robot1: its topics, services and default '
                      'output directory are then /robot1/...'),
    'node_name': ('odom_laser_calib', 'name of the node (its ~/save is /<namespace>/<node_name>'
                                      '/save); give each instance its own (a monitor beside a '
                                      'calibration: node_name:=odom_laser_calib_monitor)'),
    'params_file': ('', "ROS 2 params file for the node (keyed /**: applies whatever the node "
                        "is named); '' is {share}/config/calibration.yaml, with mode:=monitor "
                        '{share}/config/monitor.yaml (its keyframes.* differ)'),
    'odom_topic': ('odom', 'nav_msgs/Odometry topic (odometry.source odom); relative names '
                           'resolve in the namespace'),
    'scan_topic': ('scan', 'sensor_msgs/LaserScan topic; relative names resolve in the '
                           'namespace'),
    'joint_states_topic': ('joint_states', 'sensor_msgs/JointState topic (odometry.source '
                                           'joint_states)'),
    'use_sim_time': ('false', 'use the /clock topic as the node clock (recorded data); the '
                              'calibration itself only uses message stamps'),
    'rviz': ('false', 'also start rviz2 with {share}/config/calibration.rviz (its topics '
                      'assume the default node name and namespace)'),
}


def check_rviz_installed(context: LaunchContext) -> list:
    """With ``rviz:=true``, refuse before anything starts when rviz2 is not installed (launch
    would otherwise start the calibration node, then fail on rviz2 and leave it running)."""
    if IfCondition(LaunchConfiguration('rviz')).evaluate(context):
        try:
            get_package_prefix('rviz2')
        except PackageNotFoundError as exc:
            raise RuntimeError('rviz:=true, but rviz2 is not installed (on Jazzy: sudo apt '
                               'install ros-jazzy-rviz2); nothing was started. Launch without '
                               'rviz:=true to calibrate without it.') from exc
    return []


def check_mode(context: LaunchContext) -> list:
    """Refuse a ``mode`` other than calibrate or monitor, and mode:=monitor without a
    reference:=, before anything starts."""
    mode = LaunchConfiguration('mode').perform(context)
    if mode not in MODES:
        raise RuntimeError(f'mode:={mode!r}: expected calibrate or monitor; nothing was '
                           'started')
    if mode == 'monitor' and not LaunchConfiguration('reference').perform(context).strip():
        raise RuntimeError('mode:=monitor needs reference:=PATH, the calibration.yaml (or its '
                           'directory) that ~/save or odom-laser-calib bag wrote; nothing was '
                           'started')
    return []


def generate_launch_description() -> LaunchDescription:
    share = get_package_share_directory('odom_laser_calib')
    args = [DeclareLaunchArgument(name, default_value=default.format(share=share),
                                  description=description.format(share=share))
            for name, (default, description) in ARGUMENTS.items()]
    nodes = []
    for mode, executable in MODES.items():
        own = {'monitor.reference': LaunchConfiguration('reference')} if mode == 'monitor' \
            else {}
        params_file = IfElseSubstitution(
            EqualsSubstitution(LaunchConfiguration('params_file'), ''),
            if_value=os.path.join(share, 'config', PARAMS_FILES[mode]),
            else_value=LaunchConfiguration('params_file'))
        nodes.append(Node(
            package='odom_laser_calib', executable=executable,
            name=LaunchConfiguration('node_name'), namespace=LaunchConfiguration('namespace'),
            output='screen',
            parameters=[params_file,
                        {'use_sim_time': LaunchConfiguration('use_sim_time'), **own}],
            remappings=[('odom', LaunchConfiguration('odom_topic')),
                        ('scan', LaunchConfiguration('scan_topic')),
                        ('joint_states', LaunchConfiguration('joint_states_topic'))],
            condition=IfCondition(EqualsSubstitution(LaunchConfiguration('mode'), mode)),
        ))
    rviz = Node(package='rviz2', executable='rviz2', output='screen',
                arguments=['-d', os.path.join(share, 'config', 'calibration.rviz')],
                condition=IfCondition(LaunchConfiguration('rviz')))
    return LaunchDescription(args + [OpaqueFunction(function=check_mode),
                                     OpaqueFunction(function=check_rviz_installed), *nodes, rviz])

"""Launch the calibration node with a params file, a name, a namespace and topic remappings.

ros2 launch odom_laser_calib calibration.launch.py \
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
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

#: Launch arguments: name -> (default, description); the share directory is filled in.
ARGUMENTS = {
    'namespace': ('', 'namespace of the node, e.g. /robot1: its topics, services and default '
                      'output directory are then /robot1/...'),
    'node_name': ('odom_laser_calib', 'name of the node (its ~/save is /<namespace>/<node_name>'
                                      '/save); give each instance its own'),
    'params_file': ('{share}/config/calibration.yaml',
                    'ROS 2 params file for the node (keyed /**: applies whatever the node is '
                    'named)'),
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


def generate_launch_description() -> LaunchDescription:
    share = get_package_share_directory('odom_laser_calib')
    args = [DeclareLaunchArgument(name, default_value=default.format(share=share),
                                  description=description.format(share=share))
            for name, (default, description) in ARGUMENTS.items()]
    node = Node(
        package='odom_laser_calib', executable='calibration_node',
        name=LaunchConfiguration('node_name'), namespace=LaunchConfiguration('namespace'),
        output='screen',
        parameters=[LaunchConfiguration('params_file'),
                    {'use_sim_time': LaunchConfiguration('use_sim_time')}],
        remappings=[('odom', LaunchConfiguration('odom_topic')),
                    ('scan', LaunchConfiguration('scan_topic')),
                    ('joint_states', LaunchConfiguration('joint_states_topic'))],
    )
    rviz = Node(package='rviz2', executable='rviz2', output='screen',
                arguments=['-d', os.path.join(share, 'config', 'calibration.rviz')],
                condition=IfCondition(LaunchConfiguration('rviz')))
    return LaunchDescription(args + [OpaqueFunction(function=check_rviz_installed), node, rviz])

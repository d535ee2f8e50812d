"""Launch the calibration node with the params file and the topic remappings.

ros2 launch odom_laser_calib calibration.launch.py \
    [params_file:=/path/calibration.yaml] [odom_topic:=/odom] [scan_topic:=/scan] \
    [joint_states_topic:=/joint_states] [use_sim_time:=false]
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    default_params = os.path.join(get_package_share_directory('odom_laser_calib'), 'config',
                                  'calibration.yaml')
    args = [
        DeclareLaunchArgument('params_file', default_value=default_params,
                              description='ROS 2 params file for the calibration node'),
        DeclareLaunchArgument('odom_topic', default_value='/odom'),
        DeclareLaunchArgument('scan_topic', default_value='/scan'),
        DeclareLaunchArgument('joint_states_topic', default_value='/joint_states'),
        DeclareLaunchArgument('use_sim_time', default_value='false'),
    ]
    node = Node(
        package='odom_laser_calib', executable='calibration_node', name='odom_laser_calib',
        output='screen',
        parameters=[LaunchConfiguration('params_file'),
                    {'use_sim_time': LaunchConfiguration('use_sim_time')}],
        remappings=[('odom', LaunchConfiguration('odom_topic')),
                    ('scan', LaunchConfiguration('scan_topic')),
                    ('joint_states', LaunchConfiguration('joint_states_topic'))],
    )
    return LaunchDescription(args + [node])

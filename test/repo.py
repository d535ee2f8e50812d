"""Where the tests find the repository's own files."""
from pathlib import Path

#: The checkout: README.md, config/, data/, package.xml, setup.py ...
ROOT = Path(__file__).resolve().parents[1]
#: Top-level names of ROS Python packages (rclpy, the message, launch and ament packages).
ROS_PACKAGES = frozenset({'rclpy', 'sensor_msgs', 'nav_msgs', 'geometry_msgs', 'std_msgs',
                          'std_srvs', 'diagnostic_msgs', 'builtin_interfaces', 'rosgraph_msgs',
                          'rcl_interfaces', 'tf2_msgs', 'tf2_ros', 'launch', 'launch_ros',
                          'launch_testing', 'ament_index_python', 'rosidl_parser',
                          'rosidl_runtime_py', 'rosbag2_py'})
#: The package's adapters: the only modules of it that may import those.
ROS_FACING = ('odom_laser_calib.ros', 'odom_laser_calib.sim.node', 'odom_laser_calib.cli.demo',
              'odom_laser_calib.io.rosbag2_py_reader')


def installed_executable(name: str) -> Path | None:
    """The package's executable ``name`` where ``ros2 run`` finds it,
    ``<prefix>/lib/odom_laser_calib/<name>``: under this Python's prefix (scripts/test installs
    it into .venv) or under an AMENT_PREFIX_PATH entry (colcon build's install/); None if
    neither has it."""
    import os
    import sys
    prefixes = [sys.prefix, *filter(None, os.environ.get('AMENT_PREFIX_PATH', '').split(':'))]
    for prefix in prefixes:
        path = Path(prefix) / 'lib' / 'odom_laser_calib' / name
        if path.is_file() and os.access(path, os.X_OK):
            return path
    return None


def param_docs():
    """scripts/gen_param_docs.py, which writes the parameter tables and params files, as a
    module."""
    import importlib.util
    spec = importlib.util.spec_from_file_location('gen_param_docs',
                                                  ROOT / 'scripts' / 'gen_param_docs.py')
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module

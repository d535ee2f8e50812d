"""ament_python package definition for odom_laser_calib."""
from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'odom_laser_calib'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test', 'test.*']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml') + glob('config/*.rviz')),
        ('share/' + PACKAGE + '/launch', glob('launch/*.launch.py')),
        ('share/' + PACKAGE + '/data', glob('data/*.jsonl')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='odom_laser_calib maintainers',
    maintainer_email='maintainers@odom-laser-calib.invalid',
    description='Simultaneous odometry and 2D laser calibration (Censi et al. 2013) for ROS 2.',
    license='BSD-3-Clause',
    extras_require={'test': ['pytest']},
    entry_points={
        'console_scripts': [
            'odom-laser-calib = odom_laser_calib.cli.main:main',
            'simulated_robot = odom_laser_calib.sim.node:main',
            'calibration_node = odom_laser_calib.ros.node:main',
            'monitor_node = odom_laser_calib.ros.monitor_node:main',
        ],
    },
)

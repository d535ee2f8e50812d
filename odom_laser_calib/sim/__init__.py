"""A simulated differential-drive robot with a 2D laser (or several: SimConfig.extra_lasers,
:func:`with_lasers`), driven by a teleop-like driver.

Pure numpy (no ROS): :func:`generate` returns a seeded, time-ordered stream of odometry,
joint-state and laser-scan events with the ground truth behind them; :func:`iter_events`
streams arbitrarily long drives. ``odom_laser_calib.sim.node`` publishes them on ROS 2 topics.

Modules: ``config`` (SimConfig, every default), ``world`` (walls, ray-casting, clearance),
``robot`` (true kinematics, slip, encoders, nominal odometry), ``driver`` (teleop commands
that avoid walls), ``laser`` (sweeps with motion, noise and dropouts), ``stream`` (events).
"""
from odom_laser_calib.sim.config import LIDAR_270_40HZ, SimConfig, SimLaser, with_lasers
from odom_laser_calib.sim.driver import Command, CommandRecord, Motion
from odom_laser_calib.sim.robot import SlipEpisode
from odom_laser_calib.sim.stream import (
                                         DEFAULT_START_NS,
                                         Event,
                                         JointEvent,
                                         OdomEvent,
                                         ScanEvent,
                                         SimStream,
                                         Simulator,
                                         Trajectory,
                                         generate,
                                         iter_events,
)
from odom_laser_calib.sim.world import DEFAULT_START_POSE, default_world

__all__ = ['Command', 'CommandRecord', 'DEFAULT_START_NS', 'DEFAULT_START_POSE', 'Event',
           'JointEvent', 'LIDAR_270_40HZ', 'Motion', 'OdomEvent', 'ScanEvent', 'SimConfig',
           'SimLaser', 'SimStream', 'Simulator', 'SlipEpisode', 'Trajectory', 'default_world',
           'generate', 'iter_events', 'with_lasers']


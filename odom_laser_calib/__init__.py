"""Simultaneous calibration of differential-drive odometry and 2D laser pose.

The pure core (``se2``, ``odometry``, ``estimator``, ``scan``, ``plicp``, ...) needs only numpy
and scipy; only ``conversions`` and ``node`` import rclpy and message types.
"""

__version__ = '0.1.0'

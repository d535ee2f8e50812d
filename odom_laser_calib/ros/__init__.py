"""The ROS 2 adapter: the calibration node, message conversions and the shared ``main()``.
With :mod:`odom_laser_calib.sim.node` and :mod:`odom_laser_calib.cli.demo`, the only code that
imports rclpy or message packages."""

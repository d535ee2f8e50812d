"""The calibration as a running job, without ROS: the live session the node adapts
(:mod:`~odom_laser_calib.session.live`), the save policy the node and ``bag`` share
(:mod:`~odom_laser_calib.session.save`), the status model (:mod:`~odom_laser_calib.session.status`),
a bag run (:mod:`~odom_laser_calib.session.bag`) and the live paths
(:mod:`~odom_laser_calib.session.paths`)."""

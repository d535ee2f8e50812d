"""Scan matching: LaserScan preprocessing and deskew (:mod:`.scan`) and PL-ICP (:mod:`.plicp`,
Censi, ICRA 2008). Builds on :mod:`odom_laser_calib.core` only."""

"""Scan matching: LaserScan preprocessing and deskew (:mod:`.scan`) and PL-ICP (:mod:`.plicp`,
Censi, ICRA 2008; its reference scan's lines in :mod:`.reference`). Builds on
:mod:`odom_laser_calib.core` only."""

"""``python -m odom_laser_calib.cli``: the ``odom-laser-calib`` command line."""
import sys

from odom_laser_calib.cli.main import main

sys.exit(main())

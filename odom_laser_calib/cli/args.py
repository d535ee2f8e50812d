"""argparse value types shared by the command-line verbs: a clear message for a bad value."""
from __future__ import annotations

import argparse
import math

from odom_laser_calib.config import EstimatorConfig


def fraction(text: str) -> float:
    """An outlier fraction in [0, 0.5)."""
    value = float(text)
    if not 0.0 <= value < 0.5:
        raise argparse.ArgumentTypeError(f'must be in [0, 0.5), got {value}')
    return value


def non_negative_int(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f'must be >= 0, got {value}')
    return value


def positive_float(text: str) -> float:
    value = float(text)
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f'must be a finite number > 0, got {text}')
    return value


def add_outlier_options(parser: argparse.ArgumentParser) -> None:
    """``--outlier-iterations`` and ``--outlier-fraction``: None unless given (then the
    sample file's ``meta.settings``, else EstimatorConfig's, see ``inputs.solve_settings``)."""
    defaults = EstimatorConfig()
    parser.add_argument('--outlier-iterations', type=non_negative_int, default=None,
                        help='outlier rejection rounds (default: as the file was saved, its '
                             f'meta.settings; else {defaults.outlier_iterations})')
    parser.add_argument('--outlier-fraction', type=fraction, default=None,
                        help='fraction of the inliers dropped per round, by largest chi^2 '
                             '(default: as the file was saved, its meta.settings; else '
                             f'{defaults.outlier_fraction})')


def fold_count(text: str) -> int:
    """A number of folds K >= 2 (a spread needs two estimates)."""
    value = int(text)
    if value < 2:
        raise argparse.ArgumentTypeError(f'must be >= 2, got {value}')
    return value


def add_bag_input_options(parser: argparse.ArgumentParser, *, params_help: str) -> None:
    """The options of the verbs that read a bag: ``--odom-topic``, ``--scan-topic``,
    ``--joint-states-topic``, ``--params-file`` (also ``--params``; ``params_help`` says
    whose params file) and ``--no-progress``."""
    parser.add_argument('--odom-topic', default='/odom',
                        help='nav_msgs/Odometry topic (default /odom)')
    parser.add_argument('--scan-topic', action='append', default=None, metavar='TOPIC',
                        help='sensor_msgs/LaserScan topic (default /scan); given again for '
                             'each further laser on the robot: all are calibrated in one '
                             'estimate, the first is the primary laser')
    parser.add_argument('--joint-states-topic', default=None, metavar='TOPIC',
                        help='read wheel angles from this sensor_msgs/JointState topic instead '
                             'of odometry (wheel joint names from the params file)')
    parser.add_argument('--params-file', '--params', dest='params_file', default=None,
                        metavar='FILE', help=params_help)
    parser.add_argument('--no-progress', action='store_true', help='no progress line')

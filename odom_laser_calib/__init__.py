"""Simultaneous calibration of differential-drive odometry and 2D laser pose (Censi et al.,
IEEE T-RO 2013) over PL-ICP scan matching, for ROS 2 and without it.

The public API, for scripts and tests with an injected message stream::

    import odom_laser_calib as olc

    samples, meta = olc.read_samples('samples.jsonl')      # a saved sample file
    result = olc.calibrate(samples)                         # closed form, outliers, covariance
    print(olc.format_result(result))

    calibrator = olc.Calibrator(olc.build_configs({'odometry.nominal_wheel_base': 0.31}))
    for msg in odometry_and_scan_messages:                 # rclpy's or rosbags' messages
        calibrator.add_message(msg)                         # (or add_odometry_pose / add_scan)
    result = calibrator.estimate()

Layers, each a subpackage that imports only the ones before it: :mod:`.core` (numpy/scipy:
SE(2), odometry model, samples, closed form, likelihood, estimator, observability),
:mod:`.matching` (scan preprocessing, PL-ICP), :mod:`.pipeline` (odometry buffer, keyframes,
front end, ICP worker, Calibrator), :mod:`.io` (files, bags, report), :mod:`.session` (the
calibration as a running job), then the adapters :mod:`.ros` (the node), :mod:`.sim` (the
simulated robot) and :mod:`.cli`. Only the adapters
import rclpy; names here are imported on first use, so ``import odom_laser_calib`` is cheap.
"""
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = '0.1.0'

#: Public name → the module that defines it.
_EXPORTS = {
    'calibrate': 'odom_laser_calib.core.estimator',
    'CalibrationResult': 'odom_laser_calib.core.estimator',
    'MotionSample': 'odom_laser_calib.core.samples',
    'MotionSamples': 'odom_laser_calib.core.samples',
    'PARAM_NAMES': 'odom_laser_calib.core.likelihood',
    'LaserScanData': 'odom_laser_calib.matching.scan',
    'Calibrator': 'odom_laser_calib.pipeline.calibrator',
    'LaserSet': 'odom_laser_calib.pipeline.lasers',
    'calibrate_lasers': 'odom_laser_calib.core.joint',
    'read_samples': 'odom_laser_calib.io.samples_file',
    'read_sample_file': 'odom_laser_calib.io.samples_file',
    'write_samples': 'odom_laser_calib.io.samples_file',
    'format_result': 'odom_laser_calib.io.report',
    'calibrate_bag': 'odom_laser_calib.session.bag',
    'build_configs': 'odom_laser_calib.parameters',
    'EstimatorConfig': 'odom_laser_calib.config',
    'CalibrationError': 'odom_laser_calib.errors',
    'DegenerateDataError': 'odom_laser_calib.errors',
    'assess_plausibility': 'odom_laser_calib.core.plausibility',
}
__all__ = sorted(_EXPORTS)

if TYPE_CHECKING:  # the names for type checkers and editors
    from odom_laser_calib.config import EstimatorConfig  # noqa: F401
    from odom_laser_calib.core.estimator import (  # noqa: F401
        CalibrationResult,
        calibrate,
    )
    from odom_laser_calib.core.joint import calibrate_lasers  # noqa: F401
    from odom_laser_calib.core.likelihood import PARAM_NAMES  # noqa: F401
    from odom_laser_calib.core.plausibility import assess_plausibility  # noqa: F401
    from odom_laser_calib.core.samples import MotionSample, MotionSamples  # noqa: F401
    from odom_laser_calib.errors import (  # noqa: F401
        CalibrationError,
        DegenerateDataError,
    )
    from odom_laser_calib.io.report import format_result  # noqa: F401
    from odom_laser_calib.io.samples_file import (  # noqa: F401
        read_sample_file,
        read_samples,
        write_samples,
    )
    from odom_laser_calib.matching.scan import LaserScanData  # noqa: F401
    from odom_laser_calib.parameters import build_configs  # noqa: F401
    from odom_laser_calib.pipeline.calibrator import Calibrator  # noqa: F401
    from odom_laser_calib.pipeline.lasers import LaserSet  # noqa: F401
    from odom_laser_calib.session.bag import calibrate_bag  # noqa: F401


def __getattr__(name: str) -> Any:
    """PEP 562: import a public name's module on first use."""
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))

"""``odom-laser-calib report``: the calibration picture from a saved sample file.

``odom-laser-calib report SAMPLES [--output PNG] [--outlier-iterations N]
[--outlier-fraction F] [--nominal-wheel-radius M] [--nominal-wheel-base M]`` calibrates the
samples with the estimator and draws :func:`picture.render_report` into ``--output``
(default: ``calibration.png`` next to the sample file), then prints its path. The nominal
wheel radius and base (the 'before' odometry) come from the file's ``meta.nominal`` (written
by the node), or from the options, which take precedence.
"""
from __future__ import annotations

import argparse
import functools
import math
from pathlib import Path
from typing import Any

from odom_laser_calib.cli.args import add_outlier_options, positive_float
from odom_laser_calib.cli.inputs import load_samples, load_truth, note, solve_settings
from odom_laser_calib.config import EstimatorConfig, TimeOffsetConfig
from odom_laser_calib.core.estimator import CalibrationResult, calibrate
from odom_laser_calib.core.plausibility import assess_plausibility
from odom_laser_calib.core.samples import MotionSamples
from odom_laser_calib.errors import CalibrationError
from odom_laser_calib.io.outputs import PNG_SAVE_ID_KEYWORD, complete_saved_set
from odom_laser_calib.io.picture import render_report, write_report
from odom_laser_calib.io.samples_file import header_save_id

#: The picture's file name when ``--output`` is not given (next to the samples).
DEFAULT_PICTURE = 'calibration.png'


def add_arguments(subparsers: Any) -> None:
    """Register the ``report`` verb on the ``odom-laser-calib`` sub-parsers."""
    parser = subparsers.add_parser(
        'report', help='draw the calibration picture (PNG) from a motion sample file',
        description='Calibrate a motion sample file and draw the report picture: laser and '
                    'odometry trajectories before and after calibration, residual histograms '
                    'and the estimates.')
    parser.add_argument('samples', help="sample file: reference format or this package's own")
    parser.add_argument('--output', '-o', default=None, metavar='PNG',
                        help=f'picture to write (default: {DEFAULT_PICTURE} next to SAMPLES)')
    add_outlier_options(parser)
    parser.add_argument('--nominal-wheel-radius', type=positive_float, default=None,
                        metavar='M', help="wheel radius the robot's odometry uses [m] "
                                          '(default: the sample file\'s meta.nominal)')
    parser.add_argument('--nominal-wheel-base', type=positive_float, default=None,
                        metavar='M', help="wheel base the robot's odometry uses [m] "
                                          '(default: the sample file\'s meta.nominal)')
    parser.set_defaults(run=run)


def nominal_values(meta: dict[str, Any], *, wheel_radius_m: float | None,
                   wheel_base_m: float | None, source: str) -> tuple[float, float]:
    """(wheel radius, wheel base) [m]: the given values, else ``meta['nominal']``'s.
    Raises CalibrationError naming what is missing and how to give it."""
    nominal = meta.get('nominal')
    nominal = nominal if isinstance(nominal, dict) else {}
    out = []
    missing = []
    for given, key, option in ((wheel_radius_m, 'wheel_radius', '--nominal-wheel-radius'),
                               (wheel_base_m, 'wheel_base', '--nominal-wheel-base')):
        if given is not None:
            out.append(float(given))
            continue
        value = nominal.get(key)
        try:
            value = math.nan if isinstance(value, bool) else float(value)
        except (TypeError, ValueError):
            value = math.nan
        if not (math.isfinite(value) and value > 0.0):
            missing.append(f'the nominal {key.replace("_", " ")} '
                           f'(meta.nominal.{key}, or {option})')
        out.append(value)
    if missing:
        raise CalibrationError(f'{source}: cannot draw the odometry before calibration without '
                               f'{" and ".join(missing)}')
    return out[0], out[1]


def initial_laser_pose(meta: dict[str, Any], *, source: str) -> tuple[float, float, float]:
    """``meta['initial_laser_pose']`` (x [m], y [m], yaw [rad]); (0, 0, 0) when absent, or
    when it is not three numbers (said on stderr)."""
    pose = meta.get('initial_laser_pose')
    if pose is None:
        return 0.0, 0.0, 0.0
    if isinstance(pose, list) and len(pose) == 3 and all(
            isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
            for v in pose):
        return float(pose[0]), float(pose[1]), float(pose[2])
    note(f'{source}: meta.initial_laser_pose is not [x, y, yaw]: drawn from (0, 0, 0)')
    return 0.0, 0.0, 0.0


def pictured(samples: MotionSamples, meta: dict[str, Any], config: EstimatorConfig,
             time_offset: TimeOffsetConfig, *, nominal_wheel_radius_m: float | None,
             nominal_wheel_base_m: float | None) -> tuple[MotionSamples, CalibrationResult]:
    """The samples the picture shows and their result (a drive that is over): all of them;
    with several lasers, solved as ``solve`` does, the first laser's."""
    if len(samples.by_laser()) == 1:
        return samples, calibrate(samples, config).recorded()
    from odom_laser_calib.cli.main import solve_samples

    lasers = meta.get('lasers') if isinstance(meta.get('lasers'), dict) else None
    gate = functools.partial(assess_plausibility, nominal_wheel_radius_m=nominal_wheel_radius_m,
                             nominal_wheel_base_m=nominal_wheel_base_m)
    result = solve_samples(samples, config, time_offset, gate, lasers).recorded()
    first = result.joint.used[0] if result.joint is not None else samples.by_laser()[0][0]
    return dict(samples.by_laser())[first], result


def run(args: argparse.Namespace) -> int:
    """Calibrate ``args.samples`` and write the picture; prints its path. Returns 0."""
    for text in complete_saved_set(args.samples):  # a save interrupted, files mixed
        note(text)
    sample_file = load_samples(args.samples)
    samples, meta = sample_file.samples, sample_file.meta
    radius, base = nominal_values(meta, wheel_radius_m=args.nominal_wheel_radius,
                                  wheel_base_m=args.nominal_wheel_base, source=args.samples)
    config, time_offset = solve_settings(sample_file, args)
    samples, result = pictured(samples, meta, config, time_offset, nominal_wheel_radius_m=radius,
                               nominal_wheel_base_m=base)
    output = Path(args.output) if args.output else \
        Path(args.samples).parent / DEFAULT_PICTURE
    image = render_report(samples, result, nominal_wheel_radius_m=radius,
                          nominal_wheel_base_m=base,
                          initial_laser_pose=initial_laser_pose(meta, source=args.samples),
                          truth=load_truth(sample_file),
                          title=f'Calibration report: {Path(args.samples).name}')
    # the picture of a saved set's samples carries their save id: the set stays one save
    save_id = header_save_id(args.samples)
    print(write_report(output, image, text={PNG_SAVE_ID_KEYWORD: save_id} if save_id else None))
    return 0

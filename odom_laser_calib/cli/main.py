"""The ``odom-laser-calib`` command line.

``odom-laser-calib solve SAMPLES [--outlier-iterations N] [--outlier-fraction F] [--json]
[--refine | --no-refine] [--both] [--folds K]`` solves a sample file and prints the result
table, or one JSON object (SI units, radians) with ``--json``; ``--folds K`` adds the check
of the reported σ against the spread of K subset estimates (:mod:`.folds`). Exit status:
0 solved, 1 the data cannot be calibrated (the message says what to drive), 2 unusable input
(the message names the file and line). The other verbs (``bag``, ``monitor``, ``report``,
``demo``) are in their modules.
"""
from __future__ import annotations

import argparse
import functools
import importlib
import importlib.util
import json
import sys
from typing import Callable, Sequence

from odom_laser_calib.cli.args import add_outlier_options, fold_count, positive_float
from odom_laser_calib.cli.folds import format_folds, run_folds
from odom_laser_calib.cli.inputs import PROG, load_samples, load_truth, note, solve_settings
from odom_laser_calib.cli.report import nominal_values
from odom_laser_calib.config import EstimatorConfig, TimeOffsetConfig
from odom_laser_calib.core.estimator import CalibrationResult
from odom_laser_calib.core.joint import LaserOutcome, calibrate_lasers
from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.core.plausibility import Plausibility, assess_plausibility
from odom_laser_calib.core.samples import MotionSamples
from odom_laser_calib.core.time_offset import calibrate_with_time_offset
from odom_laser_calib.errors import CalibrationError, DegenerateDataError, ImplausibleResultError
from odom_laser_calib.io.outputs import complete_saved_set
from odom_laser_calib.io.report import format_result

EXIT_OK, EXIT_UNSOLVABLE, EXIT_BAD_INPUT = 0, 1, 2
#: Modules that add verbs: each has ``add_arguments(subparsers)``, registering its verbs with
#: ``set_defaults(run=function)``, where ``function(args) -> int`` returns the exit status.
_VERB_MODULES: tuple[str, ...] = tuple(
    m for m in ('odom_laser_calib.cli.bag', 'odom_laser_calib.cli.monitor',
                'odom_laser_calib.cli.report', 'odom_laser_calib.cli.demo')
    if importlib.util.find_spec(m) is not None)


def build_parser() -> argparse.ArgumentParser:
    defaults = EstimatorConfig()
    parser = argparse.ArgumentParser(
        prog=PROG,
        description='Calibrate differential-drive odometry and 2D laser pose (Censi et al. 2013).')
    verbs = parser.add_subparsers(dest='verb', required=True)
    solve = verbs.add_parser('solve', help='solve a motion sample file (JSON objects)')
    solve.add_argument('samples', help='sample file: reference format or this package\'s own')
    add_outlier_options(solve)
    solve.add_argument('--refine', action=argparse.BooleanOptionalAction, default=None,
                       help='maximum-likelihood refinement after the closed form (default: '
                            "as the file was saved, its meta.settings; else "
                            f'{"on" if defaults.refine else "off"})')
    solve.add_argument('--both', action='store_true',
                       help='refine and report the closed-form estimate as well')
    solve.add_argument('--folds', type=fold_count, default=None, metavar='K',
                       help='also solve K interleaved subsets and compare the spread of their '
                            'estimates with the reported sigma (honest / optimistic / '
                            'pessimistic)')
    solve.add_argument('--json', action='store_true', help='print one JSON object')
    solve.add_argument('--nominal-wheel-radius', type=positive_float, default=None, metavar='M',
                       help="wheel radius the robot's odometry uses [m], for the plausibility "
                            "gate (default: the sample file's meta.nominal)")
    solve.add_argument('--nominal-wheel-base', type=positive_float, default=None, metavar='M',
                       help="wheel base the robot's odometry uses [m] (default: meta.nominal)")
    solve.add_argument('--force', action='store_true',
                       help='print the result even when it fails the plausibility gate')
    for module in _VERB_MODULES:
        importlib.import_module(module).add_arguments(verbs)
    return parser


def solve_samples(samples: MotionSamples, config: EstimatorConfig,
                  time_offset: TimeOffsetConfig = TimeOffsetConfig(),
                  gate: Callable[[CalibrationResult], Plausibility] | None = None,
                  lasers: dict[str, str] | None = None) -> CalibrationResult:
    """The one solve of ``solve``, for all samples and for each fold: checks of the result
    belong here. The time offset is estimated when the samples carry the odometry around
    their ends (the node's and ``bag``'s do). Samples of several lasers are solved per laser
    and combined (:mod:`odom_laser_calib.core.joint`; ``gate`` judges each laser), the
    lasers in the order of ``lasers`` (frame → topic, the file's ``meta.lasers``), whatever
    the order of the lines. Raises CalibrationError."""
    groups = samples.by_laser()
    if len(groups) == 1:
        return calibrate_with_time_offset(samples, config, time_offset)
    order = list(lasers or {})
    groups.sort(key=lambda g: order.index(g[0]) if g[0] in order else len(order))
    return calibrate_lasers([(LaserOutcome(name, (lasers or {}).get(name, ''), None), group)
                             for name, group in groups],
                            lambda _, group: calibrate_with_time_offset(group, config,
                                                                        time_offset),
                            gate or (lambda _: Plausibility(())))


def _plausibility(meta: dict, args: argparse.Namespace
                  ) -> Callable[[CalibrationResult], Plausibility]:
    """The plausibility gate (``core.plausibility``), with the nominal values of the options
    or the file's meta (the checks against them are skipped when neither has them)."""
    try:
        radius, base = nominal_values(meta, wheel_radius_m=args.nominal_wheel_radius,
                                      wheel_base_m=args.nominal_wheel_base, source=args.samples)
    except CalibrationError:
        radius = args.nominal_wheel_radius
        base = args.nominal_wheel_base
    return functools.partial(assess_plausibility, nominal_wheel_radius_m=radius,
                             nominal_wheel_base_m=base)


def _gate(result: CalibrationResult, meta: dict, args: argparse.Namespace) -> None:
    """The plausibility gate on ``result``. Raises ImplausibleResultError unless
    ``--force``."""
    verdict = _plausibility(meta, args)(result)
    if verdict.ok:
        return
    if not args.force:
        print(format_result(result), file=sys.stderr)
        raise ImplausibleResultError(f'the result is {verdict.summary()}. (--force prints it '
                                     'anyway.)')
    note(f'the result is {verdict.summary()}; printed anyway (--force)')


def _solve(args: argparse.Namespace) -> int:
    for text in complete_saved_set(args.samples):  # a save interrupted, files mixed
        note(text)
    sample_file = load_samples(args.samples)
    truth = load_truth(sample_file)
    config, time_offset = solve_settings(sample_file, args)
    # A drive that is over: advice says what to record next time.
    gate = _plausibility(sample_file.meta, args)
    lasers = sample_file.meta.get('lasers') if isinstance(sample_file.meta.get('lasers'),
                                                          dict) else None
    result = solve_samples(sample_file.samples, config, time_offset, gate, lasers).recorded()
    _gate(result, sample_file.meta, args)
    folds = None if args.folds is None else run_folds(
        sample_file.samples, args.folds, lambda subset: solve_samples(subset, config,
                                                                      time_offset, gate,
                                                                      lasers))
    if args.json:
        out = result.to_dict(include_closed_form=args.both)
        if folds is not None:
            out['folds'] = folds.to_dict()
        print(json.dumps(out))
        return EXIT_OK
    truth_list = None if truth is None else [truth[n] for n in PARAM_NAMES]
    print(format_result(result, truth=truth_list, show_closed_form=args.both))
    if folds is not None:
        print()
        print(format_folds(folds))
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        if args.verb == 'solve':
            return _solve(args)
        return int(args.run(args))
    except (DegenerateDataError, ImplausibleResultError) as exc:
        print(f'{PROG}: cannot calibrate: {exc}', file=sys.stderr)
        return EXIT_UNSOLVABLE
    except CalibrationError as exc:
        print(f'{PROG}: {exc}', file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == '__main__':
    sys.exit(main())

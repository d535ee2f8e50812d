"""The ``bag`` and ``simulate-bag`` verbs of ``odom-laser-calib``.

``odom-laser-calib bag PATH [--odom-topic /odom] [--scan-topic /scan [--scan-topic T2 …]]
[--joint-states-topic TOPIC] [--params-file FILE] [--output DIR] [--no-progress]``
calibrates from a recorded bag (rosbag2 sqlite3 or mcap directory, or ROS 1 ``.bag``) with the
node's pipeline, prints the result table and writes ``calibration.yaml`` and
``samples.jsonl`` (the files of ``~/save``) into DIR, by default ``<bag>_calibration`` beside
the bag. ``--joint-states-topic`` reads wheel angles from sensor_msgs/JointState (joint names
from the params file) instead of nav_msgs/Odometry.

``odom-laser-calib simulate-bag PATH [--duration 600] [--format sqlite3|mcap|ros1]
[--seed N] [--odometry-source both] [--lasers 1|2|3]`` records a simulated drive with known
ground truth (``--lasers``: the presets of ``sim.config.with_lasers``, each on its topic).

Exit status: 0 done; 1 the data cannot be calibrated; 2 unusable input (bag, topics, params).
"""
from __future__ import annotations

import argparse
import dataclasses
import functools
import sys
import time
from pathlib import Path
from typing import Any, Callable, TextIO, TypeVar

from odom_laser_calib.cli.args import add_bag_input_options, non_negative_int, positive_float
from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.errors import CalibrationError, ImplausibleResultError
from odom_laser_calib.io.report import format_result
from odom_laser_calib.parameters import build_configs

T = TypeVar('T')

EXIT_OK = 0
#: Least wall time between progress updates on a terminal [s].
PROGRESS_PERIOD_S = 0.1


class ProgressBar:
    """One status line on ``stream``: redrawn in place (``\\r``) at most every
    :data:`PROGRESS_PERIOD_S` on a terminal; elsewhere only the final line is written."""

    def __init__(self, label: str, *, stream: TextIO | None = None,
                 enabled: bool = True) -> None:
        self._stream = sys.stderr if stream is None else stream
        isatty = getattr(self._stream, 'isatty', None)
        self._live = enabled and bool(isatty and isatty())
        self._enabled = enabled
        self._label = label
        self._start = time.monotonic()
        self._last = -1.0
        self._width = 0
        self._text = ''

    def update(self, done: int, total: int, samples: int) -> None:
        elapsed = time.monotonic() - self._start
        pct = 100.0 * done / total if total else 100.0
        self._text = (f'{self._label}: {pct:5.1f} % of {total} messages, {samples} samples, '
                      f'{elapsed:.1f} s')
        if self._live and (elapsed - self._last >= PROGRESS_PERIOD_S or done >= total):
            self._last = elapsed
            self._stream.write('\r' + self._text.ljust(self._width))
            self._width = len(self._text)
            self._stream.flush()

    def finish(self) -> None:
        if not self._enabled or not self._text:
            return
        self._stream.write(('\r' + self._text.ljust(self._width) if self._live else self._text)
                           + '\n')
        self._stream.flush()
        self._text = ''



def read_with_progress(args: argparse.Namespace, prog: str, read: Callable[[Any], T]) -> T:
    """``read(progress)`` over ``args.path`` with a progress bar (unless
    ``args.no_progress``); on a CalibrationError the notes it carries (what was read and
    collected) go to stderr, named ``prog``, and it is raised on."""
    bar = ProgressBar(f'reading {args.path}', enabled=not args.no_progress)
    try:
        result = read(bar.update)
    except CalibrationError as exc:
        bar.finish()
        for note in getattr(exc, '__notes__', ()):
            print(f'{prog}: {note}', file=sys.stderr)
        raise
    bar.finish()
    return result

def add_arguments(subparsers: Any) -> None:
    """Register ``bag`` and ``simulate-bag``."""
    bag = subparsers.add_parser(
        'bag', help='calibrate from a recorded bag (rosbag2 sqlite3/mcap or ROS 1)',
        description='Run the calibration node\'s pipeline over a bag, as fast as the machine '
                    'allows, print the result and write calibration.yaml and samples.jsonl.')
    bag.add_argument('path', help='rosbag2 directory (or one of its .db3/.mcap files) or '
                                  'ROS 1 .bag file')
    add_bag_input_options(bag, params_help='ROS 2 params file of the node (format of '
                                           'config/calibration.yaml); default: every '
                                           'parameter at its default')
    bag.add_argument('--output', default=None, metavar='DIR',
                     help='directory for calibration.yaml and samples.jsonl '
                          '(default: <bag>_calibration beside the bag)')
    bag.add_argument('--force', action='store_true',
                     help='write the files even when the result fails the plausibility gate')
    bag.set_defaults(run=run_bag)

    from odom_laser_calib.sim.bag import BAG_FORMATS, ODOMETRY_SOURCES
    sim = subparsers.add_parser(
        'simulate-bag', help='record a simulated drive with known ground truth into a bag',
        description='Record the simulated robot (/odom, /joint_states, /scan) into a new bag; '
                    'the ground truth goes into the bag metadata (rosbag2) or a '
                    '<name>.truth.yaml beside it (ROS 1).')
    sim.add_argument('path', help='new bag: a directory for sqlite3/mcap, a .bag file for ros1')
    sim.add_argument('--duration', type=positive_float, default=600.0,
                     help='simulated drive [s] (default 600)')
    sim.add_argument('--format', choices=BAG_FORMATS, default='sqlite3',
                     help='bag format (default sqlite3)')
    sim.add_argument('--seed', type=non_negative_int, default=0, help='simulation seed (default 0)')
    sim.add_argument('--odometry-source', choices=ODOMETRY_SOURCES, default='both',
                     help='odometry topics to record (default both)')
    sim.add_argument('--lasers', type=int, choices=(1, 2, 3), default=1,
                     help='lasers on the robot (default 1, /scan): 2 adds a rear 270° scanner '
                          '(/scan_rear, 15 Hz), 3 also a 360° one (/scan_top, 12 Hz)')
    sim.set_defaults(run=run_simulate_bag)


def _configs(args: argparse.Namespace) -> dict[str, Any]:
    from odom_laser_calib.io.params_file import load_params_file

    values = load_params_file(args.params_file) if args.params_file else {}
    if args.joint_states_topic is not None:
        values['odometry.source'] = 'joint_states'
    return build_configs(values)


def _format_timings(timings: Any) -> str:
    return (f'{timings.total_s:.1f} s (reading {timings.read_s:.1f} s, pipeline '
            f'{timings.pipeline_s:.1f} s, final estimate {timings.final_estimate_s:.1f} s)')


def run_bag(args: argparse.Namespace) -> int:
    from odom_laser_calib.io.bag import default_output_directory
    from odom_laser_calib.io.bag_truth import read_laser_truths, read_truth
    from odom_laser_calib.session.bag import calibrate_bag
    from odom_laser_calib.session.save import IMPLAUSIBLE, gate_and_save

    configs = _configs(args)
    source = configs['odometry'].source
    run = read_with_progress(args, 'odom-laser-calib bag', lambda progress: calibrate_bag(
        args.path, configs, odom_topic=args.odom_topic, scan_topic=args.scan_topic or ['/scan'],
        joint_states_topic=args.joint_states_topic or '/joint_states', progress=progress))
    truth = read_truth(args.path)
    truth_list = None if truth is None or any(n not in truth for n in PARAM_NAMES) \
        else [truth[n] for n in PARAM_NAMES]
    output = Path(args.output) if args.output else default_output_directory(args.path)
    if truth_list is not None:
        run = dataclasses.replace(run, context=dataclasses.replace(
            run.context, truth={n: truth[n] for n in PARAM_NAMES}))
    # The save policy of ~/save: the gate, then the files (--force: output.save_implausible).
    outcome = gate_and_save(output, run.result, run.samples, run.context,
                            plausibility=run.plausibility, save_implausible=args.force)
    message = f'the result is {run.plausibility.summary()}'
    lasers = read_laser_truths(args.path)
    laser_truths = None if lasers is None else {
        f: [t['laser_x'], t['laser_y'], t['laser_yaw']] for f, t in lasers.items()}
    shown = functools.partial(format_result, truth=truth_list, laser_truths=laser_truths)
    if outcome.kind == IMPLAUSIBLE:
        print(shown(run.result), file=sys.stderr)
        raise ImplausibleResultError(f'{message}. Nothing written (--force writes it).')
    if outcome.error is not None:
        raise outcome.error
    if not run.plausibility.ok:
        print(f'odom-laser-calib bag: {message}; written anyway (--force)', file=sys.stderr)
    paths = outcome.paths
    read = ', '.join(f'{topic} {n}' for topic, n in run.messages.items())
    rejected = {k: v for k, v in sorted(run.counts.items())
                if v and k != 'samples_collected' and not k.startswith('beams_')}
    if truth_list is not None:
        print('ground truth recorded with the bag: errors shown')
    print(shown(run.result))
    print()
    print(f'odometry from {source}; messages read: {read}')
    lost = ', '.join(f'{k} {v}' for k, v in run.missing.items() if v)
    if lost:
        print(f'missing (gaps in the stamps): {lost}')
    if rejected:
        print('rejected: ' + ', '.join(f'{k} {v}' for k, v in rejected.items()))
    for sentence in run.losses.sentences:
        print(f'lost: {sentence}')
    print(f'time: {_format_timings(run.timings)}')
    for name in ('calibration', 'samples', 'picture'):
        print(f'wrote {paths[name]}')
    return EXIT_OK


def run_simulate_bag(args: argparse.Namespace) -> int:
    from odom_laser_calib.sim import SimConfig, iter_events
    from odom_laser_calib.sim.bag import write_sim_bag
    from odom_laser_calib.sim.config import with_lasers

    config = with_lasers(dataclasses.replace(SimConfig(), seed=args.seed), args.lasers)
    t0 = time.monotonic()
    info = write_sim_bag(args.path, iter_events(args.duration, config), fmt=args.format,
                         odometry_source=args.odometry_source, config=config)
    counts = ', '.join(f'{topic} {n}' for topic, n in info.counts.items())
    truth = ', '.join(f'{k} {v:.6g}' for k, v in info.truth.items())
    print(f'wrote {info.path} ({info.fmt}, {args.duration:g} s simulated, seed {args.seed}, '
          f'{time.monotonic() - t0:.1f} s): {counts}')
    print(f'ground truth ({info.truth_path}): {truth}')
    if config.extra_lasers:
        for frame, pose in config.laser_truths().items():
            print(f'  {frame} on {pose["topic"]}: ' + ', '.join(
                f'{k} {v:.6g}' for k, v in pose.items() if k != 'topic'))
    return EXIT_OK

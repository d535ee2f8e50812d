"""The ``monitor`` verb of ``odom-laser-calib``: the drift monitor over a recording.

``odom-laser-calib monitor BAG --reference calibration.yaml [--params-file FILE]
[--odom-topic T] [--scan-topic T] [--joint-states-topic T] [--picture drift.png] [--every N]
[--no-progress]`` runs the monitor node's pipeline and test
(:func:`~odom_laser_calib.session.monitor_bag.monitor_bag`) over a bag and prints the
reference, the design of the test, the drift of each parameter after every block of driving
(``--every N``: every N-th block, the blocks that raised an alarm and the last), the alarms
and the final status as the monitor's diagnostics say it. ``--picture`` draws the drift
(:func:`~odom_laser_calib.io.picture.render_drift`).

Exit status: 0 no alarm; 3 a drift was found (an alarm, or the reference does not fit the
samples at all); 1 no block of driving could be tested (too short); 2 unusable input (the
reference, the bag, the topics, the params file, the picture's path).
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any, Sequence

from odom_laser_calib.cli.args import add_bag_input_options
from odom_laser_calib.cli.bag import read_with_progress
from odom_laser_calib.config import MonitorConfig
from odom_laser_calib.core.drift import Alarm, DriftState, Reference, alarm_threshold
from odom_laser_calib.session.monitor_status import CAUSES, change_text

EXIT_OK, EXIT_TOO_SHORT, EXIT_BAD_INPUT, EXIT_DRIFT = 0, 1, 2, 3
PROG = 'odom-laser-calib monitor'
#: The table's marks: the block that raised a parameter's alarm, the blocks after it, and a
#: parameter the driving does not determine.
RAISED_MARK, AFTER_ALARM_MARK, NOT_OBSERVABLE = '!', '*', '--'
#: Status states that mean a drift was found (exit status 3).
DRIFT_STATES = ('drift', 'not_fitting')


def add_arguments(subparsers: Any) -> None:
    """Register ``monitor``."""
    monitor = subparsers.add_parser(
        'monitor', help='watch a saved calibration over a recorded bag: the drift over time',
        description='Run the drift monitor over a bag against a saved calibration.yaml: the '
                    'drift of each parameter over time, with its sigma, the alarms of the '
                    'sequential test and the final status.')
    monitor.add_argument('path', help='rosbag2 directory (or one of its .db3/.mcap files) or '
                                      'ROS 1 .bag file')
    monitor.add_argument('--reference', default=None, metavar='CALIBRATION_YAML',
                         help='the calibration.yaml (or its directory) to compare with, as '
                              "~/save or 'odom-laser-calib bag' wrote it (default: the params "
                              "file's monitor.reference)")
    add_bag_input_options(monitor, params_help='ROS 2 params file of the monitor node '
                                               '(monitor.* and the input parameters); '
                                               'default: every parameter at its default')
    monitor.add_argument('--picture', default=None, metavar='PNG',
                         help='also draw the drift of each parameter against time into PNG')
    monitor.add_argument('--every', type=_every, default=1, metavar='N',
                         help='print every N-th block (and every block that raised an alarm, '
                              'and the last; default 1: all)')
    monitor.set_defaults(run=run_monitor)


def _every(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f'must be >= 1, got {value}')
    return value


def _configs(args: argparse.Namespace) -> tuple[dict[str, Any], MonitorConfig]:
    """The pipeline's configs and the monitor's from ``--params-file``. Raises
    ParamsFileError."""
    from odom_laser_calib.io.params_file import ParamsFileError, load_params_file
    from odom_laser_calib.parameters import (
        CALIBRATION_ONLY_PARAMETERS,
        MONITOR_INPUT_PARAMETERS,
        MONITOR_NODE_NAME,
        MONITOR_PARAMETERS,
        build_monitor_configs,
    )

    # A params file shared with the calibration node: its own parameters are ignored.
    values = load_params_file(args.params_file, node=MONITOR_NODE_NAME,
                              specs=MONITOR_INPUT_PARAMETERS + MONITOR_PARAMETERS
                              + CALIBRATION_ONLY_PARAMETERS,
                              hint='monitor_node --help lists them all') \
        if args.params_file else {}
    ignored = {p.name for p in CALIBRATION_ONLY_PARAMETERS}
    values = {k: v for k, v in values.items() if k not in ignored}
    if args.joint_states_topic is not None:
        values['odometry.source'] = 'joint_states'
    try:
        return build_monitor_configs(values)
    except ValueError as exc:
        raise ParamsFileError(f'params file {args.params_file}: {exc}') from exc


def _minutes(stamp_ns: int, start_ns: int) -> float:
    return (stamp_ns - start_ns) * 1e-9 / 60.0


def design_lines(reference: Reference, config: MonitorConfig) -> list[str]:
    """The reference and what the test is tuned to: the design size of each parameter, the
    block, the window, the false-alarm rate and the threshold."""
    made = reference.made or 'unknown'
    lines = [f'reference: {reference.source} (made {made})']
    sizes = [f'radius {100.0 * config.detect_radius_fraction:g} %',
             f'base {100.0 * config.detect_base_fraction:g} %',
             f'laser x/y {100.0 * config.detect_position_m:g} cm',
             f'laser yaw {math.degrees(config.detect_yaw_rad):.2f}°']
    indent = ' ' * len('design: ')
    lines += [f'design: each parameter is tested for a change of {", ".join(sizes)}',
              f'{indent}in blocks of {config.block_s:g} s of driving (at least '
              f'{config.min_block_samples} samples); at most {config.false_alarms_per_hour:g} '
              f'false alarms per hour of driving (threshold {alarm_threshold(config):.1f})',
              f'{indent}the drift covers the last {config.window_s / 60.0:g} min of driving, or '
              'the time since a change']
    return lines


def _cell(state: DriftState, k: int) -> str:
    p = state.parameters[k]
    if not p.observable:
        return NOT_OBSERVABLE
    text = f'{change_text(p)} ± {change_text(p, p.std, signed=False)}'
    if p.alarm is not None:
        text += ' ' + (RAISED_MARK if p.alarm.detected_ns == state.stamp_ns else AFTER_ALARM_MARK)
    return text


def shown_blocks(states: Sequence[DriftState], every: int) -> list[int]:
    """Indices of the blocks the table shows: every ``every``-th, those that raised an alarm
    and the last."""
    raised = {a.detected_ns for s in states for a in s.alarms}
    return [i for i, s in enumerate(states)
            if (i + 1) % every == 0 or s.stamp_ns in raised or i == len(states) - 1]


def drift_table(states: Sequence[DriftState], *, start_ns: int, every: int = 1) -> list[str]:
    """One row per shown block (:func:`shown_blocks`): driving time [min] and each
    parameter's drift ± σ in display units, with the marks and their footnotes."""
    header = ['t [min]'] + [CAUSES[p.name][0] for p in states[0].parameters]
    rows = [[f'{_minutes(states[i].stamp_ns, start_ns):.1f}']
            + [_cell(states[i], k) for k in range(len(header) - 1)]
            for i in shown_blocks(states, every)]
    widths = [max(len(r[c]) for r in rows + [header]) for c in range(len(header))]
    lines = ['  '.join(v.rjust(w) if c == 0 else v.ljust(w)
                       for c, (v, w) in enumerate(zip(r, widths))).rstrip()
             for r in [header] + rows]
    notes = []
    if any(NOT_OBSERVABLE in r[1:] for r in rows):
        notes.append(f'{NOT_OBSERVABLE} not observable in this driving (σ above the change '
                     'the test is tuned to)')
    if any(c.endswith(' ' + RAISED_MARK) for r in rows for c in r[1:]):
        notes.append(f'{RAISED_MARK} alarm raised in this block; {AFTER_ALARM_MARK} after the '
                     'alarm: the drift since the change')
    shown = len(rows)
    if shown < len(states):
        notes.append(f'{shown} of {len(states)} blocks shown (--every {every}, with the '
                     'alarms and the last)')
    return lines + notes


def alarm_lines(states: Sequence[DriftState], *, start_ns: int) -> list[str]:
    """Each alarm of the run: parameter, direction, since when, detected when, the change
    and its σ then and z."""
    final = states[-1]
    alarms: list[Alarm] = sorted(final.alarms, key=lambda a: a.detected_ns)
    if not alarms:
        return ['alarms: none']
    at_detection = {s.stamp_ns: s for s in states}
    lines = ['alarms:']
    for alarm in alarms:
        state = at_detection.get(alarm.detected_ns, final)
        p = state.parameters[alarm.index]
        direction = 'up' if alarm.sign > 0 else 'down'
        lines.append(
            f'  {CAUSES[p.name][0]} ({direction}): {change_text(p, alarm.change)} ± '
            f'{change_text(p, alarm.std, signed=False)} (z {p.z:+.1f}), the change began at '
            f'{_minutes(alarm.since_ns, start_ns):.1f} min, detected at '
            f'{_minutes(alarm.detected_ns, start_ns):.1f} min of driving')
    return lines


def _write_picture(path: str, run: Any) -> Path:
    from odom_laser_calib.io.picture import render_drift, write_report

    ref = run.reference
    image = render_drift(run.states, ref, start_ns=run.start_ns)
    text = {'odom_laser_calib.picture': 'drift',
            'odom_laser_calib.reference': f'{ref.source} (made {ref.made or "unknown"})'}
    return write_report(path, image, text={k: v.encode('latin-1', 'replace').decode('latin-1')
                                           for k, v in text.items()})


def run_monitor(args: argparse.Namespace) -> int:
    """Each ``--scan-topic`` against its laser in the reference (several: the reference's
    ``lasers:``, matched by topic: :func:`~odom_laser_calib.session.monitor.laser_references`);
    the exit status is the worst laser's."""
    from odom_laser_calib.io.reference_file import ReferenceFileError, read_reference
    from odom_laser_calib.session.monitor import laser_references

    configs, monitor = _configs(args)
    reference_path = args.reference or monitor.reference
    if not reference_path:
        raise ReferenceFileError('no reference calibration: give --reference '
                                 "calibration.yaml (a file that ~/save or 'odom-laser-calib "
                                 "bag' wrote), or monitor.reference in the params file")
    reference, reference_doc = read_reference(reference_path)
    scan_topics = args.scan_topic or ['/scan']
    if len(scan_topics) == 1:
        return _monitor_one(args, configs, monitor, reference, reference_doc, scan_topics[0],
                            args.picture)
    statuses = []
    for laser in laser_references(configs, reference_doc, Path(reference.source), scan_topics):
        print(f'== laser {laser.frame} ({laser.topic}) ==')
        picture = None if not args.picture else \
            str(Path(args.picture).with_stem(f'{Path(args.picture).stem}_{laser.frame}'))
        statuses.append(_monitor_one(args, laser.configs, monitor, laser.reference,
                                     laser.document, laser.topic, picture))
        print()
    return EXIT_DRIFT if EXIT_DRIFT in statuses else max(statuses)


def _monitor_one(args: argparse.Namespace, configs: dict[str, Any], monitor: MonitorConfig,
                 reference: Reference, reference_doc: dict[str, Any], scan_topic: str,
                 picture: str | None) -> int:
    from odom_laser_calib.session.monitor_bag import monitor_bag

    run = read_with_progress(args, PROG, lambda progress: monitor_bag(
        args.path, configs, monitor, reference, reference_doc, odom_topic=args.odom_topic,
        scan_topic=scan_topic,
        joint_states_topic=args.joint_states_topic or '/joint_states', progress=progress))
    for line in design_lines(reference, monitor):
        print(line)
    read = ', '.join(f'{topic} {n}' for topic, n in run.messages.items())
    print(f'messages read: {read}')
    print()
    if not run.states:
        print(f'status: {run.status.level.upper()} ({run.status.state}): {run.status.summary}')
        print(f'{PROG}: no block of driving was tested: the bag is too short or has too few '
              f'samples (a block is {monitor.block_s:g} s with at least '
              f'{monitor.min_block_samples} samples; monitor.block and '
              'monitor.min_block_samples in the params file)', file=sys.stderr)
        return EXIT_TOO_SHORT
    for line in drift_table(run.states, start_ns=run.start_ns, every=args.every):
        print(line)
    print()
    for line in alarm_lines(run.states, start_ns=run.start_ns):
        print(line)
    print()
    print(f'status: {run.status.level.upper()} ({run.status.state}): {run.status.summary}')
    if picture:
        print(f'wrote {_write_picture(picture, run)}')
    return EXIT_DRIFT if run.status.state in DRIFT_STATES else EXIT_OK

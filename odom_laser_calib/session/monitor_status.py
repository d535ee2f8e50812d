"""The drift monitor's status model: OK / WARN / ERROR, what changed, by how much, since
when, with what confidence and the likely cause; the node's ``/diagnostics`` and the
``monitor`` command say it. Built without ROS from a
:class:`~odom_laser_calib.core.drift.DriftState`."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Mapping, Sequence

from odom_laser_calib.config import MonitorConfig
from odom_laser_calib.core.drift import Alarm, DriftState, ParameterDrift, Reference
from odom_laser_calib.io.report import DRIFT_DISPLAY, RELATIVE_DRIFT, drift_text
from odom_laser_calib.session.status import ERROR, OK, WARN, CalibrationStatus

#: Parameter name → (what people call it, the likely cause of a change).
_LIKELY: dict[str, str] = {
    'wheel_radius_left': 'tyre pressure, wear or load on the left wheel?',
    'wheel_radius_right': 'tyre pressure, wear or load on the right wheel?',
    'wheel_base': 'the tyres touch the floor elsewhere: load, new or worn tyres?',
    'laser_x': 'the laser mount moved?',
    'laser_y': 'the laser mount moved?',
    'laser_yaw': 'the laser mount turned?',
}
CAUSES: dict[str, tuple[str, str]] = {name: (DRIFT_DISPLAY[name][0], cause)
                                      for name, cause in _LIKELY.items()}


def change_text(p: ParameterDrift, value: float | None = None, *, signed: bool = True) -> str:
    """A change (default: the drift) in display units: ``-0.52 %`` of the reference,
    ``+2.10 cm``, ``+0.45°`` (:func:`~odom_laser_calib.io.report.drift_text`)."""
    return drift_text(p.name, p.change if value is None else value, p.reference,
                      signed=signed)


def alarm_sentence(p: ParameterDrift, alarm: Alarm, reference: Reference, *,
                   now_ns: int) -> str:
    """E.g. "left wheel radius 0.52 % below the calibration of 2026-12-01 10:00 UTC (z 5.2,
    over the last 40 min): tyre pressure, wear or load on the left wheel?"."""
    label, cause = CAUSES[p.name]
    minutes = max(0.0, (now_ns - alarm.since_ns) * 1e-9 / 60.0)
    of = f' the calibration of {reference.made}' if reference.made else ' the calibration'
    if p.name in RELATIVE_DRIFT:
        size = change_text(p, abs(p.change), signed=False)
        where = 'below' if p.change < 0 else 'above'
        what = f'{label} {size} {where}{of}'
    else:
        what = f'{label} {change_text(p)} since{of}'
    text = f'{what} (z {p.z:.1f}, over the last {minutes:.0f} min): {cause}'
    if alarm.alternatives:
        names = ' or '.join(CAUSES[n][0] for n in alarm.alternatives)
        text += f' (or {names}: this driving cannot tell them apart)'
    return text


def does_not_fit(state: DriftState, config: MonitorConfig) -> bool:
    """The state is ``not_fitting``: more of the window's samples are outliers than
    ``monitor.max_outlier_fraction``."""
    return state.window_outlier_fraction > config.max_outlier_fraction


def not_fitting_text(state: DriftState, reference: Reference) -> str:
    """E.g. "85 % of the samples of the last 9 min do not fit the calibration of … at all:
    a wheel or the laser changed grossly, or it is not this robot's calibration"."""
    return (f'{100.0 * state.window_outlier_fraction:.0f} % of the samples of the last '
            f'{state.window_s / 60.0:.0f} min do not fit the calibration of '
            f'{reference.made or reference.source} at all: a wheel or the laser changed '
            'grossly, or it is not this robot\'s calibration')


def parameter_value(p: ParameterDrift) -> str:
    """One parameter's line: drift ± σ and z, or why it cannot be seen."""
    if not p.observable:
        return (f'not observable in this driving (σ {change_text(p, p.std, signed=False)} over '
                f'the window, a change of {change_text(p, p.design_size, signed=False)} needs '
                f'σ below it)')
    text = f'{change_text(p)} ± {change_text(p, p.std, signed=False)} (z {p.z:+.1f})'
    return text + (' CHANGED' if p.alarm is not None else '')


def monitor_status(state: DriftState | None, reference: Reference, config: MonitorConfig, *,
                   pending_samples: int, counts: Mapping[str, int],
                   received: Mapping[str, int], inputs: Mapping[str, str] | None = None,
                   input_problems: Sequence[str] = (),
                   accepted: Path | None = None, restarts: int = 0) -> CalibrationStatus:
    """The monitor's diagnostics. States: 'waiting_for_input', 'collecting' (before the
    first block), 'monitoring', 'drift' (a change found), 'not_fitting' (most samples do not
    fit the reference at all). ``restarts``: new epochs after the data time jumped back."""
    values: list[tuple[str, str]] = [('reference', reference.source or '(given)'),
                                     ('reference_made', reference.made or 'unknown')]
    if accepted is not None:
        values.append(('last_accepted', str(accepted)))
    for stream, text in (inputs or {}).items():
        values.append((f'input_{stream}', text))
    values.append(('received', ', '.join(f'{k} {v}' for k, v in sorted(received.items()))
                   or 'nothing'))
    rejected = {k: v for k, v in counts.items() if v and k != 'samples_collected'
                and not k.startswith('beams_')}
    if rejected:
        values.append(('rejected', ', '.join(f'{k} {v}' for k, v in sorted(rejected.items()))))
    if restarts:
        values.append(('restarted', f'{restarts} times: the data time jumped back (a /clock '
                                    'that restarted, a bag played again)'))
    waiting = bool(input_problems)
    if state is None:
        summary = '; '.join(input_problems) if waiting else (
            f'collecting the first block: {pending_samples} samples, a block is '
            f'{config.block_s:g} s of driving with at least {config.min_block_samples} samples')
        if restarts and not waiting:
            summary += ('; the test started afresh: the data time jumped back (a /clock that '
                        'restarted, a bag played again)')
        return CalibrationStatus(WARN if waiting else OK,
                                 'waiting_for_input' if waiting else 'collecting', summary,
                                 tuple(values))
    for p in state.parameters:
        values.append((p.name, parameter_value(p)))
    values += [
        ('blocks', str(state.blocks)), ('samples', str(state.samples)),
        ('outliers', f'{state.outliers} ({100.0 * state.window_outlier_fraction:.1f} % of '
                     'the window)'),
        ('window', f'{state.window_s / 60.0:.1f} min of driving'),
        ('noise', f'σ_x {state.noise_std[0] * 1e3:.2f} mm, σ_y {state.noise_std[1] * 1e3:.2f} '
                  f'mm, σ_θ {math.degrees(state.noise_std[2]):.3f}°'),
        ('design', f'tuned to changes of radius {100 * config.detect_radius_fraction:g} %, '
                   f'base '
                   f'{100 * config.detect_base_fraction:g} %, laser '
                   f'{100 * config.detect_position_m:g} cm, '
                   f'{math.degrees(config.detect_yaw_rad):.2f}°; false alarms at most '
                   f'{config.false_alarms_per_hour:g} per hour of driving (threshold '
                   f'{state.threshold:.1f})'),
    ]
    blind = [CAUSES[p.name][0] for p in state.parameters if not p.observable]
    alarmed = [p for p in state.parameters if p.alarm is not None]
    if does_not_fit(state, config):
        level, name = ERROR, 'not_fitting'
        summary = f'{not_fitting_text(state, reference)}: recalibrate'
    elif alarmed:
        big = any(abs(p.change) >= config.error_factor * p.design_size for p in alarmed)
        level, name = (ERROR if big else WARN), 'drift'
        summary = '; '.join(alarm_sentence(p, p.alarm, reference, now_ns=state.stamp_ns)
                            for p in alarmed if p.alarm is not None)
        summary += (' Recalibrate, or call ~/accept to take the monitor\'s estimate.'
                    if big else ' Check the robot, or call ~/accept to take the monitor\'s '
                    'estimate.')
    else:
        level, name = OK, 'monitoring'
        summary = (f'no change since the calibration of {reference.made or reference.source} '
                   f'({state.blocks} blocks, {state.samples} samples)')
        if blind:
            summary += f'; not observable in this driving: {", ".join(blind)}'
    if waiting:
        level = ERROR if level == ERROR else WARN
        summary = '; '.join(input_problems) + '; ' + summary
    return CalibrationStatus(level, name, summary, tuple(values))

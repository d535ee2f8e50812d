"""The status model of a calibration session, built without ROS: a level, a state, a one-line
summary (what is wrong, or what to drive next) and key-value pairs; the node's
``/diagnostics`` say it.

:func:`calibration_status` reads a :class:`~odom_laser_calib.pipeline.worker.WorkerStatus`
and the :class:`~odom_laser_calib.pipeline.calibrator.Calibrator`'s counters; the node turns
the :class:`CalibrationStatus` into a ``diagnostic_msgs/DiagnosticStatus``.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

from odom_laser_calib.core.convergence import Convergence
from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.core.fit_quality import noise_causes
from odom_laser_calib.io.report import DISPLAY, unexplained_line
from odom_laser_calib.pipeline.worker import WorkerStatus

OK, WARN, ERROR = 'ok', 'warn', 'error'


@dataclass(frozen=True)
class CalibrationStatus:
    """``level`` is OK, WARN or ERROR; ``state`` one of 'collecting', 'estimating',
    'waiting_for_input', 'converged', 'implausible', 'frozen'; ``values`` the key-value
    pairs, each key once."""

    level: str
    state: str
    summary: str
    values: tuple[tuple[str, str], ...]


def estimate_values(result) -> list[tuple[str, str]]:
    """``(name, 'value ± 1σ unit')`` for the six parameters, in display units."""
    out = []
    for name, v, s in zip(PARAM_NAMES, result.estimate.params, result.estimate.std):
        _, unit, k = DISPLAY[name]
        out.append((name, f'{v * k:.3f} ± {s * k:.3f} {unit}'))
    t = result.time_offset
    if t is not None:
        out.append(('time_offset', f'{t.value_s * 1e3:.2f} ± {t.std_s * 1e3:.2f} ms'
                    if t.estimated else f'{t.value_s * 1e3:.2f} ms (not estimated)'))
    return out


def laser_values(joint) -> list[tuple[str, str]]:
    """Several lasers (``core.joint.JointEstimate``): ``('laser.<frame>', 'x … ± …, y …,
    yaw … (topic)')`` of each laser in the joint estimate, why it is left out for the
    others."""
    out = []
    for o in joint.lasers:
        if o.frame not in joint.used:
            out.append((f'laser.{o.frame}', f'left out: {o.left_out} ({o.topic})'))
            continue
        est = joint.laser_estimate(o.frame)
        parts = []
        for name, v, sd in list(zip(PARAM_NAMES, est.params, est.std))[3:]:
            label, unit, k = DISPLAY[name]
            parts.append(f'{label.split()[-1]} {v * k:.3f} ± {sd * k:.3f} {unit}')
        out.append((f'laser.{o.frame}', f'{", ".join(parts)} ({o.topic})'))
    return out


def calibration_status(status: WorkerStatus, *, frozen: bool, counts: dict[str, int],
                       received: dict[str, int], missing: dict[str, int],
                       ignored: dict[str, int], worker_alive: bool,
                       inputs: Mapping[str, str] | None = None,
                       input_problems: Sequence[str] = (),
                       convergence: Convergence | None = None, mounting: str = '',
                       output_directory: str = '', last_save: str = '',
                       frozen_by_save: bool = True,
                       losses: Sequence[str] = ()) -> CalibrationStatus:
    """The diagnostics of the calibration: see the module docstring. ``counts`` are the
    rejections by reason (``Calibrator.all_counts``), ``received`` the messages per stream,
    ``missing`` the messages the stamps say were lost, ``ignored`` what was set aside on
    purpose (scans while frozen). ``inputs``: a status line per input stream;
    ``input_problems``: the missing inputs, each saying what to set
    (:mod:`odom_laser_calib.ros.input_watch`); ``convergence``: the estimate against the
    targets; ``mounting``: the upside-down diagnosis ('' when none,
    :func:`odom_laser_calib.core.mounting.upside_down_advice`); ``output_directory``: where
    ~/save writes; ``last_save``: the calibration.yaml of the last save ('' if none), which
    the summary names while the node is frozen by that save (``frozen_by_save``, not by a
    later ~/freeze);
    ``losses``: the dominant losses of scans and intervals with their causes
    (:func:`odom_laser_calib.pipeline.losses.explain_losses`), empty when little is lost.

    States, first that applies: 'frozen', 'implausible', 'converged' (every 1σ below its
    target), 'waiting_for_input' (a needed input is missing), 'estimating', 'collecting'."""
    result, plausible = status.result, status.plausibility
    implausible = result is not None and plausible is not None and not plausible.ok
    converged = result is not None and not implausible and convergence is not None and \
        convergence.converged
    waiting = bool(input_problems) and not frozen
    state = 'frozen' if frozen else 'implausible' if implausible else \
        'converged' if converged else 'waiting_for_input' if waiting else \
        'estimating' if result is not None else 'collecting'
    values = [('samples_collected', str(status.n_samples)),
              ('samples_evicted', str(counts.get('samples_evicted', 0))),
              ('samples_used', str(result.n_inliers if result else 0)),
              ('samples_rejected_as_outliers',
               str(result.n_samples - result.n_inliers if result else 0)),
              ('worker', 'running' if worker_alive else 'STOPPED')]
    values += [(f'input.{k}', v) for k, v in sorted((inputs or {}).items())]
    values += [(f'received.{k}', str(v)) for k, v in sorted(received.items())]
    values += [(f'missing.{k}', str(v)) for k, v in sorted(missing.items()) if v]
    values += [(f'ignored.{k}', str(v)) for k, v in sorted(ignored.items()) if v]
    values += [(f'rejected.{k}', str(v)) for k, v in sorted(counts.items())
               if k not in ('samples_collected', 'samples_evicted')
               and not k.startswith('beams_')]
    values += [(f'invalid_beams.{k[6:]}', str(v)) for k, v in sorted(counts.items())
               if k.startswith('beams_')]
    if result is not None:
        values += estimate_values(result)
        if result.joint is not None:
            values += laser_values(result.joint)
        values.append(('observability', result.observability.summary()))
        if result.fit is not None:
            values.append(('fit', unexplained_line(result.fit)))
            causes = noise_causes(result.fit)
            if causes:
                values.append(('noise_causes', '; '.join(causes)))
    if losses:
        values.append(('losses', '; '.join(losses)))
    if convergence is not None and result is not None:
        values.append(('convergence', convergence.summary()))
    if implausible:
        summary = (f'{plausible.summary()}. The estimate is not published; ~/save refuses it '
                   'unless output.save_implausible is true')
        values.append(('plausibility', plausible.summary()))
    elif frozen and result is not None:
        summary = result.observability.summary()
    elif converged:
        summary = convergence.summary()
    elif waiting:
        summary = '; '.join(input_problems)
    elif result is not None and convergence is not None:
        summary = convergence.summary()
    elif result is not None:
        summary = result.observability.summary()
    elif losses:
        summary = f'{status.n_samples} samples so far; most of the input is lost: ' + \
            '; '.join(losses)
    else:
        summary = (f'{status.n_samples} samples so far; drive straight runs, turns in place '
                   'and arcs')
    if status.error and not waiting:  # the last re-estimation failed: say why
        summary = f'{status.error} ({summary})' if result is None else \
            f'last re-estimation failed: {status.error}; the estimate shown is older'
    if status.error:
        values.append(('last_error', status.error))
    if mounting and not frozen:
        summary = f'{mounting} ({summary})'
        values.append(('mounting', mounting))
    if frozen and frozen_by_save and last_save:
        summary = f'saved {last_save}; {summary}'
    values.append(('advice', summary))
    if output_directory:
        values.append(('output_directory', output_directory))
    if last_save:
        values.append(('last_save', last_save))
    if implausible or not worker_alive or (mounting and not frozen):
        level = ERROR
    elif converged or (
            result is not None and result.observability.sufficient and not status.error
            and not waiting):
        level = OK
    else:
        level = WARN
    return CalibrationStatus(level=level, state=state, summary=f'{state}: {summary}',
                             values=tuple(values))

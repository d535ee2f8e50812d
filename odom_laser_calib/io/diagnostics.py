"""What the node's ``/diagnostics`` say, built without ROS: a level, a state, a one-line
summary (what is wrong, or what to drive next) and key-value pairs.

:func:`calibration_status` reads a :class:`~odom_laser_calib.pipeline.worker.WorkerStatus`
and the :class:`~odom_laser_calib.pipeline.calibrator.Calibrator`'s counters; the node turns
the :class:`CalibrationStatus` into a ``diagnostic_msgs/DiagnosticStatus``.
"""
from __future__ import annotations

from dataclasses import dataclass

from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.io.report import DISPLAY
from odom_laser_calib.pipeline.worker import WorkerStatus

OK, WARN, ERROR = 'ok', 'warn', 'error'


@dataclass(frozen=True)
class CalibrationStatus:
    """``level`` is OK, WARN or ERROR; ``state`` one of 'collecting', 'estimating',
    'implausible', 'frozen'; ``values`` the key-value pairs, each key once."""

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


def calibration_status(status: WorkerStatus, *, frozen: bool, counts: dict[str, int],
                       received: dict[str, int], missing: dict[str, int],
                       ignored: dict[str, int], worker_alive: bool) -> CalibrationStatus:
    """The diagnostics of the calibration: see the module docstring. ``counts`` are the
    rejections by reason (``Calibrator.all_counts``), ``received`` the messages per stream,
    ``missing`` the messages the stamps say were lost, ``ignored`` what was set aside on
    purpose (scans while frozen)."""
    result, plausible = status.result, status.plausibility
    implausible = result is not None and plausible is not None and not plausible.ok
    state = 'frozen' if frozen else 'implausible' if implausible else \
        'estimating' if result is not None else 'collecting'
    values = [('samples_collected', str(status.n_samples)),
              ('samples_evicted', str(counts.get('samples_evicted', 0))),
              ('samples_used', str(result.n_inliers if result else 0)),
              ('samples_rejected_as_outliers',
               str(result.n_samples - result.n_inliers if result else 0)),
              ('worker', 'running' if worker_alive else 'STOPPED')]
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
    if implausible:
        summary = (f'{plausible.summary()}. The estimate is not published; ~/save refuses it '
                   'unless output.save_implausible is true')
        values.append(('plausibility', plausible.summary()))
    elif result is not None:
        summary = result.observability.summary()
    else:
        summary = (f'{status.n_samples} samples so far; drive straight runs, turns in place '
                   'and arcs')
    if status.error:  # the last re-estimation failed: say why, beside the older estimate
        summary = f'{status.error} ({summary})' if result is None else \
            f'last re-estimation failed: {status.error}; the estimate shown is older'
        values.append(('last_error', status.error))
    values.append(('advice', summary))
    if implausible or not worker_alive:
        level = ERROR
    elif result is not None and result.observability.sufficient and not status.error:
        level = OK
    else:
        level = WARN
    return CalibrationStatus(level=level, state=state, summary=f'{state}: {summary}',
                             values=tuple(values))

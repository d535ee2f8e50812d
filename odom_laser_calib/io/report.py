"""Human-readable summaries of a calibration result."""
from __future__ import annotations

from typing import Mapping, Sequence

import math

import numpy as np

from odom_laser_calib.core.estimator import REFINEMENT_NOT_RUN, CalibrationResult
from odom_laser_calib.core.fit_quality import FitQuality, noise_causes
from odom_laser_calib.core.joint import JointEstimate
from odom_laser_calib.core.likelihood import PARAM_NAMES

#: Display label, unit, and the factor from SI (m, rad) to that unit, per parameter.
DISPLAY = {
    'wheel_radius_left': ('wheel radius left', 'mm', 1e3),
    'wheel_radius_right': ('wheel radius right', 'mm', 1e3),
    'wheel_base': ('wheel base', 'mm', 1e3),
    'laser_x': ('laser x', 'mm', 1e3),
    'laser_y': ('laser y', 'mm', 1e3),
    'laser_yaw': ('laser yaw', 'deg', float(np.rad2deg(1.0))),
}

#: The drift monitor's display: parameter → (label, unit); the radii and the base as a
#: percentage of the reference (:func:`drift_factor`).
DRIFT_DISPLAY: dict[str, tuple[str, str]] = {
    'wheel_radius_left': ('left wheel radius', '%'),
    'wheel_radius_right': ('right wheel radius', '%'),
    'wheel_base': ('wheel base', '%'),
    'laser_x': ('laser x', 'cm'), 'laser_y': ('laser y', 'cm'), 'laser_yaw': ('laser yaw', '°'),
}
#: The parameters whose drift is shown relative to the reference.
RELATIVE_DRIFT = ('wheel_radius_left', 'wheel_radius_right', 'wheel_base')


def drift_factor(name: str, reference: float) -> float:
    """Display units per SI unit of a drift of ``name``: percent of ``reference`` for the
    radii and the base, cm per m for the laser position, degrees per radian for the yaw."""
    if name in RELATIVE_DRIFT:
        return 100.0 / abs(reference)
    return 100.0 if name in ('laser_x', 'laser_y') else math.degrees(1.0)


def drift_text(name: str, value: float, reference: float, *, signed: bool = True) -> str:
    """A drift in display units: ``-0.52 %`` (of the reference), ``+2.10 cm``, ``+0.45°``."""
    unit = DRIFT_DISPLAY[name][1]
    sep = '' if unit == '°' else ' '
    return f'{value * drift_factor(name, reference):{"+.2f" if signed else ".2f"}}{sep}{unit}'


def format_table(params: Sequence[float], std: Sequence[float], *,
                 truth: Sequence[float] | None = None) -> str:
    """A fixed-width table: value and 1σ in display units; with ``truth``, also the error."""
    head = f'{"parameter":<20}{"value":>12}{"1σ":>10}'
    if truth is not None:
        head = f'{"parameter":<20}{"true":>12}{"estimate":>12}{"1σ":>10}{"error":>10}{"err/σ":>7}'
    lines = [head + '  unit']
    for i, name in enumerate(PARAM_NAMES):
        label, unit, k = DISPLAY[name]
        if truth is None:
            lines.append(f'{label:<20}{params[i] * k:>12.3f}{std[i] * k:>10.3f}  {unit}')
        else:
            err = params[i] - truth[i]
            lines.append(f'{label:<20}{truth[i] * k:>12.3f}{params[i] * k:>12.3f}'
                         f'{std[i] * k:>10.3f}{err * k:>10.3f}{err / std[i]:>7.2f}  {unit}')
    return '\n'.join(lines)


def time_offset_line(result: CalibrationResult) -> str:
    """One line on the laser-odometry time offset δ (laser stamp minus capture time)."""
    t = result.time_offset
    if t is None:
        return 'time offset: not estimated'
    if t.estimated:
        text = f'time offset (laser stamp − capture, odometry clock): {t.value_s * 1e3:+.2f} ± ' \
               f'{t.std_s * 1e3:.2f} ms'
        if not t.determined or t.drifting:
            return f'{text} ({t.note})'
        return (f'{text}, determined (σ of the six {t.std_inflation:.1%} above a known δ); '
                f'to stamp at capture, set the laser driver\'s time offset to '
                f'{-t.value_s:+.4f} s (or time_offset.initial {t.value_s:+.4f} here)')
    return f'time offset: {t.value_s * 1e3:+.2f} ms assumed ({t.note})' if t.note else \
        f'time offset: {t.value_s * 1e3:+.2f} ms assumed'


def unexplained_line(fit: FitQuality) -> str:
    """How much of the laser motion the wheels leave unexplained (``core.fit_quality``)."""
    return (f'unexplained by the wheels: {fit.unexplained_rotation:.2%} of the rotations, '
            f'{fit.unexplained_translation:.2%} of the translations')


def fit_lines(result: CalibrationResult) -> list[str]:
    """:func:`unexplained_line` and the noise's likely causes; nothing without a fit
    summary."""
    fit = result.fit
    if fit is None:
        return []
    return [unexplained_line(fit)] + [f'noise: {cause}' for cause in noise_causes(fit)]


def estimate_title(result: CalibrationResult) -> str:
    """Which estimate the table shows: the maximum-likelihood one when the refinement
    converged, else the closed form — with why, when a refinement ran and did not converge."""
    if result.refined:
        return 'maximum-likelihood estimate'
    if result.refinement == REFINEMENT_NOT_RUN:
        return 'closed-form estimate'
    return (f'closed-form estimate — maximum-likelihood refinement {result.refinement} (the '
            'closed form and its covariance are shown)')


def format_result(result: CalibrationResult, *, truth: Sequence[float] | None = None,
                  show_closed_form: bool = False,
                  laser_truths: Mapping[str, Sequence[float]] | None = None) -> str:
    """The result table plus samples, noise and the observability advice; with several
    lasers, :func:`format_lasers`."""
    est = result.estimate
    parts = [estimate_title(result), format_table(est.params, est.std, truth=truth)]
    if show_closed_form and result.refined:
        parts += ['', 'closed-form estimate',
                  format_table(result.closed_form.params, result.closed_form.std, truth=truth)]
    n = result.noise
    kind = 'estimated from residuals' if n.estimated else 'from the samples (RMS)'
    parts += ['',
              f'samples: {result.n_samples} ({result.n_inliers} inliers, '
              f'{result.n_samples - result.n_inliers} rejected as outliers)',
              f'scan-matching noise {kind}: σx {n.std[0] * 1e3:.2f} mm, σy {n.std[1] * 1e3:.2f} mm, '
              f'σθ {np.rad2deg(n.std[2]):.3f} deg; χ²/dof {n.chi2_per_dof:.2f}',
              *fit_lines(result),
              time_offset_line(result),
              f'observability: {result.observability.summary()} (linear step condition '
              f'{result.observability.linear_condition:.3g}, Fisher condition '
              f'{result.observability.fisher_condition:.3g})']
    if result.joint is not None:
        parts += ['', *format_lasers(result.joint, truths=laser_truths)]
    return '\n'.join(parts)


def format_lasers(joint: JointEstimate, *,
                  truths: Mapping[str, Sequence[float]] | None = None,
                  compact: bool = False) -> list[str]:
    """Every laser of a joint estimate: its pose ± σ (with ``truths``, frame → true x, y,
    yaw: err/σ), δ, samples, the agreement of its own wheels, or why it was left out; the
    wheels' σ against the best single laser's; each laser in the first one's frame; the
    cross-checks. ``compact``: the poses and the cross-checks' verdicts only (the picture)."""
    lines = ['lasers (one estimate: the wheels shared, a pose and a time offset each):']
    own_std = {}
    for o in joint.lasers:
        if o.result is not None:
            own_std[o.frame] = o.result.estimate.std[:3]
        if o.frame not in joint.used:
            lines.append(f'  {o.frame} ({o.topic or "?"}): left out: {o.left_out}')
            continue
        est = joint.laser_estimate(o.frame)
        p, sd = est.params[3:], est.std[3:]
        cells = [f'x {p[0] * 1e3:.2f} ± {sd[0] * 1e3:.2f} mm',
                 f'y {p[1] * 1e3:.2f} ± {sd[1] * 1e3:.2f} mm',
                 f'yaw {math.degrees(p[2]):.3f} ± {math.degrees(sd[2]):.3f}°']
        truth = None if truths is None else truths.get(o.frame)
        if truth is not None:
            err = p - np.asarray(truth, dtype=float)
            err[2] = (err[2] + math.pi) % (2 * math.pi) - math.pi
            cells.append('err/σ ' + ' '.join(f'{e / s:+.2f}' for e, s in zip(err, sd)))
        t = o.result.time_offset if o.result is not None else None
        if compact:
            lines.append(f'  {o.frame}: ' + ', '.join(cells))
            continue
        if t is not None:
            cells.append(f'δ {t.value_s * 1e3:+.2f} ± {t.std_s * 1e3:.2f} ms')
        cells.append(f'{o.result.n_inliers} samples' if o.result is not None else '')
        if o.disagreement_chi2 is not None:
            cells.append(f'its wheels χ² {o.disagreement_chi2:.1f} against the others\'')
        if o.result is not None and not o.result.observability.sufficient:
            cells.append(f'observability: {o.result.observability.summary()}')
        lines.append(f'  {o.frame} ({o.topic or "?"}): ' + ', '.join(c for c in cells if c))
    if compact:
        return lines + [f'  cross-check {c.b} in {c.a}: ' + (
            'no verdict' if c.agree is None else 'agrees' if c.agree else 'DISAGREES')
            for c in joint.cross_checks]
    joint_std = np.sqrt(np.diag(joint.covariance)[:3])
    if own_std:
        best = min(own_std, key=lambda f: float(np.prod(own_std[f])))
        lines.append('  wheel σ (r_L, r_R, b): joint ' + ' / '.join(
            f'{v * 1e3:.4f}' for v in joint_std) + f' mm; best single laser ({best}) ' +
            ' / '.join(f'{v * 1e3:.4f}' for v in own_std[best]) + ' mm')
    for other in joint.used[1:]:
        rel, cov = joint.relative_pose(joint.used[0], other)
        sd = np.sqrt(np.diag(cov))
        lines.append(f'  {other} in {joint.used[0]}: x {rel[0] * 1e3:.2f} ± {sd[0] * 1e3:.2f} mm, '
                     f'y {rel[1] * 1e3:.2f} ± {sd[1] * 1e3:.2f} mm, yaw '
                     f'{math.degrees(rel[2]):.3f} ± {math.degrees(sd[2]):.3f}°')
    lines += [f'  cross-check: {c.summary()}' for c in joint.cross_checks]
    return lines

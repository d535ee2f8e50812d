"""The plausibility gate: is a finished estimate a calibration of a robot, or of a mistake?

The estimator's covariance is honest only when the model fits: laser and wheel motions of
the same intervals, in the right frames and units. When the inputs are mismatched (odometry
slower than the laser and intervals paired wrongly, lagging or wrong stamps, a wrong nominal
value or unit, a laser on another robot), the closed form still returns six numbers, often
with small σ. This check looks at what such mistakes leave behind, each against a wide
bound from :class:`~odom_laser_calib.config.PlausibilityConfig`, and says what to check:

- radii or base far from the nominal values the robot's odometry uses, or left and right
  radii far apart;
- wheel motions that leave much of the laser motions unexplained (``core.fit_quality``):
  the laser and the wheels do not measure the same motion. Not the noise level: a real robot
  with slow odometry, receive-time stamps and slipping wheels is noisy but consistent, and
  its covariance says so;
- a χ² per degree of freedom far above 1 with given covariances, or few inliers;
- a laser far from the robot;
- a time offset δ at the end of its search range: the true one is beyond it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from odom_laser_calib.config import PlausibilityConfig
from odom_laser_calib.core.estimator import CalibrationResult

#: What to check when the laser and wheel motions disagree.
_INPUT_HINT = ('check the odometry and scan rates and stamps (both on one clock), the '
               'frames (base_frame, laser_frame) and the units of the wheel values')


@dataclass(frozen=True)
class Plausibility:
    """``problems``: one sentence per failed check, each saying what to check; empty when
    the result is plausible."""

    problems: tuple[str, ...]

    @property
    def ok(self) -> bool:
        return not self.problems

    def summary(self) -> str:
        return 'plausible' if self.ok else 'implausible: ' + '; '.join(self.problems)


def assess_plausibility(result: CalibrationResult, *, nominal_wheel_radius_m: float | None,
                        nominal_wheel_base_m: float | None,
                        config: PlausibilityConfig = PlausibilityConfig()) -> Plausibility:
    """Check ``result`` against the nominal values [m] its odometry was integrated with
    (None when unknown, e.g. a sample file of the reference format: those checks are
    skipped)."""
    r_l, r_r, b, lx, ly, _ = (float(v) for v in result.estimate.params)
    problems = []
    k = config.max_nominal_ratio
    radius_ratios = (1.0, 1.0) if nominal_wheel_radius_m is None else \
        (r_l / nominal_wheel_radius_m, r_r / nominal_wheel_radius_m)
    if not all(1.0 / k <= q <= k for q in radius_ratios):
        problems.append(f'the wheel radii {r_l * 1e3:.1f} / {r_r * 1e3:.1f} mm are '
                        f'{radius_ratios[0]:.2f}× / {radius_ratios[1]:.2f}× the nominal '
                        f'{nominal_wheel_radius_m * 1e3:.1f} mm: check '
                        'odometry.nominal_wheel_radius (the radius, not the diameter, in '
                        'metres, as the robot\'s odometry uses it)')
    base_ratio = 1.0 if nominal_wheel_base_m is None else b / nominal_wheel_base_m
    if not 1.0 / k <= base_ratio <= k:
        problems.append(f'the wheel base {b * 1e3:.1f} mm is {base_ratio:.2f}× the nominal '
                        f'{nominal_wheel_base_m * 1e3:.1f} mm: check odometry.nominal_wheel_base '
                        '(the distance between the wheel centres, in metres, as the robot\'s '
                        'odometry uses it)')
    left_right = r_l / r_r
    if not 1.0 / config.max_left_right_ratio <= left_right <= config.max_left_right_ratio:
        problems.append(f'the left and right wheel radii differ by a factor {left_right:.2f}: '
                        'check the wheel joints and encoder scaling, or ' + _INPUT_HINT)
    noise = result.noise
    fit = result.fit
    if fit is not None and max(fit.unexplained_rotation,
                               fit.unexplained_translation) > config.max_unexplained_fraction:
        problems.append(f'the wheel motions leave {fit.unexplained_rotation:.0%} of the laser\'s '
                        f'rotations and {fit.unexplained_translation:.0%} of its translations '
                        'unexplained (noise leaves a few percent): the laser and the wheels do '
                        'not measure the same motion; ' + _INPUT_HINT)
    offset = result.time_offset
    if offset is not None and offset.estimated and offset.at_limit:
        problems.append(f'the time offset came out at the end of its search range '
                        f'({offset.value_s * 1e3:+.1f} ms): the scan and odometry stamps are '
                        'farther apart than time_offset.max (another clock, or intervals '
                        'paired wrongly); if the laser\'s stamps really lag that much, raise '
                        'time_offset.max')
    if not noise.estimated and noise.chi2_per_dof > config.max_chi2_per_dof:
        problems.append(f'the residuals are {noise.chi2_per_dof:.1f}× the given covariances '
                        '(χ²/dof): the model does not fit; ' + _INPUT_HINT)
    fraction = result.n_inliers / max(result.n_samples - result.n_excluded, 1)
    if fraction < config.min_inlier_fraction:
        problems.append(f'only {fraction:.0%} of the samples fit the model (inliers): wheel '
                        'slip on most of the drive, or ' + _INPUT_HINT)
    distance_m = float(np.hypot(lx, ly))
    if distance_m > config.max_laser_distance_wheel_bases * b:
        problems.append(f'the laser came out {distance_m:.2f} m from the robot\'s origin: '
                        'check that the scans come from this robot\'s laser')
    return Plausibility(tuple(problems))

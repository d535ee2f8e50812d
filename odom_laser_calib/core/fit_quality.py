"""How well the wheel motions explain the laser motions, and what the misfit grows with.

The plausibility gate needs evidence that the laser and the wheels do *not* measure the same
motion (mispaired intervals, another clock, another sensor's frame), not a noise level: a real
robot with 5–10 Hz odometry, receive-time stamps and slipping wheels has 10–35 mm of
honest misfit per keyframe interval, and the covariance already accounts for it (Censi et al.
2013, Sec. VI). Two measures tell the cases apart:

- **unexplained fraction** ``U = Σ_k |e_k|² / Σ_k |s_k|²`` over the inliers, per part
  (rotation θ; translation x, y), with ``e_k`` the residual of eq. (2) and ``s_k`` the
  measured laser motion. Noise leaves a small fraction of the motion unexplained (the rover's
  1.2° against 15° turns is 0.6 %); laser motions of other intervals, another clock or another
  body leave most of it (a pairing shifted by one interval: U of order 0.5 or more).
- **what the misfit grows with**: a least-squares fit of the per-sample squared residuals to
  ``a + c · q²`` with ``q`` the sample's mean speed (translation) or turn rate (rotation).
  The share ``c · mean(q²) / mean(e²)`` of the misfit that grows with speed names the most
  likely cause of honest noise: stamps that jitter or lag, or odometry too slow for the speed
  (grows with speed), against scan-matching noise (does not).
- **scans paired with a neighbouring odometry message**: the residual along the travel over
  the mean speed is a time error ``τ_k``; when scans are paired with the message before or
  after the right one, ``τ`` gathers near ± one odometry period P as well as near 0 (a
  logger that writes each scan in the tick of some odometry message). The density of
  ``|τ|/P`` in ``[0.8, 1.2]`` against that in ``[0.35, 0.65]`` (:func:`neighbour_pairing`)
  is below 1 for any misfit that falls off from 0, and 2.8 for ACES' scans moved by ±1
  period at random.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from odom_laser_calib.core.samples import MotionSamples


@dataclass(frozen=True)
class FitQuality:
    """``unexplained_rotation``, ``unexplained_translation``: the fractions U above [-];
    ``speed_share_translation``, ``turn_share_rotation``: the share of the mean squared
    misfit that grows with the speed [m/s] or the turn rate [rad/s] of the sample, in [0, 1];
    ``outlier_fraction``: the samples the estimator dropped as outliers [-];
    ``neighbour_pairing``: :func:`neighbour_pairing`'s density ratio (None: the odometry
    period is unknown, or too few moving samples), ``odometry_period_s`` the period."""

    unexplained_rotation: float
    unexplained_translation: float
    speed_share_translation: float
    turn_share_rotation: float
    outlier_fraction: float
    neighbour_pairing: float | None = None
    odometry_period_s: float | None = None

    @property
    def mispaired(self) -> bool:
        """The time errors gather near ± one odometry period (see the module docstring)."""
        return self.neighbour_pairing is not None and \
            self.neighbour_pairing > MISPAIRING_DENSITY_RATIO

    def to_dict(self) -> dict[str, Any]:
        return {'unexplained_rotation': self.unexplained_rotation,
                'unexplained_translation': self.unexplained_translation,
                'speed_share_translation': self.speed_share_translation,
                'turn_share_rotation': self.turn_share_rotation,
                'outlier_fraction': self.outlier_fraction,
                'neighbour_pairing': self.neighbour_pairing, 'mispaired': self.mispaired}


def assess_fit(samples: MotionSamples, e: NDArray[np.float64], inliers: NDArray[np.bool_],
               allowed: NDArray[np.bool_]) -> FitQuality:
    """The fit quality of residuals ``e`` (N, 3) of ``samples`` over ``inliers`` (N,);
    ``allowed`` (N,) the samples the estimator could use (the rest were excluded)."""
    s = samples.laser_motion[inliers]
    r = e[inliers]
    dt = np.maximum(samples.duration_s[inliers], 1.0e-9)
    rot = float(np.sum(r[:, 2] ** 2) / max(float(np.sum(s[:, 2] ** 2)), 1e-300))
    trans = float(np.sum(r[:, :2] ** 2) / max(float(np.sum(s[:, :2] ** 2)), 1e-300))
    speed = np.hypot(s[:, 0], s[:, 1]) / dt
    turn = np.abs(s[:, 2]) / dt
    n_allowed = max(int(allowed.sum()), 1)
    period = None if samples.odometry_period_s is None else \
        float(np.nanmedian(samples.odometry_period_s))
    pairing = None if period is None or not period > 0.0 else \
        neighbour_pairing(samples.laser_motion[allowed], e[allowed],
                          samples.duration_s[allowed], period)
    return FitQuality(rot, trans, growth_share(np.sum(r[:, :2] ** 2, axis=1), speed),
                      growth_share(r[:, 2] ** 2, turn),
                      1.0 - float(inliers.sum()) / n_allowed, pairing, period)


def neighbour_pairing(laser_motion: NDArray[np.float64], e: NDArray[np.float64],
                      duration_s: NDArray[np.float64], period_s: float) -> float | None:
    """How much more often a sample's time error ``τ = e_along / v̄`` (the residual along
    the laser's measured translation over its mean speed) lies near ± one odometry period
    than half-way: the density of ``|τ| / period`` in [0.8, 1.2] over that in [0.35, 0.65],
    over the samples that translate (:data:`MIN_PAIRING_TRAVEL_M`); None with fewer than
    :data:`MIN_PAIRING_SAMPLES` of them. Every sample counts (outliers too: mispaired samples
    are the estimator's outliers first)."""
    travel = np.hypot(laser_motion[:, 0], laser_motion[:, 1])
    moving = travel > MIN_PAIRING_TRAVEL_M
    if int(moving.sum()) < MIN_PAIRING_SAMPLES:
        return None
    along = np.sum(e[moving, :2] * laser_motion[moving, :2], axis=1) / travel[moving]
    u = np.abs(along / (travel[moving] / np.maximum(duration_s[moving], 1e-9))) / period_s
    near = np.count_nonzero((u >= 0.8) & (u <= 1.2)) / 0.4
    half = np.count_nonzero((u >= 0.35) & (u <= 0.65)) / 0.3
    return float(near / max(half, 1.0 / 0.3))


def growth_share(e2: NDArray[np.float64], q: NDArray[np.float64]) -> float:
    """The share of ``mean(e2)`` that the fit ``e2 ≈ a + c · q²`` (least squares, a, c ≥ 0)
    puts on the ``q²`` term, in [0, 1]; 0 when q does not vary."""
    q2 = q ** 2
    mean_e2 = float(np.mean(e2)) if e2.size else 0.0
    spread = float(np.var(q2)) if q2.size else 0.0
    if mean_e2 <= 0.0 or spread <= 0.0:
        return 0.0
    c = float(np.mean((q2 - q2.mean()) * (e2 - e2.mean()))) / spread
    c = min(max(c, 0.0), mean_e2 / max(float(q2.mean()), 1e-300))  # keeps a ≥ 0
    return c * float(q2.mean()) / mean_e2


#: A share of the misfit above this that grows with speed (or turn rate) names that cause.
GROWTH_CAUSE_SHARE = 0.5
#: More outliers than this fraction name wheel slip or bad matches.
SLIP_OUTLIER_FRACTION = 0.05
#: Time errors this much denser near ± one odometry period than half-way say the scans are
#: paired with a neighbouring odometry message (2.8 for ACES' scans moved by ±1 period;
#: 0.3 for those stamped in the nearest odometry message's tick) [-].
MISPAIRING_DENSITY_RATIO = 1.5
#: The mispairing check uses samples that translate more than this [m] ...
MIN_PAIRING_TRAVEL_M = 0.05
#: ... and needs this many of them.
MIN_PAIRING_SAMPLES = 50


def noise_causes(fit: FitQuality) -> tuple[str, ...]:
    """The most likely causes of the misfit, each with what would lower it; empty when
    nothing stands out (the scan matcher's own noise: range noise, the surroundings)."""
    causes = []
    if fit.speed_share_translation > GROWTH_CAUSE_SHARE or \
            fit.turn_share_rotation > GROWTH_CAUSE_SHARE:
        causes.append(
            f'{fit.speed_share_translation:.0%} of the translation misfit grows with speed and '
            f'{fit.turn_share_rotation:.0%} of the rotation misfit with turn rate: stamps that '
            'jitter or are taken on receipt, or odometry too slow for the speed (drivers that '
            'stamp at capture, or faster odometry, would lower it)')
    if fit.mispaired:
        causes.append(
            f'the misfit along the travel gathers near ± one odometry period of travel '
            f'({fit.neighbour_pairing:.1f} times as dense there as half-way, period '
            f'{fit.odometry_period_s * 1e3:.0f} ms): scans are paired with a neighbouring '
            'odometry message, their stamps jitter by a period (a logger that writes each '
            'scan in the tick of an odometry message). Stamp the scans at capture, in the '
            'driver, or publish odometry faster: the jitter is its period')
    if fit.outlier_fraction > SLIP_OUTLIER_FRACTION:
        causes.append(f'{fit.outlier_fraction:.0%} of the samples are outliers: wheel slip or '
                      'failed scan matches (a floor with more grip, or slower turns in place, '
                      'would lower it)')
    return tuple(causes)

"""Which parameter directions the data leaves weak, and what to drive to fix them.

Sec. V of Censi et al. (2013): the parameters are observable when the samples contain at
least two different left/right wheel speed ratios, with both rotation and translation. Here the
check is quantitative. A parameter is *weak* when it lies in a direction of the Fisher
information (normalised to a correlation matrix) that is much weaker than the strongest, or
when its 1σ exceeds the precision a user needs (:class:`~odom_laser_calib.config.PrecisionConfig`).
The advice is then an experiment design: for each candidate motion — straight runs, turns in
place, arcs of two curvatures — the Fisher information of a batch of such keyframes (predicted
at the current estimate and noise) is added, and the motions that shrink the weak parameters' σ
the most are recommended. With nothing weak there is no advice: the report says that every
parameter is better than its target. A report of a recording (``recorded``), which cannot be
driven again, words the same advice as what to record next time.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from odom_laser_calib.config import PrecisionConfig
from odom_laser_calib.core.likelihood import PARAM_NAMES, jacobian
from odom_laser_calib.core.samples import MotionSamples

#: A normalised Fisher eigenvalue below this fraction of the largest marks a weak direction.
WEAK_EIGENVALUE_RATIO = 1.0e-3
#: Wheel-space direction tolerance [rad] for calling a sample straight or a turn in place.
_MOTION_CLASS_TOL_RAD = 0.1

ADVICE = {
    'curvature': 'drive arcs of different curvature (gentle and tight curves, left and right)',
    'rotation': 'turn in place, in both directions',
    'translation': 'drive straight, forwards and backwards',
}
#: A candidate motion is advised when it cuts the weak parameters' summed (σ/bound)² by this.
MIN_ADVICE_GAIN = 0.25
#: Candidate keyframe motions: (action, travel [m], turn [rad]) of one keyframe.
_CANDIDATES = {
    'translation': ((0.3, 0.0), (-0.3, 0.0)),
    'rotation': ((0.0, np.deg2rad(30.0)), (0.0, -np.deg2rad(30.0))),
    'curvature': ((0.3, 1.0), (0.3, -1.0), (0.3, 0.3), (0.3, -0.3)),
}


@dataclass(frozen=True)
class ObservabilityReport:
    """Conditioning of the problem and what to drive next.

    ``linear_condition``: condition number of step 1 (J21, J22); ``fisher_condition``:
    condition number of the Fisher information normalised to a correlation matrix;
    ``weak_parameters``: parameters in a weak direction or above their ``precision`` target
    (others, such as ``'time_offset'``, may be appended with their advice);
    ``advice``: actions for the driver, each an imperative ('turn in place, …'), empty when
    the data is sufficient; ``motion``: counts of straight, in-place and arc samples, and
    distinct curvatures; ``precision``: the targets; ``recorded``: the samples are a
    recording, and :meth:`summary` words the advice as what to record next time.
    """

    linear_condition: float
    fisher_condition: float
    weak_parameters: tuple[str, ...]
    advice: tuple[str, ...]
    motion: dict[str, int]
    precision: PrecisionConfig = PrecisionConfig()
    recorded: bool = False

    @property
    def sufficient(self) -> bool:
        return not self.advice

    def summary(self) -> str:
        """'all parameters determined to better than the targets (…)', or the weak
        parameters and what to drive for them ('to improve laser x (1σ targets: …): turn in
        place, …'); for a recording '…, in the next recording: turn in place, …'."""
        targets = target_summary(self.precision)
        if self.sufficient:
            return f'all parameters determined to better than the targets ({targets})'
        weak = ', '.join(name.replace('_', ' ') for name in self.weak_parameters)
        if set(self.weak_parameters) & set(PARAM_NAMES):
            weak += f' (1σ targets: {targets})'
        lead = f'to improve {weak}'.rstrip()
        if self.recorded:
            lead += ', in the next recording'
        return f'{lead}: ' + '; '.join(self.advice)

    def to_dict(self) -> dict[str, Any]:
        return {'linear_condition': self.linear_condition,
                'fisher_condition': self.fisher_condition,
                'weak_parameters': list(self.weak_parameters), 'advice': list(self.advice),
                'summary': self.summary(), 'motion': dict(self.motion)}


def target_summary(precision: PrecisionConfig) -> str:
    """The targets in display units: 'radius 0.1 %, base 0.5 %, laser 5 mm and 0.2°'."""
    return (f'radius {precision.wheel_radius_std_fraction * 100:.3g} %, base '
            f'{precision.wheel_base_std_fraction * 100:.3g} %, laser '
            f'{precision.laser_position_std_m * 1e3:.3g} mm and '
            f'{np.rad2deg(precision.laser_yaw_std_rad):.3g}°')


def target_std(params: NDArray[np.float64], precision: PrecisionConfig) -> NDArray[np.float64]:
    """The target 1σ of the six parameters at ``params``, PARAM_NAMES order [m ×5, rad]:
    the radii and the base relative to their estimate, the laser pose absolute."""
    r_l, r_r, b = np.abs(params[:3])
    return np.array([precision.wheel_radius_std_fraction * r_l,
                     precision.wheel_radius_std_fraction * r_r,
                     precision.wheel_base_std_fraction * b, precision.laser_position_std_m,
                     precision.laser_position_std_m, precision.laser_yaw_std_rad])


def classify_motions(samples: MotionSamples,
                     selected: NDArray[np.bool_] | None = None) -> dict[str, int]:
    """Count (selected) samples by the direction of their wheel rotations (Φ_L, Φ_R), modulo
    sign, and the arcs' distinct curvature classes (10° bins of that direction)."""
    phi = samples.wheel_totals_rad if selected is None else samples.wheel_totals_rad[selected]
    psi = np.arctan2(phi[:, 1], phi[:, 0]) % np.pi
    straight = np.abs(psi - np.pi / 4) < _MOTION_CLASS_TOL_RAD
    in_place = np.abs(psi - 3 * np.pi / 4) < _MOTION_CLASS_TOL_RAD
    arcs = ~(straight | in_place)
    bins = np.unique(np.floor(psi[arcs] / (np.pi / 18)).astype(int))
    return {'straight': int(straight.sum()), 'in_place': int(in_place.sum()),
            'arcs': int(arcs.sum()), 'arc_curvature_classes': int(bins.size)}


def _candidate_samples(kind: str, params: NDArray[np.float64]) -> MotionSamples:
    """Keyframes of one candidate motion, as wheel rotations under the current estimate."""
    r_l, r_r, b = params[:3]
    steps = []
    for travel_m, turn_rad in _CANDIDATES[kind]:
        steps.append([(travel_m - 0.5 * b * turn_rad) / r_l,
                      (travel_m + 0.5 * b * turn_rad) / r_r, 1.0])
    n = len(steps)
    return MotionSamples(np.array(steps), np.arange(n + 1, dtype=np.int64), np.zeros((n, 3)))


def _weak_score(covariance: NDArray, weak_idx: NDArray, bounds: NDArray) -> float:
    return float(np.sum(np.diag(covariance)[weak_idx] / bounds[weak_idx] ** 2))


def advise(params: NDArray[np.float64], covariance: NDArray[np.float64],
           weak_idx: NDArray[np.int64], bounds: NDArray[np.float64], *,
           noise_std: NDArray[np.float64], n_samples: int) -> list[str]:
    """The candidate motions (keys of ADVICE), best first, that cut the weak score enough."""
    fisher = np.linalg.pinv(covariance)
    before = _weak_score(covariance, weak_idx, bounds)
    batch = max(10, n_samples // 5)
    gains = {}
    for kind in _CANDIDATES:
        cand = _candidate_samples(kind, params)
        jw = (jacobian(params, cand) / noise_std[None, :, None]).reshape(-1, len(PARAM_NAMES))
        added = fisher + batch / len(cand) * (jw.T @ jw)
        after = _weak_score(np.linalg.pinv(added), weak_idx, bounds)
        gains[kind] = 1.0 - after / before
    ranked = sorted(gains, key=gains.get, reverse=True)
    return [k for k in ranked if gains[k] >= MIN_ADVICE_GAIN] or ranked[:1]


def assess_observability(samples: MotionSamples, inliers: NDArray[np.bool_],
                         params: NDArray[np.float64], covariance: NDArray[np.float64], *,
                         linear_condition: float, noise_std: NDArray[np.float64],
                         precision: PrecisionConfig = PrecisionConfig()
                         ) -> ObservabilityReport:
    """Build the report from the inlier samples, the estimate and its covariance (6×6), and
    the per-sample scan-matching noise (σ_x [m], σ_y [m], σ_θ [rad]); a parameter is weak
    above its ``precision`` target or in a weak direction."""
    std = np.sqrt(np.maximum(np.diag(covariance), 0.0))
    fisher = np.linalg.pinv(covariance)
    d = np.sqrt(np.maximum(np.diag(fisher), np.finfo(float).tiny))
    evals, evecs = np.linalg.eigh(fisher / np.outer(d, d))
    evals = np.maximum(evals, 0.0)
    fisher_condition = float(evals[-1] / evals[0]) if evals[0] > 0 else float('inf')
    bounds = target_std(params, precision)
    weak = std > bounds
    for lam, vec in zip(evals, evecs.T):
        if lam < WEAK_EIGENVALUE_RATIO * evals[-1]:
            weak |= np.abs(vec) > 0.3
    weak_idx = np.flatnonzero(weak)
    needs = [] if weak_idx.size == 0 else advise(
        params, covariance, weak_idx, bounds, noise_std=np.asarray(noise_std, dtype=float),
        n_samples=int(inliers.sum()))
    return ObservabilityReport(linear_condition=float(linear_condition),
                               fisher_condition=fisher_condition,
                               weak_parameters=tuple(PARAM_NAMES[i] for i in weak_idx),
                               advice=tuple(ADVICE[k] for k in needs),
                               motion=classify_motions(samples, inliers),
                               precision=precision)

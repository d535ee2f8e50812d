"""When to stop driving: every parameter's 1σ below its target (``ConvergenceConfig``).

While a parameter is above its target, the advice is the experiment design of
:func:`~odom_laser_calib.core.observability.advise` with the targets as the bounds: the candidate
motions (straight runs, turns in place, arcs) whose Fisher information, added to the current
one, shrinks the remaining parameters' σ the most. The number of further samples is the
Cramér–Rao scaling σ ∝ 1/√N at the current mix of motions: N · ((σ/target)² − 1) for the worst
parameter, a rough guide rather than a promise.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from odom_laser_calib.config import ConvergenceConfig
from odom_laser_calib.core.estimator import CalibrationResult
from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.core.observability import ADVICE, advise


@dataclass(frozen=True)
class Convergence:
    """``ratios``: σ / target per parameter (PARAM_NAMES order); ``remaining``: the parameters
    above their target, worst first; ``advice``: what to drive for them (ADVICE texts);
    ``more_samples``: about how many more samples bring the worst one to its target, and at
    least to ``min_samples`` (0 when converged); ``n_samples``: the estimate's inliers."""

    ratios: dict[str, float]
    remaining: tuple[str, ...]
    advice: tuple[str, ...]
    more_samples: int
    std: dict[str, float]
    targets: dict[str, float]
    n_samples: int = 0
    min_samples: int = 0

    @property
    def converged(self) -> bool:
        return not self.remaining and self.n_samples >= self.min_samples

    def summary(self) -> str:
        if self.converged:
            return 'call ~/save (every 1σ is below its convergence.target_std)'
        if not self.remaining:
            return (f'every 1σ is below its target, on {self.n_samples} samples of the '
                    f'{self.min_samples} convergence.min_samples asks for: keep driving '
                    f'(about {self.more_samples} more)')
        above = ', '.join(f'{name} {_fmt(name, self.std[name])} > {_fmt(name, self.targets[name])}'
                          for name in self.remaining)
        return (f'1σ above target: {above}; to reach it: {"; ".join(self.advice)} '
                f'(about {self.more_samples} more samples at the current mix)')


def _named(c: Convergence, frame: str) -> Convergence:
    """``c`` with its laser parameters named after the laser ``frame``."""
    def name(n: str) -> str:
        return f'{frame}.{n}' if n.startswith('laser_') else n
    return replace(c, remaining=tuple(name(n) for n in c.remaining),
                   std={**c.std, **{name(n): v for n, v in c.std.items()}},
                   targets={**c.targets, **{name(n): v for n, v in c.targets.items()}})


def _fmt(name: str, value: float) -> str:
    return f'{math.degrees(value):.3g}°' if name.endswith('yaw') else f'{value * 1e3:.3g} mm'


def target_std(config: ConvergenceConfig) -> NDArray[np.float64]:
    """The target 1σ of the six parameters, PARAM_NAMES order [m, m, m, m, m, rad]."""
    return np.array([config.wheel_radius_std_m, config.wheel_radius_std_m,
                     config.wheel_base_std_m, config.laser_position_std_m,
                     config.laser_position_std_m, config.laser_yaw_std_rad])


def assess_convergence(result: CalibrationResult,
                       config: ConvergenceConfig = ConvergenceConfig()) -> Convergence:
    """Compare ``result``'s 1σ with the targets; advise on the parameters above them. With
    several lasers (``result.joint``) every laser in the estimate must converge: the laser
    that needs the most samples is reported, its parameters named ``<frame>.laser_x`` …."""
    joint = result.joint
    if joint is not None and len(joint.used) > 1:
        worst: Convergence | None = None
        for frame in joint.used:
            own = joint.outcome(frame).result
            assert own is not None
            c = assess_convergence(replace(own, estimate=joint.laser_estimate(frame),
                                           joint=None), config)
            if worst is None or (c.converged, -c.more_samples) < (worst.converged,
                                                                   -worst.more_samples):
                worst = _named(c, frame) if frame != joint.used[0] else c
        assert worst is not None
        return worst
    targets = target_std(config)
    std = np.asarray(result.estimate.std, dtype=float)
    ratios = std / targets
    order = np.argsort(-ratios)
    above = [int(i) for i in order if ratios[i] > 1.0]
    advice: tuple[str, ...] = ()
    more = 0
    if above:
        kinds = advise(result.estimate.params, result.estimate.covariance,
                       np.array(sorted(above)), targets,
                       noise_std=np.asarray(result.noise.std, dtype=float),
                       n_samples=result.n_inliers)
        advice = tuple(ADVICE[k] for k in kinds)
        more = int(math.ceil(result.n_inliers * (float(ratios[above[0]]) ** 2 - 1.0)))
    more = max(more, config.min_samples - result.n_inliers)
    return Convergence(ratios={n: float(r) for n, r in zip(PARAM_NAMES, ratios)},
                       remaining=tuple(PARAM_NAMES[i] for i in above), advice=advice,
                       more_samples=more,
                       std={n: float(s) for n, s in zip(PARAM_NAMES, std)},
                       targets={n: float(t) for n, t in zip(PARAM_NAMES, targets)},
                       n_samples=result.n_inliers, min_samples=config.min_samples)

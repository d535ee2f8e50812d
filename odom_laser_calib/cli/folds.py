"""``odom-laser-calib solve --folds K``: is the reported σ honest on these data?

The samples are split into K interleaved subsets (sample i into fold i mod K), each is solved
with the same options, and per parameter the spread of the K estimates (their sample standard
deviation s) is compared with the σ the estimator reports for a subset (the RMS of the K
reported σ: for independent estimates with variances σ_k², E[s²] is their mean).

If σ is honest, (K−1)·s²/σ² is χ²_{K−1} distributed, so the ratio s/σ lies in
``[√(q_lo/(K−1)), √(q_hi/(K−1))]`` with ``q`` the χ²_{K−1} quantiles at α/12 and 1 − α/12,
α = 1 − ``band_probability``: a two-sided band, Bonferroni-corrected over the six parameters,
so that all six are 'honest' with probability ≥ ``band_probability`` when the σ are right.
Above the band the reported σ is 'optimistic' (too small), below it 'pessimistic'.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2 as chi2_dist

from odom_laser_calib.config import FoldsConfig
from odom_laser_calib.core.estimator import CalibrationResult
from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.core.samples import MotionSamples
from odom_laser_calib.errors import CalibrationError
from odom_laser_calib.io.report import DISPLAY

HONEST, OPTIMISTIC, PESSIMISTIC = 'honest', 'optimistic', 'pessimistic'


@dataclass(frozen=True)
class Fold:
    """One subset: its size and estimate (params, std in SI units), or why it failed."""

    index: int
    n_samples: int
    n_inliers: int = 0
    params: NDArray[np.float64] | None = None
    std: NDArray[np.float64] | None = None
    error: str = ''

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {'index': self.index, 'samples': self.n_samples,
                               'solved': self.params is not None}
        if self.params is None:
            out['error'] = self.error
        else:
            out['inliers'] = self.n_inliers
            out['estimate'] = {n: float(v) for n, v in zip(PARAM_NAMES, self.params)}
            out['std'] = {n: float(v) for n, v in zip(PARAM_NAMES, self.std)}
        return out


@dataclass(frozen=True)
class Dispersion:
    """One parameter over the solved folds [SI units]: mean, spread (sample std) of the
    estimates, RMS of their reported σ, spread/σ, the band of that ratio, the verdict."""

    name: str
    mean: float
    spread: float
    sigma: float
    ratio: float
    band: tuple[float, float]
    verdict: str

    def to_dict(self) -> dict[str, Any]:
        return {'mean': self.mean, 'spread': self.spread, 'sigma': self.sigma,
                'ratio': self.ratio, 'band': list(self.band), 'verdict': self.verdict}


@dataclass(frozen=True)
class FoldsReport:
    """Every fold, and the per-parameter dispersion when at least two folds were solved."""

    k: int
    folds: tuple[Fold, ...]
    dispersion: tuple[Dispersion, ...]
    band_probability: float

    @property
    def solved(self) -> list[Fold]:
        return [f for f in self.folds if f.params is not None]

    def to_dict(self) -> dict[str, Any]:
        return {'k': self.k, 'solved': len(self.solved), 'band_probability':
                self.band_probability, 'band_test': 'chi2 of the K-1 sample variance, '
                'two-sided, Bonferroni over the six parameters',
                'parameters': {d.name: d.to_dict() for d in self.dispersion},
                'verdict': overall_verdict(self.dispersion),
                'folds': [f.to_dict() for f in self.folds]}


def fold_indices(n_samples: int, k: int) -> list[NDArray[np.int64]]:
    """K interleaved subsets of ``range(n_samples)``: sample i goes to fold i mod K."""
    return [np.arange(i, n_samples, k, dtype=np.int64) for i in range(k)]


def ratio_band(n_estimates: int, *, probability: float = FoldsConfig().band_probability,
               n_tests: int = len(PARAM_NAMES)) -> tuple[float, float]:
    """The band of s/σ (sample std of ``n_estimates`` honest Gaussian estimates over their
    σ): two-sided χ²_{n−1} quantiles, each tail (1 − probability) / (2 · n_tests)."""
    if n_estimates < 2:
        raise ValueError(f'a spread needs at least 2 estimates, got {n_estimates}')
    dof = n_estimates - 1
    tail = (1.0 - probability) / (2.0 * n_tests)
    return (float(np.sqrt(chi2_dist.ppf(tail, dof) / dof)),
            float(np.sqrt(chi2_dist.ppf(1.0 - tail, dof) / dof)))


def verdict(ratio: float, band: tuple[float, float]) -> str:
    """'optimistic' above the band (σ too small), 'pessimistic' below, else 'honest'."""
    if ratio > band[1]:
        return OPTIMISTIC
    if ratio < band[0]:
        return PESSIMISTIC
    return HONEST


def dispersion(estimates: NDArray[np.float64], stds: NDArray[np.float64], *,
               probability: float = FoldsConfig().band_probability) -> tuple[Dispersion, ...]:
    """Per parameter: ``estimates`` and ``stds`` are (K, 6), one row per solved fold."""
    est, std = np.asarray(estimates, dtype=float), np.asarray(stds, dtype=float)
    band = ratio_band(est.shape[0], probability=probability, n_tests=est.shape[1])
    spread = est.std(axis=0, ddof=1)
    sigma = np.sqrt(np.mean(std ** 2, axis=0))
    ratio = spread / sigma
    return tuple(Dispersion(name, float(est[:, i].mean()), float(spread[i]), float(sigma[i]),
                            float(ratio[i]), band, verdict(float(ratio[i]), band))
                 for i, name in enumerate(PARAM_NAMES))


def overall_verdict(rows: tuple[Dispersion, ...]) -> str | None:
    """'honest' when all parameters are; else the parameters' verdicts by kind; None without
    rows (fewer than two folds solved)."""
    if not rows:
        return None
    off = {v: [d.name for d in rows if d.verdict == v] for v in (OPTIMISTIC, PESSIMISTIC)}
    parts = [f'{v} for {", ".join(names)}' for v, names in off.items() if names]
    return '; '.join(parts) if parts else HONEST


def run_folds(samples: MotionSamples, k: int,
              solve: Callable[[MotionSamples], CalibrationResult], *,
              config: FoldsConfig = FoldsConfig()) -> FoldsReport:
    """Solve each of the K interleaved subsets with ``solve``; a fold that cannot be solved
    (CalibrationError) is recorded with its message."""
    folds = []
    for i, index in enumerate(fold_indices(len(samples), k)):
        try:
            result = solve(samples.subset(index))
        except CalibrationError as exc:
            folds.append(Fold(i, int(index.size), error=str(exc)))
            continue
        folds.append(Fold(i, int(index.size), result.n_inliers, result.estimate.params.copy(),
                          result.estimate.std.copy()))
    solved = [f for f in folds if f.params is not None]
    rows = () if len(solved) < 2 else dispersion(
        np.stack([f.params for f in solved]), np.stack([f.std for f in solved]),
        probability=config.band_probability)
    return FoldsReport(k, tuple(folds), rows, config.band_probability)


def format_folds(report: FoldsReport) -> str:
    """The folds check as text, in the result table's units."""
    solved = report.solved
    sizes = sorted({f.n_samples for f in report.folds})
    size = str(sizes[0]) if len(sizes) == 1 else f'{sizes[0]}–{sizes[-1]}'
    lines = [f'folds: {report.k} interleaved subsets (sample i in fold i mod {report.k}, '
             f'{size} samples each), solved with the same options: {len(solved)} of '
             f'{report.k} solved']
    lines += [f'  fold {f.index}: cannot calibrate: {f.error}' for f in report.folds
              if f.params is None]
    if not report.dispersion:
        lines.append('no verdict: the spread needs at least 2 solved folds')
        return '\n'.join(lines)
    band = report.dispersion[0].band
    lines += [f'{"parameter":<20}{"mean":>12}{"spread":>10}{"fold σ":>10}{"ratio":>8}  '
              'verdict  unit']
    for d in report.dispersion:
        label, unit, factor = DISPLAY[d.name]
        lines.append(f'{label:<20}{d.mean * factor:>12.3f}{d.spread * factor:>10.4f}'
                     f'{d.sigma * factor:>10.4f}{d.ratio:>8.2f}  {d.verdict:<11}{unit}')
    lines.append(f'spread: std of the {len(solved)} fold estimates; fold σ: RMS of their '
                 f'reported σ; ratio spread/σ is honest within [{band[0]:.2f}, {band[1]:.2f}] '
                 f'(χ²_{len(solved) - 1} band, {report.band_probability:.0%} for all six)')
    lines.append(f'verdict: reported σ {overall_verdict(report.dispersion)}')
    return '\n'.join(lines)

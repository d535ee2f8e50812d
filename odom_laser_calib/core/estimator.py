"""Calibration from motion samples: closed form, outlier rejection, ML refinement, covariance.

``calibrate(samples)`` runs Censi et al. (2013): the two-step closed form (Sec. IV, see
:mod:`closed_form`); rounds of outlier rejection that rank samples by their χ² residual and
drop a fixed fraction (Sec. V-C), followed by one reweighting step that re-admits the trimmed
samples that are not outliers; an optional maximum-likelihood refinement (kept only when it
converges; else the closed form stands, and the result says why); and the covariance as
the inverse Fisher information over the inliers — the Cramér–Rao bound (Sec. VI) — plus
what the scan matcher's systematic error, common to all samples, does to the estimate
(:mod:`systematic`: it does not shrink with more samples). When the samples carry no
covariance, the scan-matching noise (σ_x, σ_y, σ_θ) is estimated from the inlier residuals,
corrected for the trimming.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2 as chi2_dist

from odom_laser_calib.config import EstimatorConfig
from odom_laser_calib.core.closed_form import solve_closed_form
from odom_laser_calib.core.fit_quality import FitQuality, assess_fit
from odom_laser_calib.core.likelihood import (
    PARAM_NAMES,
    REFINEMENT_CONVERGED,
    chain_covariance,
    jacobian,
    refine_maximum_likelihood,
    residuals,
)
from odom_laser_calib.core.noise import SampleNoise
from odom_laser_calib.core.observability import ObservabilityReport, assess_observability
from odom_laser_calib.core.samples import MotionSamples
from odom_laser_calib.core.systematic import MatchingFloor, systematic_covariance
from odom_laser_calib.errors import (
    ImplausibleResultError,
    SampleFormatError,
    SingularLinearStepError,
    SpinOnlyError,
    StraightOnlyError,
    TooFewSamplesError,
    UpsideDownError,
)

if TYPE_CHECKING:  # filled by core.time_offset and core.joint, which import this module
    from odom_laser_calib.core.joint import JointEstimate
    from odom_laser_calib.core.time_offset import TimeOffsetEstimate

#: Residual degrees of freedom used per noise component: 6 parameters over 3 components.
_DOF_PER_COMPONENT = 2
#: ``CalibrationResult.refinement`` when the refinement was off; else ``REFINEMENT_CONVERGED``
#: or ``'not converged: <why>'`` (``likelihood.Refinement.status``).
REFINEMENT_NOT_RUN = 'not run'


@dataclass(frozen=True)
class NoiseEstimate:
    """Scan-matching noise. ``std`` is (σ_x [m], σ_y [m], σ_θ [rad]): estimated from the
    residuals, or the RMS of the given covariances' diagonals.

    ``chi2_per_dof`` is the inlier χ² per residual component (corrected for the trimming):
    ≈ 1 when the covariances describe the scatter, > 1 when they are optimistic — then the
    reported parameter covariance is scaled up by it.
    """

    estimated: bool
    std: tuple[float, float, float]
    chi2_per_dof: float

    def to_dict(self) -> dict[str, Any]:
        return {'estimated': self.estimated, 'std_x': self.std[0], 'std_y': self.std[1],
                'std_theta': self.std[2], 'chi2_per_dof': self.chi2_per_dof}


@dataclass(frozen=True)
class Estimate:
    """Parameters ``(r_L, r_R, b, ℓ_x, ℓ_y, ℓ_θ)`` [m ×5, rad] and their 6×6 covariance."""

    params: NDArray[np.float64]
    covariance: NDArray[np.float64]

    @property
    def std(self) -> NDArray[np.float64]:
        return np.sqrt(np.diag(self.covariance))

    def as_dict(self) -> dict[str, float]:
        return {name: float(v) for name, v in zip(PARAM_NAMES, self.params)}


@dataclass(frozen=True)
class CalibrationResult:
    """The outcome of :func:`calibrate`. ``estimate`` is the refined one when the refinement
    ran and converged, else ``closed_form`` (the same parameters and covariance).
    ``refinement``: ``'converged'``, ``'not converged: <scipy's message>'`` or ``'not run'``.
    ``time_offset`` is set by ``core.time_offset.calibrate_with_time_offset`` (then
    ``estimate.covariance`` includes what δ's uncertainty costs)."""

    estimate: Estimate
    closed_form: Estimate
    refinement: str
    inlier_mask: NDArray[np.bool_]
    chi2: NDArray[np.float64]
    noise: NoiseEstimate
    observability: ObservabilityReport
    diagnostics: dict[str, float] = field(default_factory=dict)
    time_offset: TimeOffsetEstimate | None = None
    #: (N,) samples left out before the solve (``calibrate(exclude=...)``), or None.
    excluded_mask: NDArray[np.bool_] | None = None
    #: How well the wheel motions explain the laser motions (``core.fit_quality``).
    fit: FitQuality | None = None
    #: The matching floor whose share ``estimate.covariance`` includes (``core.systematic``).
    matching_floor: MatchingFloor = MatchingFloor()
    #: Several lasers (``core.joint``): the joint estimate, of which this is the first
    #: laser's part (its own samples, the joint wheels and pose); None for one laser.
    joint: JointEstimate | None = None

    @property
    def refined(self) -> bool:
        """Whether ``estimate`` is the maximum-likelihood refinement (it converged)."""
        return self.refinement == REFINEMENT_CONVERGED

    @property
    def n_samples(self) -> int:
        return int(self.inlier_mask.size)

    @property
    def n_inliers(self) -> int:
        return int(self.inlier_mask.sum())

    @property
    def n_excluded(self) -> int:
        """Samples left out before the solve (not outliers)."""
        return 0 if self.excluded_mask is None else int(self.excluded_mask.sum())

    def recorded(self) -> CalibrationResult:
        """This result of a recording, which cannot be driven again: its observability
        advice says what to record next time instead of what to drive now."""
        return replace(self, observability=replace(self.observability, recorded=True))

    def to_dict(self, *, include_closed_form: bool = False) -> dict[str, Any]:
        """JSON-ready: SI units and radians; covariance rows/columns in PARAM_NAMES order."""
        out: dict[str, Any] = dict(self.estimate.as_dict())
        out['std'] = {n: float(s) for n, s in zip(PARAM_NAMES, self.estimate.std)}
        out['covariance'] = self.estimate.covariance.tolist()
        out['samples'] = self.n_samples
        out['inliers'] = self.n_inliers
        out['outlier_indices'] = np.flatnonzero(~self.inlier_mask).tolist()
        if self.n_excluded:
            out['excluded_indices'] = np.flatnonzero(self.excluded_mask).tolist()
        out['chi2'] = self.chi2.tolist()
        out['noise'] = self.noise.to_dict()
        out['observability'] = self.observability.to_dict()
        out['refined'] = self.refined
        out['refinement'] = self.refinement
        if self.fit is not None:
            out['fit'] = self.fit.to_dict()
        if self.time_offset is not None:
            out['time_offset'] = self.time_offset.to_dict()
        if self.joint is not None:
            out['joint'] = self.joint.to_dict()
        if include_closed_form:
            out['closed_form'] = dict(self.closed_form.as_dict(),
                                      covariance=self.closed_form.covariance.tolist())
        return out


def calibrate(samples: MotionSamples, config: EstimatorConfig = EstimatorConfig(), *,
              exclude: NDArray[np.bool_] | None = None) -> CalibrationResult:
    """Estimate the six parameters from motion samples; ``exclude`` (N,) marks samples known
    to be unusable beforehand (never inliers).

    Raises a DegenerateDataError subclass naming what the driver must add when the data cannot
    determine them, and ImplausibleResultError instead of returning a negative radius.
    """
    n = len(samples)
    if samples.laser is not None and len(set(samples.laser.tolist())) > 1:
        raise SampleFormatError(
            f'the samples come from the lasers {", ".join(dict.fromkeys(samples.laser))}: '
            'one laser\'s pose per solve; solve them together with core.joint.calibrate_lasers '
            '(as odom-laser-calib solve does)')
    if n < config.min_samples:
        raise TooFewSamplesError(f'{n} motion samples, at least {config.min_samples} needed.')
    _check_motion_content(samples, config)
    given = None if samples.laser_covariance is None else \
        SampleNoise.from_covariance(samples.laser_covariance)
    noise = given or SampleNoise.diagonal(np.ones(3), n)
    allowed = np.ones(n, dtype=bool) if exclude is None else ~np.asarray(exclude, dtype=bool)
    if allowed.sum() < config.min_samples:
        raise TooFewSamplesError(f'{int(allowed.sum())} usable motion samples, at least '
                                 f'{config.min_samples} needed.')
    inliers = allowed.copy()
    for _ in range(config.outlier_iterations):
        drop = int(np.ceil(config.outlier_fraction * inliers.sum()))
        if drop == 0 or inliers.sum() - drop < config.min_samples:
            break
        chi2, noise = _fit_chi2(samples, inliers, noise, given, config, allowed)
        ranked = np.flatnonzero(inliers)[np.argsort(chi2[inliers])]
        inliers[ranked[-drop:]] = False
    kept = 1.0
    if not np.array_equal(inliers, allowed):
        inliers, noise, kept = _readmit(samples, inliers, noise, given, config, allowed)

    sol = solve_closed_form(samples, noise, inliers, config=config)
    _check_plausible(sol.params)
    closed, noise, summary, e = _with_uncertainty(sol.params, samples, inliers, given, kept,
                                                  config, sol.robot_motion)
    final, refinement = closed, REFINEMENT_NOT_RUN
    if config.refine:
        sub = samples.subset(inliers)
        refined = refine_maximum_likelihood(sol.params, sub, noise.subset(inliers))
        refinement = refined.status
        if refined.converged:
            _check_plausible(refined.params)
            final, noise, summary, e = _with_uncertainty(refined.params, samples, inliers,
                                                         given, kept, config)
    report = assess_observability(samples, inliers, final.params, final.covariance,
                                  linear_condition=sol.linear_condition,
                                  noise_std=np.array(summary.std))
    return CalibrationResult(
        estimate=final, closed_form=closed, refinement=refinement, inlier_mask=inliers,
        chi2=noise.chi2(e), noise=summary, observability=report,
        diagnostics={'j21': sol.j21, 'j22': sol.j22, 'step2_cost': sol.step2_cost},
        excluded_mask=None if exclude is None else ~allowed,
        fit=assess_fit(samples, e, inliers, allowed), matching_floor=MatchingFloor.of(config))


def _check_motion_content(samples: MotionSamples, config: EstimatorConfig) -> None:
    """Sec. V: rotation and translation are both needed. Counted on the measurements, before
    any solve, so that near-straight (or near-spin) data with steering wobble is named as
    such instead of giving an estimate with a huge σ."""
    phi = samples.wheel_totals_rad
    if not np.any(np.abs(phi) > 0.0):
        raise SingularLinearStepError('The wheels never turned in any sample.')
    turning = int(np.count_nonzero(np.abs(samples.laser_motion[:, 2])
                                   > config.min_sample_rotation_rad))
    if turning < config.min_informative_samples:
        raise StraightOnlyError(
            f'Only {turning} of {len(samples)} motion samples turned more than '
            f'{np.rad2deg(config.min_sample_rotation_rad):.1f}°.')
    travel = np.abs(phi[:, 0] + phi[:, 1]) > config.min_travel_fraction * np.abs(phi).sum(axis=1)
    if int(travel.sum()) < config.min_informative_samples:
        raise SpinOnlyError(f'Only {int(travel.sum())} of {len(samples)} motion samples '
                            'moved the robot forwards or backwards.')


def _fit_chi2(samples: MotionSamples, inliers: NDArray[np.bool_], noise: SampleNoise,
              given: SampleNoise | None, config: EstimatorConfig, allowed: NDArray[np.bool_]
              ) -> tuple[NDArray[np.float64], SampleNoise]:
    """Closed form on the inliers; χ² of every sample and the (re-estimated) noise, corrected
    for the trimming of the ``allowed`` samples down to the inliers."""
    sol = solve_closed_form(samples, noise, inliers, config=config, rotate_weights=False)
    e = residuals(sol.params, samples, sol.robot_motion)
    if given is None:
        noise = SampleNoise.diagonal(_noise_std(e[inliers], _kept(inliers, allowed), config),
                                     len(samples))
    return noise.chi2(e), noise


def _kept(inliers: NDArray[np.bool_], allowed: NDArray[np.bool_]) -> float:
    """The fraction of the allowed samples that the trimming kept."""
    return float(inliers.sum() / max(int(allowed.sum()), 1))


def _readmit(samples: MotionSamples, trimmed: NDArray[np.bool_], noise: SampleNoise,
             given: SampleNoise | None, config: EstimatorConfig, allowed: NDArray[np.bool_]
             ) -> tuple[NDArray[np.bool_], SampleNoise, float]:
    """One-step reweighting after the trimming rounds (as in reweighted least trimmed squares):
    solve on the trimmed set, then keep every sample whose χ² is below the
    ``inlier_chi2_quantile`` of χ²₃. Trimming alone also discards the good samples with the
    largest residuals, which costs information that the Fisher matrix of the kept ones does not
    show; re-admitting them makes the reported covariance match the actual spread. Returns
    the inliers, the noise and the χ² quantile they were cut at (for the consistency
    factor)."""
    chi2, noise = _fit_chi2(samples, trimmed, noise, given, config, allowed)
    # Robust to optimistic scan-matcher covariances: normalise by the trimmed set's χ² level.
    scale = 1.0 if given is None else \
        chi2[trimmed].mean() / 3.0 / _trim_consistency(_kept(trimmed, allowed))
    inliers = (chi2 / scale < chi2_dist.ppf(config.inlier_chi2_quantile, 3)) & allowed
    if inliers.sum() < config.min_samples:
        return trimmed, noise, _kept(trimmed, allowed)
    return inliers, noise, config.inlier_chi2_quantile


def _with_uncertainty(params: NDArray, samples: MotionSamples, inliers: NDArray[np.bool_],
                      given: SampleNoise | None, kept_fraction: float, config: EstimatorConfig,
                      robot_motion: NDArray | None = None
                      ) -> tuple[Estimate, SampleNoise, NoiseEstimate, NDArray[np.float64]]:
    """Noise (given or estimated at ``params``), the covariance over the inliers (the
    Cramér–Rao bound plus the matching floor's share, :mod:`systematic`), and the residuals
    of all samples."""
    e = residuals(params, samples, robot_motion)
    if given is None:
        noise = SampleNoise.diagonal(_noise_std(e[inliers], kept_fraction, config), len(samples))
        std = np.sqrt(np.diag(noise.covariance[0]))
    else:
        noise = given
        std = np.sqrt(np.mean(np.diagonal(given.covariance[inliers], axis1=1, axis2=2), axis=0))
    chi2_per_dof = noise.chi2(e)[inliers].mean() / 3.0 / _trim_consistency(kept_fraction)
    summary = NoiseEstimate(given is None, (float(std[0]), float(std[1]), float(std[2])),
                            float(chi2_per_dof))
    jw = noise.whiten(jacobian(params, samples)) * inliers[:, None, None]
    chained = samples.continues_previous() & inliers & np.roll(inliers, 1)
    try:
        covariance = chain_covariance(jw, noise.whiten(e), chained)
    except np.linalg.LinAlgError as exc:
        raise ImplausibleResultError('The Fisher information is singular.') from exc
    if given is not None and chi2_per_dof > 1.0:
        # Scan matchers' covariances are often optimistic: the residuals say by how much
        # (the a-posteriori variance factor); never shrink the given ones.
        covariance = covariance * chi2_per_dof
    # The floor's share is not scaled: it does not depend on the noise level.
    covariance = covariance + systematic_covariance(jw, noise, samples.laser_motion,
                                                    MatchingFloor.of(config))
    estimate = Estimate(np.asarray(params, dtype=float), 0.5 * (covariance + covariance.T))
    return estimate, noise, summary, e


def _noise_std(e_inliers: NDArray, kept_fraction: float,
               config: EstimatorConfig) -> NDArray[np.float64]:
    """Per-component σ from inlier residuals, unbiased for the 6 parameters and divided by
    the consistency factor of the trimming (see :func:`_trim_consistency`)."""
    dof = max(e_inliers.shape[0] - _DOF_PER_COMPONENT, 1)
    var = np.sum(e_inliers ** 2, axis=0) / dof / _trim_consistency(kept_fraction)
    floor = np.array([config.min_noise_std_m, config.min_noise_std_m, config.min_noise_std_rad])
    return np.maximum(np.sqrt(var), floor)


@functools.lru_cache(maxsize=256)
def _trim_consistency(kept_fraction: float) -> float:
    """``F₅(c) / F₃(c)`` with ``F₃(c)`` = kept fraction: the shrinkage of a Gaussian's
    per-component variance when its largest-χ² tail is cut (1 when nothing is):
    ``E[ε_i² | χ² ≤ c] = σ² F₅(c) / F₃(c)``."""
    if kept_fraction >= 1.0:
        return 1.0
    return float(chi2_dist.cdf(chi2_dist.ppf(kept_fraction, 3), 5) / kept_fraction)


def _check_plausible(params: NDArray) -> None:
    if not np.all(np.isfinite(params)):
        raise ImplausibleResultError(f'The solve produced a non-finite result {params}.')
    if params[0] <= 0.0 and params[1] <= 0.0:
        raise UpsideDownError(
            f'Both wheel radii came out negative ({params[0]:.4g}, {params[1]:.4g} m): the '
            'laser turns opposite to the wheels. A laser mounted upside down does this (set '
            'scan.upside_down true); so do wheels swapped left for right or both inverted.')
    if params[0] <= 0.0 or params[1] <= 0.0:
        side = 'left' if params[0] <= 0.0 else 'right'
        raise ImplausibleResultError(
            f'The {side} wheel radius came out negative ({params[0]:.4g}, {params[1]:.4g} m): '
            f'the {side} wheel rotation sign is probably inverted, or left and right are swapped.')

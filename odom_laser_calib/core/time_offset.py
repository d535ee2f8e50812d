"""The time offset δ between laser and odometry stamps, estimated with the six parameters.

δ is the laser stamp minus the true capture time, on the odometry's clock (a driver that
stamps a scan when it receives it has δ > 0; odometry stamped late gives δ < 0). A sample's
laser motion is then that of the wheel interval ``[s − δ, e − δ]``, not ``[s, e]``, where s
and e are the scan stamps. Its wheel motion over the shifted interval is the stored one with
an edge piece added or removed at each end (:func:`shifted`): a piece driven backwards is the
inverse motion of the arc (reversed wheel rotations retrace it), so the exact-arc model of
:mod:`odom_laser_calib.core.odometry` composes either way.

Estimation (:func:`calibrate_with_time_offset`): δ enters the measurement model of Censi et
al. (2013), eq. (2), through the robot motion ``r_k(p, δ)`` only. It is found by minimising
the profile cost ``f(δ) = Σ_k e_kᵀ Σ_k⁻¹ e_k`` of the closed form (Sec. IV) at fixed inliers
and noise over ``[−max, max]`` (a grid, then Brent's method), alternated with the full
estimator at the new δ. Its uncertainty and the six parameters' come from the 7×7 Fisher
information of (p, δ) (Sec. VI), ``∂s/∂δ`` by central differences, with the correlation of
consecutive samples: the reported 6×6 covariance is the marginal block, so it includes what
δ's uncertainty costs. δ is visible only while the
robot accelerates or decelerates; when the data do not determine it, it stays at its initial
value and the result says what to drive.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import minimize_scalar
from scipy.stats import chi2 as chi2_dist

from odom_laser_calib.config import EstimatorConfig, TimeOffsetConfig
from odom_laser_calib.core.closed_form import solve_closed_form
from odom_laser_calib.core.estimator import CalibrationResult, Estimate, calibrate
from odom_laser_calib.core.likelihood import (
    N_PARAMS,
    chain_covariance,
    jacobian,
    predict_laser_motion,
    residuals,
)
from odom_laser_calib.core.noise import SampleNoise
from odom_laser_calib.core.provisional_deskew import deskewed_otherwise
from odom_laser_calib.core.samples import EdgeGrid, MotionSamples
from odom_laser_calib.core.systematic import systematic_covariance
from odom_laser_calib.errors import CalibrationError

#: The wheel path over a shifted end is cut every this many steps of the edge grid (20 ms on
#: the default 5 ms grid: the path the edges sample is cut no finer, odometry.max_substep) [-].
_PIECE_GRID_STEPS = 4
#: Central-difference step of ∂s/∂δ [s].
_DIFF_STEP_S = 5.0e-4
#: The alternation of the δ search and the full estimator stops when δ moves less [s].
_CONVERGED_S = 2.0e-4
_MAX_ROUNDS = 4
#: δ closer than this to ±``max_s`` is at the end of the search range [s].
_AT_LIMIT_S = 1.0e-3
#: A quick step of δ below this many of its σ keeps the estimate at the previous δ.
_NEGLIGIBLE_STEP = 0.25
#: δ within this of where most samples' ends fall on an odometry message is at their
#: coincidence (:func:`_at_coincidence`): the one logger's tick of the held-out Pioneer log
#: put its scans 0.12-0.31 ms after an odometry line [s, -].
COINCIDENCE_S = 1.0e-3
COINCIDENT_FRACTION = 0.5
#: A block of the drive searches δ within this many of its expected σ (the whole drive's
#: times √blocks) around the drive's δ, and at least ± the next [-, s].
_BLOCK_SEARCH_SIGMA = 10.0
_BLOCK_SEARCH_MIN_S = 0.05


@dataclasses.dataclass(frozen=True)
class TimeOffsetEstimate:
    """The laser-odometry time offset δ [s] and its 1σ [s] (filled here, kept in
    ``CalibrationResult.time_offset``).
    ``estimated``: found from the data (else the configured initial value, e.g. estimation
    off); ``determined``: its uncertainty no longer matters (estimating δ inflates no
    parameter's σ by more than ``time_offset.max_std_inflation`` over a known δ);
    ``std_inflation``: that largest inflation [-] (0 when not estimated); ``std_s`` is widened
    when δ's blocks along the drive scatter beyond their σ; ``at_limit``: δ came
    out at the end of its search range, so the true offset is probably beyond it; ``note``:
    what to drive or do, '' when nothing."""

    value_s: float
    std_s: float
    estimated: bool
    determined: bool
    note: str = ''
    std_inflation: float = 0.0
    at_limit: bool = False
    #: δ of consecutive blocks of the drive [s] (:func:`offset_drift`), and
    #: whether they differ beyond their σ (a drifting clock).
    blocks_s: tuple[float, ...] = ()
    drifting: bool = False

    def to_dict(self) -> dict[str, Any]:
        return {'value': self.value_s, 'std': self.std_s, 'estimated': self.estimated,
                'determined': self.determined, 'note': self.note,
                'std_inflation': self.std_inflation, 'at_limit': self.at_limit,
                'blocks': list(self.blocks_s), 'drifting': self.drifting}


def shifted(samples: MotionSamples, delta_s: float) -> MotionSamples:
    """The samples with every wheel interval ``[s, e]`` moved to ``[s − δ, e − δ]``.

    Each sample's sub-steps become: the start piece from ``−δ`` to 0 (relative to s), the
    stored sub-steps, the end piece from 0 to ``−δ`` (relative to e). A piece runs on the
    edge grid's points between its ends, its ends interpolated; run backwards in time (δ < 0
    at the start, δ > 0 at the end) its wheel rotations and durations are negative. Requires
    ``samples.edges``; ``|δ|`` at most the grid's half width. Durations are unchanged.
    """
    if samples.edges is None or samples.edge_grid is None:
        raise CalibrationError('the samples carry no odometry around their ends: a time offset '
                               'cannot be applied (collect them with time_offset.max > 0)')
    grid = samples.edge_grid
    if abs(delta_s) > grid.half_width_s * (1.0 + 1e-9):
        raise CalibrationError(f'time offset {delta_s * 1e3:.1f} ms is beyond the samples\' '
                               f'odometry edges (±{grid.half_width_s * 1e3:.0f} ms)')
    if delta_s == 0.0 or len(samples) == 0:
        return samples
    boundary = _piece_boundaries(-delta_s, grid)          # grid indices from −δ to 0
    start = _piece_steps(samples.edges[:, 0], boundary, grid.step_s)
    end = _piece_steps(samples.edges[:, 1], boundary[::-1], grid.step_s)
    return _insert_edge_steps(samples, start, end)


def _piece_boundaries(u_s: float, grid: EdgeGrid) -> NDArray[np.float64]:
    """Fractional grid indices from the time ``u_s`` to 0 (relative to an end), through the
    grid points strictly between them that are a multiple of :data:`_PIECE_GRID_STEPS` from
    the end."""
    u = (u_s + grid.half_width_s) / grid.step_s
    c, k = grid.centre, _PIECE_GRID_STEPS
    steps = k * np.arange(math.ceil(abs(c - u) / k) - 1, 0, -1, dtype=float)
    inner = c - steps if u < c else c + steps
    return np.concatenate([[u], inner, [float(c)]])


def _piece_steps(edge: NDArray[np.float64], boundary: NDArray[np.float64],
                 step_s: float) -> NDArray[np.float64]:
    """``(N, m, 3)`` sub-steps ``[Δφ_L, Δφ_R, Δt]`` along ``boundary`` (fractional indices)
    of ``edge`` (N, n, 2), linearly interpolated."""
    lo = np.minimum(np.floor(boundary).astype(np.intp), edge.shape[1] - 2)
    w = (boundary - lo)[None, :, None]
    phi = edge[:, lo] * (1.0 - w) + edge[:, lo + 1] * w        # (N, m + 1, 2)
    d = np.diff(phi, axis=1)
    dt = np.broadcast_to(np.diff(boundary) * step_s, d.shape[:2])[..., None]
    return np.concatenate([d, dt], axis=-1)


def _insert_edge_steps(samples: MotionSamples, start: NDArray[np.float64],
                       end: NDArray[np.float64]) -> MotionSamples:
    """Each sample's sub-steps with ``start[k]`` before and ``end[k]`` after them."""
    n, m1, m2 = len(samples), start.shape[1], end.shape[1]
    counts = np.diff(samples.offsets)
    offsets = samples.offsets + np.arange(n + 1) * (m1 + m2)
    steps = np.empty((samples.steps.shape[0] + n * (m1 + m2), 3))
    owner = np.repeat(np.arange(n), counts)
    steps[np.arange(samples.steps.shape[0]) + owner * (m1 + m2) + m1] = samples.steps
    first = offsets[:-1, None]
    steps[(first + np.arange(m1)).ravel()] = start.reshape(-1, 3)
    steps[(offsets[1:, None] - m2 + np.arange(m2)).ravel()] = end.reshape(-1, 3)
    return dataclasses.replace(samples, steps=steps, offsets=offsets.astype(np.int64))


def offset_jacobian(params: NDArray[np.float64], samples: MotionSamples,
                    delta_s: float) -> NDArray[np.float64]:
    """``(N, 3)`` ∂s_k/∂δ of the predicted laser motions at ``params`` and ``δ``, by central
    differences (the wheel path is piecewise linear in δ)."""
    h = _DIFF_STEP_S
    limit = samples.edge_grid.half_width_s
    lo, hi = max(delta_s - h, -limit), min(delta_s + h, limit)
    a = predict_laser_motion(params, shifted(samples, lo))
    b = predict_laser_motion(params, shifted(samples, hi))
    d = b - a
    d[:, 2] = np.remainder(d[:, 2] + np.pi, 2.0 * np.pi) - np.pi
    return d / (hi - lo)


def profile_cost(samples: MotionSamples, delta_s: float, noise: SampleNoise,
                 inliers: NDArray[np.bool_], config: EstimatorConfig) -> float:
    """``Σ_inliers e_kᵀ Σ_k⁻¹ e_k`` of the closed form at δ (inliers and noise fixed)."""
    moved = shifted(samples, delta_s)
    try:
        sol = solve_closed_form(moved, noise, inliers, config=config, rotate_weights=False)
    except CalibrationError:
        return math.inf
    return float(np.sum(noise.chi2(residuals(sol.params, moved, sol.robot_motion))[inliers]))


def search_time_offset(samples: MotionSamples, result: CalibrationResult, config: TimeOffsetConfig,
                       estimator: EstimatorConfig, *, around_s: float | None = None,
                       width_s: float | None = None) -> float:
    """δ minimising :func:`profile_cost` with ``result``'s inliers and noise: a grid over the
    range (``config.max_s``, or ``around_s ± width_s``) every ``config.search_step_s``, then
    Brent's method between the best grid point's neighbours."""
    noise = _noise_of(result, samples)
    lo, hi = -config.max_s, config.max_s
    if around_s is not None and width_s is not None:
        lo, hi = max(lo, around_s - width_s), min(hi, around_s + width_s)
    n = max(3, int(math.ceil((hi - lo) / config.search_step_s)) + 1)
    grid = np.linspace(lo, hi, n)

    def cost(d: float) -> float:
        return profile_cost(samples, float(d), noise, result.inlier_mask, estimator)

    costs = [cost(d) for d in grid]
    best = int(np.argmin(costs))
    a, b = grid[max(best - 1, 0)], grid[min(best + 1, n - 1)]
    found = minimize_scalar(cost, bounds=(a, b), method='bounded',
                            options={'xatol': config.tolerance_s})
    return float(found.x) if found.fun <= costs[best] else float(grid[best])


def _noise_of(result: CalibrationResult, samples: MotionSamples) -> SampleNoise:
    if samples.laser_covariance is not None:
        return SampleNoise.from_covariance(samples.laser_covariance)
    return SampleNoise.diagonal(np.asarray(result.noise.std), len(samples))


def joint_covariance(result: CalibrationResult, samples: MotionSamples, delta_s: float
                     ) -> NDArray[np.float64]:
    """The 7×7 covariance of ``(p, δ)`` over ``result``'s inliers: the inverse Fisher
    information with the correlation of consecutive samples (the sandwich of
    :func:`~odom_laser_calib.core.likelihood.chain_covariance`), scaled as the estimator
    scales the 6×6 one (χ²/dof with given covariances), with the scan matcher's floor
    (:func:`~odom_laser_calib.core.systematic.systematic_covariance`) as it adds it."""
    moved = shifted(samples, delta_s)
    params = result.estimate.params
    j = np.concatenate([jacobian(params, moved), offset_jacobian(params, samples, delta_s)[..., None]],
                       axis=2)
    noise = _noise_of(result, samples)
    inliers = result.inlier_mask
    jw = noise.whiten(j) * inliers[:, None, None]
    ew = noise.whiten(residuals(params, moved))
    chained = samples.continues_previous() & inliers & np.roll(inliers, 1)
    try:
        covariance = chain_covariance(jw, ew, chained)
    except np.linalg.LinAlgError:
        return np.full((N_PARAMS + 1, N_PARAMS + 1), np.inf)
    if not result.noise.estimated and result.noise.chi2_per_dof > 1.0:
        covariance = covariance * result.noise.chi2_per_dof
    # The scan matcher's floor, as the estimator adds it to the 6×6 one (core.systematic).
    covariance = covariance + systematic_covariance(jw, noise, moved.laser_motion,
                                                    result.matching_floor)
    return 0.5 * (covariance + covariance.T)


def calibrate_with_time_offset(samples: MotionSamples, estimator: EstimatorConfig,
                               config: TimeOffsetConfig, *, previous_s: float | None = None,
                               previous_std_s: float | None = None,
                               quick: bool = False) -> CalibrationResult:
    """The estimator (:func:`~odom_laser_calib.core.estimator.calibrate`) with δ as a
    seventh unknown (see the module docstring).

    Without ``previous_s`` (the final estimate: ``bag``, ``~/save``, ``solve``) the result is
    a function of the samples and the settings alone: a search over the whole range, then δ
    checked on blocks of the drive (:func:`_with_drift_check`). ``previous_s`` /
    ``previous_std_s``, from the last estimate of a growing sample set, narrow the search of
    the live re-estimates; with ``quick`` and a previous δ that was determined, one parabola
    step of the profile around it replaces the search. Samples without edges, or
    ``config.estimate`` off, give δ = ``config.initial_s`` applied (edges needed unless 0).
    Odometry whose stamps are not the times of its readings (``time_offset.max_timing_miss``)
    gives δ = ``config.initial_s``. Raises CalibrationError as ``calibrate`` does.
    """
    if not config.estimate or samples.edges is None:
        return _not_estimated(samples, estimator, config,
                              'not estimated (time_offset.estimate is off)' if not config.estimate
                              else 'not estimated: the samples carry no odometry around their ends')
    timing = None if samples.timing_miss is None else np.nanmedian(samples.timing_miss)
    if timing is not None and timing > config.max_timing_miss:
        return _not_estimated(samples, estimator, config, (
            'not estimated: the odometry stamps are not the times of its readings (the cubic '
            f'through a message\'s neighbours misses it by a median {timing:.0%} of the step, '
            f'more than time_offset.max_timing_miss {config.max_timing_miss:.0%}: stamped on '
            'receipt, or by a logger); a time offset read from them would be where the scans '
            'and the odometry share their stamps, not the sensor\'s latency. Each scan is paired '
            'with its odometry as logged (time_offset.initial); stamp the odometry at its source'))
    if samples.edge_grid is not None and samples.edge_grid.half_width_s < config.max_s:
        # Samples collected with a narrower range (an older file): search what they cover.
        config = dataclasses.replace(config, max_s=samples.edge_grid.half_width_s)
    known = previous_s is not None and previous_std_s is not None and \
        math.isfinite(previous_std_s)
    search = dataclasses.replace(estimator, refine=False)  # refined once, at the end

    def solve(d: float, refine: bool = False) -> CalibrationResult:
        return _solve_at(samples, d, estimator if refine else search, config)

    delta = previous_s if known else config.initial_s
    result = solve(delta)
    if quick and known and previous_std_s <= config.target_std_s:
        step = _parabola_step(samples, result, delta, previous_std_s, config, search) - delta
        if abs(step) > _NEGLIGIBLE_STEP * previous_std_s:  # else the result at δ stands
            delta += step
            result = solve(delta)
    else:
        width = max(3.0 * previous_std_s, config.min_search_width_s) if known else None
        for _ in range(_MAX_ROUNDS):
            new = search_time_offset(samples, result, config, search, around_s=delta,
                                     width_s=width)
            moved = abs(new - delta)
            delta = new
            result = solve(delta)
            width = config.min_search_width_s
            if moved < _CONVERGED_S:
                break
    if estimator.refine:
        result = solve(delta, refine=True)
    result = _with_offset_uncertainty(result, samples, delta, config, estimator)
    coincidence = _at_coincidence(samples, result.time_offset)
    if coincidence:
        return _not_estimated(samples, estimator, config, coincidence)
    if quick or known or not result.time_offset.estimated:
        return result
    return _with_drift_check(result, samples, config, search)


def _at_coincidence(samples: MotionSamples, offset: TimeOffsetEstimate) -> str:
    """Why the estimated δ is where the samples' ends share their stamps with odometry
    messages rather than where the motion puts it ('' when it is not): at δ̂ most ends fall
    within :data:`COINCIDENCE_S` of the message nearest their stamp
    (``odometry_offset_s``). There the wheel angles are read and everywhere else
    interpolated, so the profile dips there whatever the motion when the interpolation is
    poor (stamps taken on receipt); the six then keep the pairing as logged."""
    if samples.odometry_offset_s is None or not offset.estimated:
        return ''
    at = samples.odometry_offset_s + offset.value_s
    at = at[np.isfinite(at)]
    near = np.abs(at) <= COINCIDENCE_S
    if at.size == 0 or near.mean() < COINCIDENT_FRACTION:
        return ''
    return (f'not estimated: its minimum, {offset.value_s * 1e3:+.2f} ± {offset.std_s * 1e3:.2f} '
            f'ms, is where {near.sum()} of {at.size} samples end on an odometry message\'s '
            'stamp (the odometry comes with the scans, or one logger stamps both): there the '
            'wheels are read and elsewhere interpolated, so the stamps make that minimum, not '
            'the motion. Each scan is paired with its odometry as logged (time_offset.initial)')


def _not_estimated(samples: MotionSamples, estimator: EstimatorConfig, config: TimeOffsetConfig,
                   note: str, *, std_s: float = 0.0) -> CalibrationResult:
    """The estimate at δ = ``config.initial_s`` (applied when not 0), δ not estimated."""
    delta = config.initial_s
    result = calibrate(shifted(samples, delta) if delta else samples, estimator)
    return dataclasses.replace(result, time_offset=TimeOffsetEstimate(
        delta, std_s, estimated=False, determined=False, note=note))


def _solve_at(samples: MotionSamples, delta_s: float, estimator: EstimatorConfig,
              config: TimeOffsetConfig) -> CalibrationResult:
    """The estimator on the samples shifted by ``delta_s``, those deskewed with another δ
    left out (:func:`~odom_laser_calib.core.provisional_deskew.deskewed_otherwise`)."""
    return calibrate(shifted(samples, delta_s), estimator,
                     exclude=deskewed_otherwise(samples.deskew_offset_s, delta_s,
                                                config.deskew_tolerance_s))


def _parabola_step(samples: MotionSamples, result: CalibrationResult, delta_s: float,
                   std_s: float, config: TimeOffsetConfig, estimator: EstimatorConfig) -> float:
    """The vertex of the parabola through the profile cost at ``δ − w, δ, δ + w``, w from
    the last σ, moved at most 2w; δ itself when the profile is not convex there."""
    w = min(max(2.0 * std_s, 1.0e-3), 1.0e-2)
    limit = config.max_s
    noise = _noise_of(result, samples)
    points = [min(max(delta_s + k * w, -limit), limit) for k in (-1, 0, 1)]
    f_lo, f_0, f_hi = (profile_cost(samples, d, noise, result.inlier_mask, estimator)
                       for d in points)
    curvature = f_lo - 2.0 * f_0 + f_hi
    if not (math.isfinite(curvature) and curvature > 0.0):
        return delta_s
    step = -0.5 * w * (f_hi - f_lo) / curvature
    return float(min(max(delta_s + max(min(step, 2.0 * w), -2.0 * w), -limit), limit))


def _with_offset_uncertainty(result: CalibrationResult, samples: MotionSamples, delta_s: float,
                             config: TimeOffsetConfig, estimator: EstimatorConfig
                             ) -> CalibrationResult:
    """``result`` (solved at δ) with the joint covariance: the six parameters' marginal
    block and σ_δ; δ left at its initial value when the data do not determine it."""
    covariance = joint_covariance(result, samples, delta_s)
    variance = covariance[-1, -1]
    std = float(math.sqrt(variance)) if np.isfinite(variance) and variance > 0 else math.inf
    if not std < config.max_s / 2.0:
        # The data do not determine δ (constant speeds): keep the initial value.
        result = _solve_at(samples, config.initial_s, estimator, config)
        return _advised(dataclasses.replace(result, time_offset=TimeOffsetEstimate(
            config.initial_s, std, estimated=False, determined=False, note=_ADVICE)))
    marginal = covariance[:N_PARAMS, :N_PARAMS]
    estimate = Estimate(result.estimate.params, marginal)
    inflation = std_inflation(marginal, result.estimate.covariance)
    # Early, from few samples, σ is not to be trusted yet (nor the deskew it would steer).
    determined = inflation <= config.max_std_inflation and \
        result.n_inliers >= config.min_samples
    at_limit = config.max_s - abs(delta_s) < _AT_LIMIT_S
    offset = TimeOffsetEstimate(delta_s, std, estimated=True, determined=determined,
                                note='' if determined else _ADVICE, std_inflation=inflation,
                                at_limit=at_limit)
    result = dataclasses.replace(result, estimate=estimate, time_offset=offset)
    return result if determined else _advised(result)


@dataclasses.dataclass(frozen=True)
class OffsetDrift:
    """δ of consecutive blocks of the drive (``values_s``, ``std_s``, at the block's middle
    ``times_s`` after the first sample) and their consistency: ``chi2`` of the blocks about
    the common δ, with ``len(values_s) − 1`` degrees of freedom; ``drifting`` when it is
    beyond the ``time_offset.drift_probability`` quantile."""

    values_s: tuple[float, ...]
    std_s: tuple[float, ...]
    times_s: tuple[float, ...]
    chi2: float
    drifting: bool

    @property
    def birge_ratio(self) -> float:
        """``sqrt(χ²/dof)``: how much the blocks scatter beyond their σ (1 when honest)."""
        return math.sqrt(self.chi2 / max(len(self.values_s) - 1, 1))


def offset_drift(samples: MotionSamples, result: CalibrationResult, config: TimeOffsetConfig,
                 estimator: EstimatorConfig) -> OffsetDrift | None:
    """δ estimated again on ``config.drift_blocks`` consecutive blocks of the samples (in
    stamp order), each with the six parameters free (:func:`search_time_offset` on the
    block's samples and inliers, within :data:`_BLOCK_SEARCH_SIGMA` of their σ around
    ``result``'s δ, at least ±:data:`_BLOCK_SEARCH_MIN_S`; σ from :func:`joint_covariance`
    over them), and the χ² of the blocks about ``result``'s δ. None when the blocks would have
    fewer than ``config.min_samples`` inliers each, or a block's δ is not determined by its
    data."""
    k = config.drift_blocks
    inliers = result.inlier_mask
    if k < 2 or int(inliers.sum()) < k * config.min_samples or result.time_offset is None:
        return None
    order = np.argsort(samples.start_ns, kind='stable') if samples.start_ns is not None else \
        np.arange(len(samples))
    delta = result.time_offset.value_s
    width = max(_BLOCK_SEARCH_SIGMA * result.time_offset.std_s * math.sqrt(k),
                _BLOCK_SEARCH_MIN_S)
    values, stds, times = [], [], []
    t0 = None if samples.start_ns is None else int(np.min(samples.start_ns))
    for block in np.array_split(order, k):
        block = np.sort(block)
        sub = samples.subset(block)
        part = dataclasses.replace(result, inlier_mask=inliers[block])
        value = search_time_offset(sub, part, config, estimator, around_s=delta, width_s=width)
        variance = joint_covariance(part, sub, value)[-1, -1]
        if not (np.isfinite(variance) and variance > 0.0):
            return None
        values.append(value)
        stds.append(math.sqrt(variance))
        times.append(0.0 if t0 is None else
                     float(np.median(samples.start_ns[block]) - t0) * 1e-9)
    v, w = np.array(values), 1.0 / np.array(stds) ** 2
    chi2 = float(np.sum(w * (v - delta) ** 2))
    drifting = chi2 > chi2_dist.ppf(config.drift_probability, k - 1)
    return OffsetDrift(tuple(values), tuple(stds), tuple(times), chi2, bool(drifting))


def _with_drift_check(result: CalibrationResult, samples: MotionSamples,
                      config: TimeOffsetConfig, estimator: EstimatorConfig
                      ) -> CalibrationResult:
    """``result`` with δ's blocks checked (:func:`offset_drift`). When they scatter beyond
    their σ, σ_δ is widened by their Birge ratio, and so is what δ's uncertainty costs the six
    (:func:`widened_for_offset`): their σ covers the δ of every block. A δ that drifts is said
    so, with the blocks' values, and is not determined: no single δ describes the drive."""
    offset = result.time_offset
    drift = offset_drift(samples, result, config, estimator)
    if drift is None:
        return result
    std = offset.std_s * max(drift.birge_ratio, 1.0)
    note, determined = offset.note, offset.determined
    if std > offset.std_s:
        covariance, growth = widened_for_offset(result, samples, offset.value_s, offset.std_s,
                                                std, estimator)
        result = dataclasses.replace(result, estimate=Estimate(result.estimate.params,
                                                               covariance))
    if drift.drifting:
        blocks = ', '.join(f'{v * 1e3:+.1f}' for v in drift.values_s)
        span = drift.times_s[-1] - drift.times_s[0]
        note = (f'not determined: the time offset varies along the drive: {blocks} ms in '
                f'{len(drift.values_s)} blocks over {span / 60.0:.0f} min (χ² '
                f'{drift.chi2:.1f}, {len(drift.values_s) - 1} dof): a drifting clock, or stamps '
                'that lag more at times; its σ and the six\'s are widened to cover it (the six '
                f'by up to {growth:.0%}); set the driver to stamp at capture, or sync the clocks')
        determined = False
    return dataclasses.replace(result, time_offset=dataclasses.replace(
        offset, std_s=std, note=note, drifting=drift.drifting, determined=determined,
        blocks_s=drift.values_s))


def widened_for_offset(result: CalibrationResult, samples: MotionSamples, delta_s: float,
                       std_s: float, widened_std_s: float, estimator: EstimatorConfig
                       ) -> tuple[NDArray[np.float64], float]:
    """The six's covariance with δ's variance grown from ``std_s²`` to ``widened_std_s²``:
    ``C + g gᵀ (σ'² − σ²)``, g = dp/dδ the secant of the closed form (inliers and noise
    fixed) over δ ± σ', so that it holds where the six are not linear in δ; and the largest
    relative growth of a σ [-]."""
    noise = _noise_of(result, samples)
    limit = samples.edge_grid.half_width_s
    lo, hi = max(delta_s - widened_std_s, -limit), min(delta_s + widened_std_s, limit)
    p_lo, p_hi = (solve_closed_form(shifted(samples, d), noise, result.inlier_mask,
                                    config=estimator).params for d in (lo, hi))
    g = (p_hi - p_lo) / (hi - lo)
    g[5] = math.remainder(p_hi[5] - p_lo[5], 2.0 * math.pi) / (hi - lo)
    covariance = result.estimate.covariance + np.outer(g, g) * (widened_std_s ** 2 - std_s ** 2)
    growth = float(np.max(np.sqrt(np.diag(covariance) / np.diag(result.estimate.covariance))) - 1)
    return covariance, growth


def std_inflation(with_offset: NDArray[np.float64], known_offset: NDArray[np.float64]) -> float:
    """The largest ``σ_i(δ estimated) / σ_i(δ known) − 1`` over the six parameters, from the
    marginal block of the 7×7 covariance and the 6×6 one at a fixed δ: what not knowing δ
    costs. δ is determined once this is small."""
    ratio = np.diag(with_offset) / np.maximum(np.diag(known_offset), 1e-300)
    return float(np.sqrt(np.max(ratio)) - 1.0)


def _advised(result: CalibrationResult) -> CalibrationResult:
    """The observability report with δ among the weak parameters and its advice."""
    report = result.observability
    report = dataclasses.replace(report, weak_parameters=report.weak_parameters + ('time_offset',),
                                 advice=report.advice + (_DRIVE,))
    return dataclasses.replace(result, observability=report)


#: What to drive when δ is not determined.
_DRIVE = ('drive starts and stops, and turns that begin and end (the time offset shows only '
          'while the wheel speeds change)')
#: The time offset's note while it is not determined.
_ADVICE = f'the laser-odometry time offset is not determined yet: {_DRIVE}'


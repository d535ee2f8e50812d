"""PL-ICP: ICP with the point-to-line metric (A. Censi, "An ICP variant using a point-to-line
metric", ICRA 2008), in numpy, exploiting the beam order of the reference scan.

Per iteration k, with the current estimate ``q_k = (t, θ)`` (pose of the current scan in the
reference frame):

1. Correspondences, projectively: each current point ``p_i`` is moved into the reference frame,
   ``p_i' = R(θ) p_i + t``, and matched to the reference segment whose two end points bracket its
   bearing (the two nearest reference points along the ordered beams). A lookup table from
   bearing to segment, built once per reference scan (:class:`ReferenceScan`, with the
   segments' lines), makes this a gather.
2. Gating: point-to-line distance below ``max_correspondence_dist_m``, then trimming of the
   worst fraction and an adaptive gate (see :class:`~odom_laser_calib.config.IcpConfig`).
3. The closed-form step: minimise Σ (n_iᵀ (R(θ) p_i + t - π_i))², Censi 2008 eq. (3) with
   ``C_i = n_i n_iᵀ``, *exactly* over ``x = (t_x, t_y, cos θ, sin θ)`` under ``cos² + sin² = 1``
   (Sec. IV, Lagrange multiplier, a 4th-order polynomial in λ): see :func:`solve_point_to_line`.

Repeat until the step is below ``epsilon_xy_m`` and ``epsilon_theta_rad``.

Failure is a value, not an exception: a :class:`MatchResult` with ``failure`` set has a NaN
pose and covariance, so a caller that ignores ``ok`` propagates NaN rather than a plausible
but wrong motion.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odom_laser_calib.config import IcpConfig
from odom_laser_calib.matching.reference import ReferenceScan, as_complex
from odom_laser_calib.matching.scan import PreparedScan

#: How many past estimates a new one is compared with to detect a correspondence cycle.
_CYCLE_MEMORY = 8
#: About this many distances are sampled to estimate the gate's quantiles.
_QUANTILE_SAMPLE = 256

#: Failure reasons a MatchResult can carry.
FAILURE_REASONS = ('too_few_points', 'invalid_guess', 'too_few_correspondences',
                   'degenerate_geometry', 'diverged', 'max_iterations', 'poor_fit')


@dataclass(frozen=True, kw_only=True)
class MatchResult:
    """Outcome of :func:`match`.

    ``pose`` is (x [m], y [m], θ [rad]) of the current scan in the reference scan's frame
    (maps current points into the reference frame); ``covariance`` is its 3×3 covariance
    [m², m·rad, rad²]. On failure both are all-NaN and ``failure`` names the reason (one of
    :data:`FAILURE_REASONS`) with a human ``message``.
    """

    pose: NDArray[np.float64]
    covariance: NDArray[np.float64]
    #: Correspondences used by the last step.
    n_correspondences: int
    #: RMS point-to-line distance of those correspondences at the solution [m].
    residual_m: float
    iterations: int
    converged: bool
    failure: str | None = None
    message: str = ''

    def __post_init__(self) -> None:
        for name in ('pose', 'covariance'):
            value = np.array(getattr(self, name), dtype=float)
            value.flags.writeable = False
            object.__setattr__(self, name, value)

    @property
    def ok(self) -> bool:
        return self.failure is None

    @classmethod
    def failed(cls, reason: str, message: str, *, n_correspondences: int = 0,
               residual_m: float = math.nan, iterations: int = 0) -> MatchResult:
        return cls(pose=np.full(3, np.nan), covariance=np.full((3, 3), np.nan),
                   n_correspondences=n_correspondences, residual_m=residual_m,
                   iterations=iterations, converged=False, failure=reason, message=message)


def solve_point_to_line(gram: list[list[float]]) -> tuple[float, float, float, float] | None:
    """The exact minimiser of the point-to-line cost, Censi 2008 Sec. IV.

    The cost is ``J(x) = xᵀ M x - 2 mᵀ x + β`` over ``x = (t_x, t_y, c, s)`` subject to
    ``c² + s² = 1``, where ``gram`` is the 5×5 (or larger) Gram matrix of the rows
    ``[a_i, b_i]`` with ``a_i = [n_x, n_y, n·p_i, n×p_i]`` (``M = Σ a aᵀ``, ``m = Σ a b``).

    Eliminating t (``t = A⁻¹(m_t - B r)``, with ``M = [[A, B], [Bᵀ, D]]``) leaves
    ``rᵀ S r - 2 hᵀ r`` on the unit circle, ``S = D - Bᵀ A⁻¹ B``. The Lagrange condition
    ``(S + λI) r = h``, ``|r| = 1`` is Censi's 4th-order polynomial in λ,
    ``det(S + λI)² = |adj(S + λI) h|²``; its largest real root is the global minimum (the one
    with ``S + λI ⪰ 0``). In S's eigenbasis it reads ``h₁²/(μ₁+λ)² + h₂²/(μ₂+λ)² = 1``, solved by
    Newton's method on ``1 - 1/|r(λ)|``, which is nearly linear, from a lower bound of the
    root, in a few steps.

    Returns ``(t_x, t_y, cos θ, sin θ)``, or None when the translation is unobservable (A
    singular) or the rotation is (h = 0).
    """
    r0, r1, r2, r3 = gram[0], gram[1], gram[2], gram[3]
    m00, m01, m02, m03, m0b = r0[0], r0[1], r0[2], r0[3], r0[4]
    m11, m12, m13, m1b = r1[1], r1[2], r1[3], r1[4]
    m22, m23, m2b, m33, m3b = r2[2], r2[3], r2[4], r3[3], r3[4]
    det_a = m00 * m11 - m01 * m01
    if not det_a > 1e-12 * (m00 + m11) ** 2:
        return None
    ia00, ia01, ia11 = m11 / det_a, -m01 / det_a, m00 / det_a
    # A⁻¹ B and A⁻¹ m_t
    p00, p01 = ia00 * m02 + ia01 * m12, ia00 * m03 + ia01 * m13
    p10, p11 = ia01 * m02 + ia11 * m12, ia01 * m03 + ia11 * m13
    u0, u1 = ia00 * m0b + ia01 * m1b, ia01 * m0b + ia11 * m1b
    s00 = m22 - (m02 * p00 + m12 * p10)
    s01 = m23 - (m02 * p01 + m12 * p11)
    s11 = m33 - (m03 * p01 + m13 * p11)
    h0 = m2b - (m02 * u0 + m12 * u1)
    h1 = m3b - (m03 * u0 + m13 * u1)
    # Eigen-decomposition of the 2x2 symmetric S: μ1 <= μ2, eigenvectors v1 ⟂ v2.
    half_diff = 0.5 * (s00 - s11)
    radius = math.hypot(half_diff, s01)
    phi = 0.5 * math.atan2(s01, half_diff)          # direction of the largest eigenvalue
    v2x, v2y = math.cos(phi), math.sin(phi)
    delta = 2.0 * radius                              # μ2 - μ1
    g1, g2 = v2x * h1 - v2y * h0, v2x * h0 + v2y * h1    # h in the eigenbasis (v1 = (-v2y, v2x))
    if g1 == 0.0 and g2 == 0.0:
        return None
    # y = λ + μ1 > 0; |r(y)|² = g1²/y² + g2²/(y + δ)² is decreasing, and >= 1 at both |g1| and
    # |h| - δ (as (y + δ)² >= y²): the root lies in [max(|g1|, |h| - δ), |h|].
    y = max(abs(g1), math.hypot(g1, g2) - delta, 1e-300)
    for _ in range(50):
        a, b = g1 / y, g2 / (y + delta)
        norm2 = a * a + b * b
        norm = math.sqrt(norm2)
        # f(y) = 1 - 1/|r|, f' = |r|'/|r|² = -(a²/y + b²/(y+δ)) / |r|³
        step = (1.0 - 1.0 / norm) * (norm2 * norm) / (a * a / y + b * b / (y + delta))
        y += step
        if abs(step) <= 1e-13 * y:
            break
    a, b = g1 / y, g2 / (y + delta)
    rx, ry = b * v2x - a * v2y, a * v2x + b * v2y
    rn = math.hypot(rx, ry)
    c, s = rx / rn, ry / rn
    return u0 - (p00 * c + p01 * s), u1 - (p10 * c + p11 * s), c, s


def _covariance(gram: list[list[float]], c: float, s: float, sigma2: float) -> NDArray[np.float64] | None:
    """σ² H⁻¹ with H the Gauss-Newton Hessian of the point-to-line cost in (x, y, θ) at the optimum.

    ``∂(n·(Rp + t))/∂θ = -s (n·p) + c (n×p)`` so ``H = Tᵀ M T`` with ``T = [[I₂, 0], [0, (-s, c)ᵀ]]``;
    inverted in closed form (adjugate over determinant). None when H is singular.
    """
    (m00, m01, m02, m03), (_, m11, m12, m13), (_, _, m22, m23), (_, _, _, m33) = \
        (row[:4] for row in gram[:4])
    h00, h01, h11 = m00, m01, m11
    h02, h12 = c * m03 - s * m02, c * m13 - s * m12
    h22 = s * s * m22 - 2.0 * s * c * m23 + c * c * m33
    a00, a01, a02 = h11 * h22 - h12 * h12, h02 * h12 - h01 * h22, h01 * h12 - h11 * h02
    a11, a12, a22 = h00 * h22 - h02 * h02, h01 * h02 - h00 * h12, h00 * h11 - h01 * h01
    det = h00 * a00 + h01 * a01 + h02 * a02
    if not det > 0.0:
        return None
    f = sigma2 / det
    return np.array([[f * a00, f * a01, f * a02], [f * a01, f * a11, f * a12], [f * a02, f * a12, f * a22]])


def _as_reference(scan: PreparedScan | ReferenceScan, config: IcpConfig) -> ReferenceScan:
    return scan if isinstance(scan, ReferenceScan) else ReferenceScan.build(scan, config)


def match(reference: PreparedScan | ReferenceScan, current: PreparedScan | ReferenceScan,
          initial_guess: ArrayLike, config: IcpConfig = IcpConfig()) -> MatchResult:
    """Pose (x, y, θ) of ``current`` in ``reference``'s frame, by PL-ICP from ``initial_guess``.

    ``initial_guess`` is the predicted pose (3,) of the current scan in the reference frame
    (e.g. from odometry). Pass :class:`ReferenceScan` objects to reuse the per-scan
    precomputation (a keyframe's ReferenceScan serves again when it becomes the reference).
    Scans with different beam counts or fields of view are fine: correspondences use
    the points' bearings, not beam indices.
    """
    ref = _as_reference(reference, config)
    cur = current.points_c if isinstance(current, ReferenceScan) else as_complex(current.points_xy_m)
    guess = np.asarray(initial_guess, dtype=float).reshape(-1)
    if guess.shape != (3,) or not np.isfinite(guess).all():
        return MatchResult.failed('invalid_guess', f'initial guess must be 3 finite numbers, got {guess}')
    n_cur, n_ref = cur.shape[0], ref.n_points
    need = config.min_correspondences
    if n_ref < need or n_cur < need:
        return MatchResult.failed('too_few_points', f'reference has {n_ref} and current {n_cur} '
                                  f'valid points, need {need} each')
    return _iterate(ref, cur, guess, config)


def _iterate(ref: ReferenceScan, cur: NDArray[np.complex128], guess: NDArray[np.float64],
             config: IcpConfig) -> MatchResult:
    """The PL-ICP loop. Written for few numpy calls per iteration, on preallocated buffers.

    At N = 360 an iteration is about 25 µs in some 20 numpy calls of 0.5-2 µs each (numpy's
    per-call cost dominates) plus the closed-form step in plain Python (~4 µs); the Gram
    matrix is one BLAS product of the gated rows, transposed, with the rows.
    """
    n = cur.shape[0]
    z = np.empty(n, dtype=np.complex128)           # current points in the reference frame
    bearing = np.empty(n)
    dist = np.empty(n)
    keep = np.empty(n, dtype=bool)                 # the correspondences that pass the gate
    kept_t = np.empty((6, n))                      # the rows, transposed, 0 where not kept
    conj_p = np.conj(cur)
    table, bin_threshold, seg_rows = ref.bin_to_segment, ref.bin_threshold, ref.segment_rows
    before = np.empty(n, dtype=bool)
    shift, bins_per_rad = math.pi * ref.bins_per_rad, ref.bins_per_rad
    gate = (config.max_correspondence_dist_m, 1.0 - config.trim_fraction, config.adaptive_quantile,
            config.adaptive_mult)
    # The gate's quantiles are estimated on every stride-th point: as good, and 3x cheaper.
    stride = max(1, n // _QUANTILE_SAMPLE)
    min_count = max(config.min_correspondences, int(config.min_correspondence_fraction * n))
    min_early = max(config.min_correspondences, int(0.5 * config.min_correspondence_fraction * n))
    x, y, th = (float(v) for v in guess)
    c, s = math.cos(th), math.sin(th)
    history = deque([(x, y, th)], maxlen=_CYCLE_MEMORY)
    eps_xy, eps_th = config.epsilon_xy_m, config.epsilon_theta_rad
    for iteration in range(1, config.max_iterations + 1):
        # 1. Projective correspondences: bearing of R p + t -> bracketing reference segment.
        np.multiply(cur, complex(c, s), out=z)
        z += complex(x, y)
        np.arctan2(z.imag, z.real, out=bearing)
        bearing *= bins_per_rad
        bearing += shift
        bins = bearing.astype(np.intp)
        seg = table.take(bins)
        np.less(bearing, bin_threshold.take(bins), out=before)
        seg -= before                               # before the bin's point: the segment before
        # Rows [n, n·conj(p), c] per current point; as floats [n_x, n_y, n·p, n×p, c, 0] = [a_i, b_i].
        rows = seg_rows.take(seg, axis=0)
        np.multiply(rows[:, 0], conj_p, out=rows[:, 1])
        rows_f = rows.view(np.float64)
        # 2. Point-to-line distances n·(R p + t) - c = a·x - b (eq. 3) and the gate.
        np.dot(rows_f, np.array((x, y, c, s, -1.0, 0.0)), out=dist)
        np.abs(dist, out=dist)
        threshold = _gate(dist[::stride], *gate)
        np.less_equal(dist, threshold, out=keep)
        n_corr = int(np.count_nonzero(keep))
        # The overlap is judged at the solution (a poor first guess may match few points at
        # first); fewer than half of it on the way ends the match early.
        if n_corr < min_early:
            return _too_few(n_corr, threshold, iteration, min_early)
        # 3. The closed-form step on the Gram matrix of the kept rows [a_i, b_i].
        np.multiply(rows_f.T, keep, out=kept_t)
        gram_np = np.dot(kept_t, rows_f)
        gram = gram_np.tolist()
        step = solve_point_to_line(gram)
        if step is None:
            return MatchResult.failed('degenerate_geometry', 'the correspondences do not '
                                      'constrain the translation (all normals parallel)',
                                      n_correspondences=n_corr, iterations=iteration)
        nx, ny, nc, ns = step
        nth = th + math.atan2(ns * c - nc * s, nc * c + ns * s)
        x, y, th, c, s = nx, ny, nth, nc, ns
        if _returned(history, x, y, th, eps_xy, eps_th):
            break
        history.append((x, y, th))
    else:
        if n_corr < min_count:
            return _too_few(n_corr, threshold, iteration, min_count)
        return MatchResult.failed('max_iterations', f'no convergence in {config.max_iterations} '
                                  'iterations', n_correspondences=n_corr,
                                  iterations=config.max_iterations)
    if n_corr < min_count:
        return _too_few(n_corr, threshold, iteration, min_count)
    spread = _normal_spread(keep @ ref.segment_smooth.take(seg, axis=0))
    return _finish((x, y, math.atan2(s, c)), guess, gram_np, spread, n_corr, iteration, config)


def _too_few(n_corr: int, threshold: float, iteration: int, need: int) -> MatchResult:
    return MatchResult.failed(
        'too_few_correspondences', f'{n_corr} correspondences within {threshold:.3g} m at '
        f'iteration {iteration}, need {need}', n_correspondences=n_corr, iterations=iteration)


def _returned(history: deque[tuple[float, float, float]], x: float, y: float, th: float,
              eps_xy: float, eps_th: float) -> bool:
    """Converged: the step is small, or the estimate returns to one of the last few (the
    correspondences cycle between sets whose solutions are that close)."""
    for hx, hy, hth in reversed(history):
        if abs(x - hx) < eps_xy and abs(y - hy) < eps_xy and abs(th - hth) < eps_th:
            return True
    return False


def _gate(sample: NDArray[np.float64], max_dist: float, trim_quantile: float,
          adaptive_quantile: float, adaptive_mult: float) -> float:
    """This iteration's distance threshold: the smallest of the maximum distance, the
    ``trim_quantile`` quantile and ``adaptive_mult`` x the ``adaptive_quantile`` quantile (if
    positive) of the distances below the maximum (estimated on a sample of them)."""
    ordered = sample.copy()
    ordered.sort()
    m = int(ordered.searchsorted(max_dist))       # the distances below the maximum come first
    if m < 2:
        return max_dist
    threshold = min(max_dist, float(ordered[int(trim_quantile * (m - 1))]))
    if adaptive_quantile > 0.0:
        threshold = min(threshold, adaptive_mult * float(ordered[int(adaptive_quantile * (m - 1))]))
    return threshold


def _normal_spread(sums: NDArray[np.float64]) -> float:
    """Smallest over largest eigenvalue of Σ n nᵀ, from ``sums`` = Σ [Re n², Im n², |n²|] of
    unit normals n (invalid normals are 0 and count for nothing).

    For a unit normal n = e^{iφ}, n nᵀ = (I + [[cos 2φ, sin 2φ], [sin 2φ, -cos 2φ]]) / 2, so the
    eigenvalues of the sum are (N ± |Σ n²|) / 2.
    """
    total, anisotropy = float(sums[2]), math.hypot(sums[0], sums[1])
    return (total - anisotropy) / (total + anisotropy) if total > 0.0 else 0.0


def _finish(pose: tuple[float, float, float], guess: NDArray[np.float64], gram: NDArray[np.float64],
            spread: float, n_corr: int, iterations: int, config: IcpConfig) -> MatchResult:
    """Quality checks and the covariance at the converged solution."""
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    x4 = np.array((x, y, c, s, -1.0, 0.0))
    cost = max(float(x4 @ gram @ x4), 0.0)
    residual = math.sqrt(cost / max(n_corr, 1))
    fail = dict(n_correspondences=n_corr, residual_m=residual, iterations=iterations)
    dxy = math.hypot(x - guess[0], y - guess[1])
    dth = abs(math.remainder(th - guess[2], 2.0 * math.pi))
    if dxy > config.max_deviation_xy_m or dth > config.max_deviation_theta_rad:
        return MatchResult.failed('diverged', f'solution is {dxy:.3f} m and {math.degrees(dth):.1f}° '
                                  'from the initial guess', **fail)
    if spread < config.min_normal_spread:
        return MatchResult.failed('degenerate_geometry', 'the matched surfaces leave one '
                                  f'direction unconstrained (normal spread {spread:.2g})', **fail)
    if residual > config.max_residual_m:
        return MatchResult.failed('poor_fit', f'RMS point-to-line residual {residual:.3f} m', **fail)
    cov = _covariance(gram[:4, :4].tolist(), c, s, 2.0 * config.range_noise_std_m ** 2)
    if cov is None:
        return MatchResult.failed('degenerate_geometry', 'the information matrix of the '
                                  'solution is singular', **fail)
    return MatchResult(pose=pose, covariance=cov, n_correspondences=n_corr, residual_m=residual,
                       iterations=iterations, converged=True)

"""PL-ICP: ICP with the point-to-line metric (A. Censi, "An ICP variant using a point-to-line
metric", ICRA 2008), in numpy, exploiting the beam order of the reference scan.

Per iteration k, with the current estimate ``q_k = (t, θ)`` (pose of the current scan in the
reference frame):

1. Correspondences, projectively: each current point ``p_i`` is moved into the reference frame,
   ``p_i' = R(θ) p_i + t``, and matched to the reference segment whose two end points bracket its
   bearing (the two nearest reference points along the ordered beams). A lookup table from
   bearing to segment, built once per reference scan, makes this a gather.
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
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odom_laser_calib.config import IcpConfig
from odom_laser_calib.scan import PreparedScan

#: Point-to-line offset given to invalid segments: no gate lets them through.
_INVALID_OFFSET_M = 1.0e9
#: How many past estimates a new one is compared with to detect a correspondence cycle.
_CYCLE_MEMORY = 8
#: About this many distances are sampled to estimate the gate's quantiles.
_QUANTILE_SAMPLE = 256
#: Points of the other end padded to each end of a 360° scan for the line fits.
_WRAP_PAD = 64
#: Bearing lookup bins per reference beam spacing.
_BINS_PER_BEAM = 4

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


@dataclass(frozen=True, eq=False)
class ReferenceScan:
    """A scan prepared for use as the reference of :func:`match`: build it once per scan.

    The reference points sorted by bearing define segments ``s`` from point ``s`` to ``s + 1``
    (and the last to the first for a 360° scan). Each segment carries the line of the
    point-to-line metric as a unit normal ``n_s`` (complex, ``n_x + i n_y``) and an offset
    ``c_s = n_s · π_s``; a jump (segment longer than ``max_segment_length_m``) gets an
    unreachable offset. ``bin_to_segment`` maps a bearing bin to the bracketing segment.
    """

    scan: PreparedScan
    segment_normal: NDArray[np.complex128]
    segment_offset_m: NDArray[np.float64]
    #: Complex squares n² of the normals of longer line fits (0 where there is none), for
    #: the degeneracy test.
    segment_smooth_normal_sq: NDArray[np.complex128]
    bin_to_segment: NDArray[np.intp]
    bins_per_rad: float
    #: The current-frame terms of this scan, when it is matched as the *current* scan.
    points_c: NDArray[np.complex128] = field(repr=False)

    @classmethod
    def build(cls, scan: PreparedScan, config: IcpConfig = IcpConfig()) -> ReferenceScan:
        z = scan.points_xy_m[:, 0] + 1j * scan.points_xy_m[:, 1]
        bearing = np.angle(z)
        order = np.argsort(bearing, kind='stable')
        zs, bs = z[order], bearing[order]
        normal, offset, smooth = _segment_lines(zs, full_circle=scan.full_circle, config=config)
        spacing_rad = abs(scan.angle_increment_rad) or 2.0 * np.pi / max(scan.n_beams, 1)
        bins_per_rad = _BINS_PER_BEAM / spacing_rad
        table = _bearing_table(bs, len(normal) - 1, full_circle=scan.full_circle,
                               bins_per_rad=bins_per_rad)
        return cls(scan=scan, segment_normal=normal, segment_offset_m=offset,
                   segment_smooth_normal_sq=smooth, bin_to_segment=table,
                   bins_per_rad=bins_per_rad, points_c=z)

    @property
    def n_points(self) -> int:
        return self.scan.n_points


def _segment_lines(zs: NDArray[np.complex128], *, full_circle: bool, config: IcpConfig
                   ) -> tuple[NDArray[np.complex128], NDArray[np.float64], NDArray[np.complex128]]:
    """The lines of the segments between bearing-consecutive reference points.

    Segment s joins sorted points s and s + 1. Its line for the metric is the
    total-least-squares line of the contiguous points within ``line_fit_length_m`` of arc
    length around the segment's middle, and always of its two end points: with length 0 it is
    the line through the two points (Censi 2008). A second, longer fit
    (``degeneracy_fit_length_m``) gives normals smooth enough to tell a featureless wall from
    range noise, for the degeneracy test. Segments longer than ``max_segment_length_m`` are
    jumps: invalid, and no fit crosses them.

    Returns (normal, offset, squared smooth normal), each of length ``S + 1``: S segments (M
    for a full circle, else M - 1) and a last, invalid one for bearings outside the field of
    view. The smooth normals are returned as complex squares n² (0 where invalid), which is
    all :func:`_normal_spread` needs.
    """
    m = zs.shape[0]
    n_seg = m if full_circle else max(m - 1, 0)
    if n_seg == 0:
        return np.ones(1, complex), np.full(1, _INVALID_OFFSET_M), np.zeros(1, complex)
    # A full circle is padded with the points of the other end, so that windows wrap around.
    pad = min(m, _WRAP_PAD) if full_circle else 0
    ze = np.concatenate([zs[m - pad:], zs, zs[:pad]]) if pad else zs
    n_pts = ze.shape[0]
    step = np.abs(np.diff(ze))
    jump = ~((step > 0.0) & (step <= config.max_segment_length_m))
    # Runs of contiguous points: first and one-past-last point of each point's run.
    idx = np.arange(n_pts - 1)
    run_start = np.concatenate([[0], np.maximum.accumulate(np.where(jump, idx, -1)) + 1])
    run_end = np.concatenate([np.minimum.accumulate(np.where(jump, idx, n_pts - 1)[::-1])[::-1] + 1,
                              [n_pts]])
    sum1 = np.concatenate([[0.0], np.cumsum(ze)])
    sum2 = np.concatenate([[0.0], np.cumsum(ze * ze)])
    seg = np.arange(pad, pad + n_seg)
    lo_limit, hi_limit = run_start[seg], run_end[seg + 1]
    spacing = np.maximum(step[seg], 1e-6)

    def scatter(length_m: float) -> tuple[NDArray, NDArray]:
        """Centroid and Σ (z - z̄)² of the 2k points s-k+1 .. s+k, k = length / (2 × the segment's
        length), within the run: the angle of Σ (z - z̄)² is twice the line's."""
        k = np.clip(np.ceil(0.5 * length_m / spacing), 1, pad or _WRAP_PAD).astype(np.intp)
        lo = np.maximum(seg + 1 - k, lo_limit)
        hi = np.minimum(seg + 1 + k, hi_limit)
        s1 = sum1[hi] - sum1[lo]
        centroid = s1 / (hi - lo)
        return centroid, (sum2[hi] - sum2[lo]) - s1 * centroid

    centroid, w = scatter(config.line_fit_length_m)
    _, w_smooth = scatter(config.degeneracy_fit_length_m)
    with np.errstate(invalid='ignore', divide='ignore'):
        normal = _half_angle_normal(w)
        normal_sq = -w_smooth / np.abs(w_smooth)      # (i t)² = -t², t² = w/|w|
    ok = ~jump[seg] & np.isfinite(normal)
    normal = np.where(ok, normal, 1.0 + 0j)
    offset = np.where(ok, (np.conj(normal) * centroid).real, _INVALID_OFFSET_M)
    normal_sq = np.where(ok & np.isfinite(normal_sq), normal_sq, 0j)
    return np.append(normal, 1.0 + 0j), np.append(offset, _INVALID_OFFSET_M), np.append(normal_sq, 0j)


def _half_angle_normal(w: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """i·sqrt(w/|w|): the unit normal of a line whose direction has twice the angle of w.

    With cos 2φ = Re w/|w|: cos φ = sqrt((1 + cos 2φ)/2), sin φ = ±sqrt((1 - cos 2φ)/2) with
    the sign of Im w; real square roots are several times cheaper than a complex one.
    """
    cos2 = w.real / np.abs(w)
    normal = np.empty(w.shape, dtype=np.complex128)
    normal.real = -np.copysign(np.sqrt(np.maximum(0.5 - 0.5 * cos2, 0.0)), w.imag)
    normal.imag = np.sqrt(np.maximum(0.5 + 0.5 * cos2, 0.0))
    return normal


def _bearing_table(sorted_bearing: NDArray[np.float64], sentinel: int, *, full_circle: bool,
                   bins_per_rad: float) -> NDArray[np.intp]:
    """Bin of ``(bearing + π) · bins_per_rad`` -> the segment from the last point at or before
    the bin to the next, i.e. the bracketing segment to within a bin (1/4 of the beam spacing,
    where either segment has the reference point in the query's direction on its line)."""
    n_bins = int(math.ceil(2.0 * np.pi * bins_per_rad)) + 2
    m = sorted_bearing.shape[0]
    if m == 0:
        return np.full(n_bins, sentinel, dtype=np.intp)
    point_bin = ((sorted_bearing + np.pi) * bins_per_rad).astype(np.intp)
    k = np.cumsum(np.bincount(point_bin, minlength=n_bins)[:n_bins]) - 1   # last point in bins <= b
    outside = (k < 0) | (k >= m - 1)
    # A full circle wraps around (the segment from the last point to the first).
    return np.where(outside, m - 1 if full_circle else sentinel, k).astype(np.intp)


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
    Newton's method on ``1 - 1/|r(λ)|``, which is concave and nearly linear, from a point left of
    the root, so it converges monotonically in a few steps.

    Returns ``(t_x, t_y, cos θ, sin θ)``, or None when the translation is unobservable (A
    singular) or the rotation is (h = 0).
    """
    (m00, m01, m02, m03, m0b), (_, m11, m12, m13, m1b), (_, _, m22, m23, m2b), \
        (_, _, _, m33, m3b) = (row[:5] for row in gram[:4])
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
    half_diff, mean = 0.5 * (s00 - s11), 0.5 * (s00 + s11)
    radius = math.hypot(half_diff, s01)
    phi = 0.5 * math.atan2(s01, half_diff)          # direction of the largest eigenvalue
    v2x, v2y = math.cos(phi), math.sin(phi)
    v1x, v1y = -v2y, v2x
    delta = 2.0 * radius                              # μ2 - μ1
    g1, g2 = v1x * h0 + v1y * h1, v2x * h0 + v2y * h1
    if g1 == 0.0 and g2 == 0.0:
        return None
    # y = λ + μ1 > 0; |r(y)|² = g1²/y² + g2²/(y + δ)²; root in [|g1|, |h|].
    y = max(abs(g1), 1e-300)
    for _ in range(50):
        a, b = g1 / y, g2 / (y + delta)
        norm2 = a * a + b * b
        norm = math.sqrt(norm2)
        # f(y) = 1 - 1/|r|, f' = |r|'/|r|² = -(a²/y + b²/(y+δ)) / |r|³
        f = 1.0 - 1.0 / norm
        df = (a * a / y + b * b / (y + delta)) / (norm2 * norm)
        step = f / df
        y += step
        if abs(step) <= 1e-13 * y:
            break
    a, b = g1 / y, g2 / (y + delta)
    rx, ry = a * v1x + b * v2x, a * v1y + b * v2y
    rn = math.hypot(rx, ry)
    c, s = rx / rn, ry / rn
    tx = u0 - (p00 * c + p01 * s)
    ty = u1 - (p10 * c + p11 * s)
    return tx, ty, c, s


def _covariance(gram: NDArray[np.float64], c: float, s: float, sigma2: float) -> NDArray[np.float64]:
    """σ² H⁻¹ with H the Gauss-Newton Hessian of the point-to-line cost in (x, y, θ) at the optimum.

    ``∂(n·(Rp + t))/∂θ = -s (n·p) + c (n×p)`` so ``H = Tᵀ M T`` with ``T = [[I₂, 0], [0, (-s, c)ᵀ]]``.
    """
    t = np.zeros((4, 3))
    t[0, 0] = t[1, 1] = 1.0
    t[2, 2], t[3, 2] = -s, c
    h = t.T @ gram[:4, :4] @ t
    return sigma2 * np.linalg.inv(h)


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
    cur = current.points_c if isinstance(current, ReferenceScan) else \
        current.points_xy_m[:, 0] + 1j * current.points_xy_m[:, 1]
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
    """The PL-ICP loop. Written for few numpy calls per iteration, on preallocated buffers."""
    n = cur.shape[0]
    rows = np.empty((n, 3), dtype=np.complex128)   # [n, n·conj(p), offset] per current point
    rows_f = rows.view(np.float64)                 # [n_x, n_y, n·p, n×p, offset, 0]: a_i, b_i
    z = np.empty(n, dtype=np.complex128)           # current points in the reference frame
    bearing = np.empty(n)
    dist = np.empty(n)
    conj_p = np.conj(cur)
    table, seg_n, seg_c = ref.bin_to_segment, ref.segment_normal, ref.segment_offset_m
    shift, bins_per_rad = math.pi * ref.bins_per_rad, ref.bins_per_rad
    max_dist = config.max_correspondence_dist_m
    # The gate's quantiles are estimated on every stride-th point: as good, and 3x cheaper.
    stride = max(1, n // _QUANTILE_SAMPLE)
    min_count = max(config.min_correspondences, int(config.min_correspondence_fraction * n))
    x, y, th = (float(v) for v in guess)
    c, s = math.cos(th), math.sin(th)
    history = [(x, y, th)]
    eps_xy, eps_th = config.epsilon_xy_m, config.epsilon_theta_rad
    for iteration in range(1, config.max_iterations + 1):
        # 1. Projective correspondences: bearing of R p + t -> bracketing reference segment.
        np.multiply(cur, complex(c, s), out=z)
        z += complex(x, y)
        np.arctan2(z.imag, z.real, out=bearing)
        bearing *= bins_per_rad
        bearing += shift
        seg = table.take(bearing.astype(np.intp))
        nrm = seg_n.take(seg)
        rows[:, 0] = nrm
        np.multiply(nrm, conj_p, out=rows[:, 1])
        rows[:, 2] = seg_c.take(seg)
        # 2. Point-to-line distances n·(R p + t) - c = a·x - b (eq. 3) and the gate.
        np.dot(rows_f, np.array([x, y, c, s, -1.0, 0.0]), out=dist)
        np.abs(dist, out=dist)
        threshold = _gate(dist[::stride], max_dist, config)
        keep = dist <= threshold
        n_corr = int(np.count_nonzero(keep))
        if n_corr < min_count:
            return MatchResult.failed(
                'too_few_correspondences', f'{n_corr} correspondences within {threshold:.3g} m at '
                f'iteration {iteration}, need {min_count}', n_correspondences=n_corr,
                iterations=iteration)
        # 3. The closed-form step on the Gram matrix of the kept rows [a_i, b_i].
        rows *= keep[:, None]
        gram_np = rows_f.T @ rows_f
        step = solve_point_to_line(gram_np.tolist())
        if step is None:
            return MatchResult.failed('degenerate_geometry', 'the correspondences do not '
                                      'constrain the translation (all normals parallel)',
                                      n_correspondences=n_corr, iterations=iteration)
        nx, ny, nc, ns = step
        nth = th + math.atan2(ns * c - nc * s, nc * c + ns * s)
        # Converged when the step is small, or when the estimate returns to one of the last
        # few (the correspondences cycle between sets whose solutions are that close).
        converged = any(abs(nx - hx) < eps_xy and abs(ny - hy) < eps_xy and abs(nth - hth) < eps_th
                        for hx, hy, hth in history[-_CYCLE_MEMORY:])
        x, y, th, c, s = nx, ny, nth, nc, ns
        if converged:
            break
        history.append((x, y, th))
    else:
        return MatchResult.failed('max_iterations', f'no convergence in {config.max_iterations} '
                                  'iterations', n_correspondences=n_corr,
                                  iterations=config.max_iterations)
    spread = _normal_spread(ref.segment_smooth_normal_sq.take(seg[keep]))
    return _finish(np.array([x, y, math.atan2(s, c)]), guess, gram_np, spread, n_corr, iteration,
                   config)


def _gate(sample: NDArray[np.float64], max_dist: float, config: IcpConfig) -> float:
    """This iteration's distance threshold: the smallest of the maximum distance, the
    ``1 - trim_fraction`` quantile and ``adaptive_mult`` x the ``adaptive_quantile`` quantile of
    the distances below the maximum (estimated on a sample of them)."""
    within = sample[sample < max_dist]
    m = within.shape[0]
    if m < 2:
        return max_dist
    k_trim = int((1.0 - config.trim_fraction) * (m - 1))
    if config.adaptive_quantile > 0.0:
        k_adapt = int(config.adaptive_quantile * (m - 1))
        part = np.partition(within, (k_adapt, k_trim))
        return min(max_dist, float(part[k_trim]), config.adaptive_mult * float(part[k_adapt]))
    return min(max_dist, float(np.partition(within, k_trim)[k_trim]))


def _normal_spread(normal_sq: NDArray[np.complex128]) -> float:
    """Smallest over largest eigenvalue of Σ n nᵀ, from the complex squares n² of unit normals.

    For a unit normal n = e^{iφ}, n nᵀ = (I + [[cos 2φ, sin 2φ], [sin 2φ, -cos 2φ]]) / 2, so the
    eigenvalues of the sum are (N ± |Σ n²|) / 2 (invalid normals are 0 and count for nothing).
    """
    total = float(np.abs(normal_sq).sum())
    anisotropy = abs(complex(normal_sq.sum()))
    return (total - anisotropy) / (total + anisotropy) if total > 0.0 else 0.0


def _finish(pose: NDArray[np.float64], guess: NDArray[np.float64], gram: NDArray[np.float64],
            spread: float, n_corr: int, iterations: int, config: IcpConfig) -> MatchResult:
    """Quality checks and the covariance at the converged solution."""
    x4 = np.array([pose[0], pose[1], math.cos(pose[2]), math.sin(pose[2]), -1.0, 0.0])
    cost = max(float(x4 @ gram @ x4), 0.0)
    residual = math.sqrt(cost / max(n_corr, 1))
    fail = dict(n_correspondences=n_corr, residual_m=residual, iterations=iterations)
    dxy = math.hypot(pose[0] - guess[0], pose[1] - guess[1])
    dth = abs(math.remainder(pose[2] - guess[2], 2.0 * math.pi))
    if dxy > config.max_deviation_xy_m or dth > config.max_deviation_theta_rad:
        return MatchResult.failed('diverged', f'solution is {dxy:.3f} m and {math.degrees(dth):.1f}° '
                                  'from the initial guess', **fail)
    if spread < config.min_normal_spread:
        return MatchResult.failed('degenerate_geometry', 'the matched surfaces leave one '
                                  f'direction unconstrained (normal spread {spread:.2g})', **fail)
    if residual > config.max_residual_m:
        return MatchResult.failed('poor_fit', f'RMS point-to-line residual {residual:.3f} m', **fail)
    sigma2 = 2.0 * config.range_noise_std_m ** 2
    cov = _covariance(gram, math.cos(pose[2]), math.sin(pose[2]), sigma2)
    return MatchResult(pose=pose, covariance=cov, n_correspondences=n_corr, residual_m=residual,
                       iterations=iterations, converged=True)

"""The reference scan of PL-ICP, prepared once per scan: its points sorted by bearing, the
line of each segment between bearing-consecutive points for the point-to-line metric (Censi,
"An ICP variant using a point-to-line metric", ICRA 2008, eq. (3): ``C_i = n_i n_iᵀ``, here
the total-least-squares line of a window of straight contiguous points around the segment),
a smoother line for the degeneracy test, and the lookup table from a bearing to the segment
that brackets it, which makes the projective correspondences of
:func:`~odom_laser_calib.matching.plicp.match` a gather.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from odom_laser_calib.config import IcpConfig
from odom_laser_calib.matching.scan import PreparedScan

#: Point-to-line offset given to invalid segments: no gate lets them through.
_INVALID_OFFSET_M = 1.0e9
#: Points of the other end padded to each end of a 360° scan for the line fits.
_WRAP_PAD = 64
#: Line fits of at most this many points pass the straightness test: too few to tell a bend.
_ALWAYS_STRAIGHT_POINTS = 4
#: Bearing lookup bins per reference beam spacing.
_BINS_PER_BEAM = 4
#: At most this many bearing lookup bins (8 MB): the table's size never follows a broken
#: driver's angle_increment (1e-7 rad would ask for 2.5e8 bins); coarser bins only make
#: the bracketing segment approximate.
_MAX_TABLE_BINS = 1 << 20


@dataclass(frozen=True, eq=False)
class ReferenceScan:
    """A scan prepared for use as the reference of :func:`~odom_laser_calib.matching.plicp.match`:
    build it once per scan.

    The reference points sorted by bearing define segments ``s`` from point ``s`` to ``s + 1``
    (and the last to the first for a 360° scan). Each segment carries the line of the
    point-to-line metric as a unit normal ``n_s`` (complex, ``n_x + i n_y``) and an offset
    ``c_s = n_s · π_s``; a jump (segment longer than ``max_segment_length_m``) gets an
    unreachable offset. ``bin_to_segment`` maps a bearing bin to the bracketing segment.
    """

    scan: PreparedScan
    #: Per segment, its part of a row of the Gram matrix of ``plicp._iterate``: ``[n_s, 0, c_s]``
    #: (complex), the middle term ``n_s · conj(p)`` being the current point's, shape (S + 1, 3).
    segment_rows: NDArray[np.complex128]
    #: Per segment, ``[Re n², Im n², |n²|]`` of the normal n of a longer line fit (all 0 where
    #: there is none), for the degeneracy test, shape (S + 1, 3).
    segment_smooth: NDArray[np.float64]
    bin_to_segment: NDArray[np.intp]
    #: Per bin, where in it its last point lies (``(bearing + π) · bins_per_rad``, -inf for
    #: none): queries before it belong to the segment before (see :func:`_bearing_table`).
    bin_threshold: NDArray[np.float64]
    bins_per_rad: float
    #: The current-frame terms of this scan, when it is matched as the *current* scan.
    points_c: NDArray[np.complex128] = field(repr=False)

    @classmethod
    def build(cls, scan: PreparedScan, config: IcpConfig = IcpConfig()) -> ReferenceScan:
        z = as_complex(scan.points_xy_m)
        bearing = np.arctan2(z.imag, z.real)
        order = np.argsort(bearing, kind='stable')
        rows, smooth = _segment_lines(z.take(order), full_circle=scan.full_circle, config=config)
        spacing_rad = abs(scan.angle_increment_rad) or 2.0 * np.pi / max(scan.n_beams, 1)
        bins_per_rad = min(_BINS_PER_BEAM / spacing_rad, (_MAX_TABLE_BINS - 3) / (2.0 * np.pi))
        table, threshold = _bearing_table(bearing.take(order), bins_per_rad=bins_per_rad,
                                          full_circle=scan.full_circle)
        return cls(scan=scan, segment_rows=rows, segment_smooth=smooth, bin_to_segment=table,
                   bin_threshold=threshold,
                   bins_per_rad=bins_per_rad, points_c=z)

    @property
    def n_points(self) -> int:
        return self.scan.n_points

    @property
    def segment_normal(self) -> NDArray[np.complex128]:
        """Unit normal ``n_s`` of each segment's line, (S + 1,) complex."""
        return self.segment_rows[:, 0]

    @property
    def segment_offset_m(self) -> NDArray[np.float64]:
        """Offset ``c_s = n_s · π_s`` of each segment's line [m], (S + 1,)."""
        return self.segment_rows[:, 2].real


def as_complex(points_xy: NDArray[np.float64]) -> NDArray[np.complex128]:
    """(N, 2) points as N complex numbers x + i y (a view when the array is C-contiguous)."""
    return np.ascontiguousarray(points_xy, dtype=np.float64).view(np.complex128).reshape(-1)


def _segment_lines(zs: NDArray[np.complex128], *, full_circle: bool, config: IcpConfig
                   ) -> tuple[NDArray[np.complex128], NDArray[np.float64]]:
    """The lines of the segments between bearing-consecutive reference points.

    Segment s joins sorted points s and s + 1. Its line for the metric is the
    total-least-squares line of a window of contiguous points that holds both end points: of
    about ``line_fit_length_m`` of arc length (2k points), centred on the segment, if those
    points are straight (RMS residual within ``max_line_rms_sigma`` × ``range_noise_std_m``);
    else the straighter of the windows that end at the segment's second point or start at its
    first; else the same with k/2 and k/4 (:func:`_straight_fits`). A segment none of whose
    windows is straight spans a corner or an edge and gets no line: a line bent across a
    corner biases every match the same way (issue 9: +0.22 mm along a forward 270° scanner's
    x per pair). With length 0 the line is the one through the two points (Censi 2008). A
    second, longer, always centred fit (``degeneracy_fit_length_m``) gives normals smooth
    enough to tell a featureless wall from range noise, for the degeneracy test. Segments
    longer than ``max_segment_length_m`` are jumps: invalid, and no fit crosses them.

    Returns the rows ``[n, 0, c]`` (S + 1, 3) and the smooth ``[Re n², Im n², |n²|]`` (S + 1, 3)
    of :class:`ReferenceScan`: S segments (M for a full circle, else M - 1) and a last, invalid
    one for bearings outside the field of view.
    """
    m = zs.shape[0]
    n_seg = m if full_circle else max(m - 1, 0)
    rows = np.zeros((n_seg + 1, 3), dtype=np.complex128)
    rows[:, 0] = 1.0
    rows[:, 2] = _INVALID_OFFSET_M
    smooth = np.zeros((n_seg + 1, 3))
    if n_seg == 0:
        return rows, smooth
    # A full circle is padded with the points of the other end, so that windows wrap around.
    pad = min(m, _WRAP_PAD) if full_circle else 0
    ze = np.concatenate([zs[m - pad:], zs, zs[:pad]]) if pad else zs
    step = np.abs(ze[1:] - ze[:-1])
    contiguous = (step > 0.0) & (step <= config.max_segment_length_m)
    segs = slice(pad, pad + n_seg)                # the segments of zs among those of ze
    lo_limit, hi_limit = _run_limits(contiguous, segs)
    # Window half-widths k (in points) of both fits: row 0 the metric's, row 1 the smooth one;
    # the floor on the length makes k >= 1.
    half_length = np.array(((max(0.5 * config.line_fit_length_m, 1e-9),),
                            (max(0.5 * config.degeneracy_fit_length_m, 1e-9),)))
    k = np.ceil(half_length / np.maximum(step[segs], 1e-6))
    np.minimum(k, pad or _WRAP_PAD, out=k)
    k = k.astype(np.intp)
    seg_end = np.arange(pad + 1, pad + n_seg + 1)  # the second point of each segment
    # The metric's line (Censi 2008 fits the two points; dense scans need more): the first
    # straight one of windows of 2k, k/2 and k/4 points holding both of the segment's points,
    # each centred, else ending at its second or starting at its first point, the straighter
    # of those two. Straight: RMS residual within max_line_rms_sigma range-noise σ. So a
    # fit bends neither across a corner nor, on a straight wall, away from the centred window
    # (choosing among windows by their noise would bias the normals). None is straight: the
    # segment spans a corner or an edge and gets no line.
    moments = _moments(ze)
    # Both centred fits at once: row 0 the metric's first choice, row 1 the smooth one.
    lo = np.maximum(seg_end - k, lo_limit)
    hi = np.minimum(seg_end + k, hi_limit)
    centroid, minus_scatter, spread = _window_scatter(moments, lo, hi)
    centroid, fit = _straight_fits(moments, seg_end, k[0], lo_limit, hi_limit,
                                   (config.max_line_rms_sigma * config.range_noise_std_m) ** 2,
                                   centred=(centroid[0], minus_scatter[0], spread[0], hi[0] - lo[0]))
    straight = centroid.real < _INVALID_OFFSET_M
    fits = np.array((fit, minus_scatter[1]))
    magnitude = np.abs(fits)
    fitted = magnitude > 0.0
    np.maximum(magnitude, 1e-300, out=magnitude)
    normal_sq = fits / magnitude                   # n² = (i t)² = -t², t² = scatter / |scatter|
    ok = contiguous[segs] & fitted[0] & straight
    normal = np.sqrt(normal_sq[0])                 # either sign is a normal
    np.copyto(rows[:n_seg, 0], normal, where=ok)
    np.copyto(rows[:n_seg, 2], normal.real * centroid.real + normal.imag * centroid.imag, where=ok)
    smooth_ok = (ok & fitted[1])[:, None]
    np.copyto(smooth[:n_seg, :2], normal_sq[1].view(np.float64).reshape(-1, 2), where=smooth_ok)
    np.copyto(smooth[:n_seg, 2:], 1.0, where=smooth_ok)
    return rows, smooth


def _run_limits(contiguous: NDArray[np.bool_], segs: slice) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """For the contiguous ones among the segments ``segs`` (segment s joins points s and s + 1;
    ``contiguous[s]`` is False for a jump): the first point of the segment's run of contiguous
    points and one past its last point (the values for jumps are meaningless)."""
    n_pts = contiguous.shape[0] + 1
    jumps = np.flatnonzero(~contiguous)
    # Runs start at 0 and after each jump, and end at each jump and at the last point.
    edges = np.empty(jumps.shape[0] + 2, dtype=np.intp)
    edges[0], edges[-1] = 0, n_pts
    np.add(jumps, 1, out=edges[1:-1])
    run = jumps.searchsorted(np.arange(segs.start, segs.stop))   # jumps before each segment
    return edges.take(run), edges.take(run + 1)


def _moments(ze: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """Cumulative sums of z, z² and |z|² (rows 0 .. M, the first 0), (M + 1, 3)."""
    moments = np.empty((ze.shape[0] + 1, 3), dtype=np.complex128)
    moments[0] = 0.0
    moments[1:, 0] = ze
    np.multiply(ze, ze, out=moments[1:, 1])
    moments[1:, 2] = ze.real * ze.real + ze.imag * ze.imag
    np.add.accumulate(moments, axis=0, out=moments)
    return moments


def _window_scatter(moments: NDArray[np.complex128], lo: NDArray[np.intp], hi: NDArray[np.intp]
                    ) -> tuple[NDArray[np.complex128], NDArray[np.complex128], NDArray[np.float64]]:
    """Per window (points ``lo .. hi - 1``, any shape of ``lo``/``hi``): the centroid z̄,
    -Σ (z - z̄)² and Σ |z - z̄|², from the cumulative ``moments``. The angle of Σ (z - z̄)² is
    twice the angle of the window's total-least-squares line, and
    (Σ |z - z̄|² - |Σ (z - z̄)²|) / 2 is its residual sum of squares."""
    window = moments.take(hi, axis=0)               # (..., 3): Σ z, Σ z², Σ |z|² per window
    window -= moments.take(lo, axis=0)
    count = np.maximum(hi - lo, 1)
    s1 = window[..., 0]
    mean = s1 / count
    spread = window[..., 2].real - (mean.real * s1.real + mean.imag * s1.imag)
    s1 *= mean                                      # (Σ z)² / n ...
    s1 -= window[..., 1]                            # ... - Σ z² = -Σ (z - z̄)²
    return mean, s1, spread


def _straight_fits(moments: NDArray[np.complex128], seg_end: NDArray[np.intp], k: NDArray[np.intp],
                   lo_limit: NDArray[np.intp], hi_limit: NDArray[np.intp], max_ms_m2: float, *,
                   centred: tuple[NDArray, NDArray, NDArray, NDArray]
                   ) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
    """Centroid and -Σ (z - z̄)² of each segment's metric fit (see :func:`_segment_lines`):
    windows of 2k, k/2 and k/4 points (at least 2 per side where k allows), longest first; at
    each length the centred window if its mean squared residual ``(spread - |scatter|) / 2 /
    (n - 2)`` is at most ``max_ms_m2``, else the straighter of the windows ending at the
    segment's second point and starting at its first, if that one is. Windows of
    :data:`_ALWAYS_STRAIGHT_POINTS` points or fewer hold too little to tell a bend from noise
    and count as straight. ``centred`` is the centroid, -scatter, spread and count of the
    centred 2k windows, already computed; every other window is computed only for the
    segments still open. A segment with no straight window gets the centroid
    ``_INVALID_OFFSET_M``."""
    centroid, fit, spread, count = centred
    ok = _mean_square(fit, spread, count) <= max_ms_m2
    if ok.all():
        return centroid, fit
    centroid = np.where(ok, centroid, _INVALID_OFFSET_M)
    fit = fit.copy()
    open_ = np.flatnonzero(~ok)
    previous = k
    for divisor in (1, 2, 4):
        kk = np.maximum((k + divisor - 1) // divisor, np.minimum(k, 2))
        if divisor > 1:                             # segments whose k did not shrink are done
            open_ = open_[kk.take(open_) < previous.take(open_)]
        if open_.shape[0] == 0:
            break
        previous = kk
        e, kk = seg_end.take(open_), kk.take(open_)
        centre = (e - kk, e + kk) if divisor > 1 else None
        lows = ([centre[0]] if centre else []) + [e + 1 - 2 * kk, e - 1]
        highs = ([centre[1]] if centre else []) + [e + 1, e - 1 + 2 * kk]
        lo = np.maximum(np.array(lows), lo_limit.take(open_))
        hi = np.minimum(np.array(highs), hi_limit.take(open_))
        mean, minus_scatter, spread = _window_scatter(moments, lo, hi)
        score = _mean_square(minus_scatter, spread, hi - lo)
        first = 1 if centre else 0                  # the row of the first side window
        side = np.where(score[first] <= score[first + 1], first, first + 1)
        choice = np.where(score[0] <= max_ms_m2, 0, side) if centre else side
        cols = np.arange(open_.shape[0])
        done = score[choice, cols] <= max_ms_m2
        centroid[open_[done]] = mean[choice[done], cols[done]]
        fit[open_[done]] = minus_scatter[choice[done], cols[done]]
        open_ = open_[~done]
    return centroid, fit


def _mean_square(minus_scatter: NDArray[np.complex128], spread: NDArray[np.float64],
                 count: NDArray[np.intp]) -> NDArray[np.float64]:
    """Mean squared residual of TLS line fits per degree of freedom, (spread - |scatter|) /
    2 / (n - 2); 0 for :data:`_ALWAYS_STRAIGHT_POINTS` points or fewer."""
    rss = 0.5 * (spread - np.abs(minus_scatter))
    return np.where(count > _ALWAYS_STRAIGHT_POINTS, rss / np.maximum(count - 2.0, 1.0), 0.0)


def _bearing_table(sorted_bearing: NDArray[np.float64], *, bins_per_rad: float, full_circle: bool
                   ) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    """Bin of ``u = (bearing + π) · bins_per_rad`` -> the segment that brackets the bearing.

    ``table[b]`` is the segment from the last point in bins ``<= b`` to the next; a query in
    the same bin as that point but before it belongs to the segment before: ``threshold[b]``
    is that point's ``u`` (-inf where the bin holds no point), and the segment is
    ``table[b] - (u < threshold[b])``. Without that correction the lookup is off
    by one segment, always towards the higher bearings, for the queries that precede a point
    within its bin, which biased the rotation of matches between deskewed scans (whose points
    fall anywhere within their bins) by about +2 millidegrees per pair.

    Bins before the first point and from the last point on map to segment M - 1: for a full
    circle that is the one from the last point to the first, otherwise the invalid sentinel.
    A query before the first point within its bin maps to segment -1, the last row (the
    invalid sentinel), or for a full circle to segment 0.
    """
    n_bins = int(math.ceil(2.0 * np.pi * bins_per_rad)) + 2
    m = sorted_bearing.shape[0]
    threshold = np.full(n_bins, -np.inf)
    if m == 0:
        return np.zeros(n_bins, dtype=np.intp), threshold
    coordinate = (sorted_bearing + np.pi) * bins_per_rad
    point_bin = coordinate.astype(np.intp)
    table = np.add.accumulate(np.bincount(point_bin, minlength=n_bins)[:n_bins])
    table -= 1                                  # the last point in bins <= b
    table[:point_bin[0]] = m - 1
    threshold[point_bin] = coordinate           # the last point of each bin wins
    if full_circle:
        threshold[point_bin[0]] = -np.inf
    return table, threshold

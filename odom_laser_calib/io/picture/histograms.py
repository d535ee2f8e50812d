"""The residual histograms: measured minus predicted laser motion per component, inliers and
outliers stacked, with the Gaussian of the estimated scan-matching noise."""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from odom_laser_calib.io.picture.draw import Box, fmt_tick, nice_step, polylines, put_text
from odom_laser_calib.io.picture.style import (
    AA,
    AXIS_COLOR,
    GRID_COLOR,
    HIST_INLIER_COLOR,
    HIST_OUTLIER_COLOR,
    MUTED_TEXT_COLOR,
    NOISE_CURVE_COLOR,
)

#: Residual components: label, unit, factor from SI, decimals of the noise σ.
RESIDUALS = (('x', 'mm', 1e3, 2), ('y', 'mm', 1e3, 2),
              ('theta', 'deg', float(np.rad2deg(1.0)), 3))


@dataclass(frozen=True)
class HistogramAxes:
    """What a residual histogram shows: x from ``-half`` to ``half`` (ticks ``tick`` apart),
    the bin ``edges``, the inlier and outlier ``counts`` per bin (values beyond ±half in the
    edge bins, ``beyond`` of them), y from 0 to ``y_max`` (ticks ``y_tick`` apart), and
    ``peak``: the height of the noise's Gaussian at 0, ``n_inliers · bin width / (√(2π) σ)``
    (0 when there is none), which the y range includes."""

    half: float
    tick: float
    edges: NDArray[np.float64]
    counts_in: NDArray[np.int64]
    counts_out: NDArray[np.int64]
    beyond: int
    y_max: float
    y_tick: float
    peak: float


def histogram_axes(values: NDArray, inlier: NDArray[np.bool_], noise_std: float
                   ) -> HistogramAxes:
    """The axes and counts of the histogram of ``values`` (display units) with its Gaussian of
    standard deviation ``noise_std`` over the inliers."""
    inl = values[inlier]
    ref = np.abs(inl) if inl.size else np.abs(values)
    spread = float(np.quantile(ref, 0.99)) if ref.size else 0.0
    half = max(spread * 1.1, 4.5 * noise_std, 1e-9)
    tick = nice_step(2 * half, 6)
    half = math.ceil(half / tick - 1e-9) * tick
    n_bins = int(np.clip(round(2.0 * math.sqrt(max(values.size, 1))), 25, 81))
    edges = np.linspace(-half, half, n_bins + 1)
    clipped = np.clip(values, -half, half)
    c_in, _ = np.histogram(clipped[inlier], edges)
    c_out, _ = np.histogram(clipped[~inlier], edges)
    peak = 0.0
    if noise_std > 0 and inl.size:
        peak = inl.size * (edges[1] - edges[0]) / (math.sqrt(2 * math.pi) * noise_std)
    top = max(float((c_in + c_out).max()), peak, 1.0)
    y_tick = nice_step(top, 4)
    y_max = math.ceil(top * 1.08 / y_tick) * y_tick
    return HistogramAxes(half, tick, edges, c_in, c_out, int(np.sum(np.abs(values) > half)),
                         y_max, y_tick, peak)


def draw_histogram(img: NDArray, box: Box, values: NDArray, inlier: NDArray[np.bool_], *,
                   label: str, unit: str, noise_std: float, decimals: int = 2) -> None:
    """Stacked histogram of ``values`` (display units): inliers, then outliers on top, with
    the Gaussian of ``noise_std`` over the inliers (within the y range)."""
    axes = histogram_axes(values, inlier, noise_std)
    half, tick, edges, y_max, y_tick = axes.half, axes.tick, axes.edges, axes.y_max, axes.y_tick
    c_in, c_out = axes.counts_in, axes.counts_out
    n_inliers = int(np.count_nonzero(inlier))

    def xp(v: NDArray | float) -> NDArray:
        return box.x0 + (np.asarray(v) + half) / (2 * half) * box.w

    def yp(c: NDArray | float) -> NDArray:
        return box.y1 - np.asarray(c) / y_max * box.h

    for k in np.arange(0, y_max + 0.5 * y_tick, y_tick):
        y = int(round(yp(k)))
        if k > 0:
            cv2.line(img, (box.x0, y), (box.x1, y), GRID_COLOR, 1)
        put_text(img, fmt_tick(k, y_tick), (box.x0 - 6, y), scale=0.4, color=MUTED_TEXT_COLOR,
                 align='right', valign='middle')
    for i in range(edges.size - 1):
        xa, xb = int(round(xp(edges[i]))) + 1, int(round(xp(edges[i + 1])))
        ya, yb = int(round(yp(c_in[i]))), int(round(yp(c_in[i] + c_out[i])))
        if c_in[i]:
            cv2.rectangle(img, (xa, ya), (xb, box.y1), HIST_INLIER_COLOR, -1)
        if c_out[i]:
            cv2.rectangle(img, (xa, yb), (xb, ya), HIST_OUTLIER_COLOR, -1)
    if axes.peak > 0:
        xs = np.linspace(-half, half, 201)  # odd: the peak at 0 is a point of the curve
        pdf = axes.peak * np.exp(-0.5 * (xs / noise_std) ** 2)
        polylines(img, np.column_stack([xp(xs), yp(pdf)]), NOISE_CURVE_COLOR, 1)
    # Axes and x ticks.
    cv2.line(img, (box.x0, box.y1), (box.x1, box.y1), AXIS_COLOR, 1)
    cv2.line(img, (box.x0, box.y0), (box.x0, box.y1), AXIS_COLOR, 1)
    for v in np.arange(-half, half + 0.5 * tick, tick):
        x = int(round(xp(v)))
        cv2.line(img, (x, box.y1), (x, box.y1 + 4), AXIS_COLOR, 1)
        put_text(img, fmt_tick(v, tick), (x, box.y1 + 8), scale=0.4, color=MUTED_TEXT_COLOR,
                 align='center', valign='top')
    title_w, _ = put_text(img, f'residual {label} [{unit}]', (box.x0, box.y0 - 8), scale=0.55,
                          thickness=1)
    n_out = int((~inlier).sum())
    note = f'{n_inliers} inliers, {n_out} outliers; noise σ {noise_std:.{decimals}f} {unit}'
    put_text(img, note, (box.x1, box.y0 - 8), scale=0.42, color=MUTED_TEXT_COLOR, align='right',
             max_width=box.w - title_w - 16)
    if axes.beyond:
        put_text(img, f'{axes.beyond} beyond ±{fmt_tick(half, tick)}, in the edge bins',
                 (box.x1 - 4, box.y0 + 14), scale=0.4, color=HIST_OUTLIER_COLOR, align='right',
                 max_width=box.w - 8)


def draw_histogram_legend(img: NDArray, x: int, y: int) -> None:
    for color, label, kind in ((HIST_INLIER_COLOR, 'inliers', 'bar'),
                               (HIST_OUTLIER_COLOR, 'outliers (not in the inlier set)', 'bar'),
                               (NOISE_CURVE_COLOR, 'Gaussian of the estimated noise', 'line')):
        if kind == 'bar':
            cv2.rectangle(img, (x, y - 6), (x + 18, y + 6), color, -1)
        else:
            cv2.line(img, (x, y), (x + 18, y), color, 1, AA)
        w, _ = put_text(img, label, (x + 26, y), scale=0.45, valign='middle')
        x += 26 + w + 22

"""The calibration report picture, drawn with OpenCV (no GUI, no matplotlib).

One image, :data:`IMAGE_SIZE` pixels, white background:

- left, the trajectories: the laser's, from composing the scan-matching motions of the samples
  in order, beside the laser's as the odometry predicts it (``⊖ℓ ⊕ r ⊕ ℓ``, Censi et al. 2013,
  eq. 2) before calibration (nominal wheel radius and base, the initial laser pose) and after
  (the calibrated parameters). All are laser positions in the laser frame at the start of the
  first sample, with a scale bar, a legend and the distance of each odometry end point from
  the laser's. A break in the chain of samples (a sample that does not start where the
  previous one ended, within :data:`CHAIN_TOLERANCE_NS`) starts a new polyline segment from
  the current pose: the motion over the gap is unknown, so none is drawn.
- right, a histogram per residual component (measured minus predicted laser motion at the
  estimate: x, y [mm], θ [deg]), inliers and outliers stacked in different colours, with the
  Gaussian of the estimated scan-matching noise; below, the six estimates with 1σ (and the
  truth and errors when given).

Over the outlier intervals (wheel slip, bad matches: samples outside the result's inlier
mask, marked on the laser trajectory) the odometry trajectories take the scan-matching
motion by default, since no calibration can fix a slipping wheel (``bridge_outliers``).

Only numpy and cv2: this module never imports rclpy.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import se2
from .estimator import CalibrationResult
from .likelihood import PARAM_NAMES, predict_laser_motion, residuals
from .persistence import OutputPathError, write_bytes_atomic
from .report import DISPLAY
from .samples import MotionSamples

#: (width, height) of the picture [px].
IMAGE_SIZE = (1600, 1000)
# Layout [px]: panels as (x0, y0, x1, y1).
#: The trajectory plot (its frame).
TRAJECTORY_PANEL = (30, 100, 885, 970)
#: The plot areas of the x, y and θ residual histograms (axes included, labels outside).
HISTOGRAM_PANELS = ((975, 160, 1575, 268), (975, 326, 1575, 434), (975, 492, 1575, 600))
_RIGHT_X = 925
#: The parameter table and the lines below it.
TABLE_PANEL = (_RIGHT_X, 656, 1575, 976)
#: A sample continues the chain when it starts within this of the previous one's end [ns].
CHAIN_TOLERANCE_NS = 1_000_000

# Colours, BGR. Every plot element has its own, so that a test can find its pixels.
BACKGROUND = (255, 255, 255)
TEXT_COLOR = (40, 40, 40)
MUTED_TEXT_COLOR = (110, 110, 110)
AXIS_COLOR = (90, 90, 90)
GRID_COLOR = (232, 232, 232)
FRAME_COLOR = (200, 200, 200)
ROW_SHADE_COLOR = (246, 246, 246)
#: The laser trajectory from scan matching (green, drawn wide underneath).
LASER_COLOR = (60, 170, 40)
#: Odometry before calibration (orange).
BEFORE_COLOR = (20, 130, 250)
#: Odometry after calibration (dark blue, drawn narrow on top of the laser's).
AFTER_COLOR = (170, 60, 20)
#: Histogram bars of the inlier residuals (light steel blue).
HIST_INLIER_COLOR = (205, 170, 125)
#: Histogram bars of the outlier residuals, and outlier marks on the laser trajectory (red).
HIST_OUTLIER_COLOR = (45, 40, 215)
#: The Gaussian of the estimated scan-matching noise over the histograms.
NOISE_CURVE_COLOR = (60, 60, 60)
#: Chain-break marks on the laser trajectory.
BREAK_COLOR = (150, 60, 150)

FONT = cv2.FONT_HERSHEY_SIMPLEX
TITLE_FONT = cv2.FONT_HERSHEY_DUPLEX
_AA = cv2.LINE_AA
#: Drawn with this many fractional bits, so that lines are placed to 1/16 px.
_SHIFT = 4
#: The 'before' trajectory is clipped (not fitted) when it spans more than this times the
#: laser's extent, so that a diverging nominal odometry does not shrink the rest to a dot.
_BEFORE_MAX_EXTENT = 2.5
#: Break and outlier marks are drawn only up to these counts (beyond, only the legend counts).
_MAX_BREAK_MARKS = 60
_MAX_OUTLIER_MARKS = 400

#: Residual components: label, unit, factor from SI, decimals of the noise σ.
_RESIDUALS = (('x', 'mm', 1e3, 2), ('y', 'mm', 1e3, 2),
              ('theta', 'deg', float(np.rad2deg(1.0)), 3))


# -- trajectories -----------------------------------------------------------------------------

@dataclass(frozen=True)
class Trajectories:
    """Laser poses ``(x [m], y [m], θ [rad])`` in the laser frame at the first sample's start.

    Each trajectory is a tuple of polyline segments, one per unbroken chain of samples:
    segment j is ``(K_j + 1, 3)``, the pose before its first sample and after each of its
    K_j samples. Segment j + 1 starts at the pose where segment j ends. ``segment_starts``
    holds the index of the first sample of each segment (``[0, ...]``).
    """

    laser: tuple[NDArray[np.float64], ...]
    before: tuple[NDArray[np.float64], ...]
    after: tuple[NDArray[np.float64], ...]
    segment_starts: NDArray[np.int64]

    @property
    def n_breaks(self) -> int:
        return int(self.segment_starts.size - 1)

    @staticmethod
    def end(segments: Sequence[NDArray[np.float64]]) -> NDArray[np.float64]:
        """The last pose of a trajectory, ``(3,)``."""
        return segments[-1][-1]


def chain_segment_starts(samples: MotionSamples, *,
                         tolerance_ns: int = CHAIN_TOLERANCE_NS) -> NDArray[np.int64]:
    """Indices of the samples that start a chain: 0 and every sample whose ``start_ns`` is
    not the previous sample's ``start_ns`` plus its duration (within ``tolerance_ns``).
    Samples without stamps (the reference format) are one chain."""
    n = len(samples)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    if samples.start_ns is None or n == 1:
        return np.zeros(1, dtype=np.int64)
    start = np.asarray(samples.start_ns, dtype=np.int64)
    expected = start[:-1] + np.round(samples.duration_s[:-1] * 1e9).astype(np.int64)
    broken = np.abs(start[1:] - expected) > tolerance_ns
    return np.concatenate([[0], np.flatnonzero(broken) + 1]).astype(np.int64)


def chain_poses(motions: ArrayLike) -> NDArray[np.float64]:
    """``(N + 1, 3)`` poses from composing ``(N, 3)`` motions in order from the identity:
    ``x_{k+1} = x_k ⊕ s_k``, vectorised (heading by cumulative sum, position by cumulative
    sum of the rotated translations); angles wrapped to [−π, π)."""
    s = np.asarray(motions, dtype=float).reshape(-1, 3)
    heading = np.concatenate([[0.0], np.cumsum(s[:, 2])])
    c, sn = np.cos(heading[:-1]), np.sin(heading[:-1])
    step = np.stack([c * s[:, 0] - sn * s[:, 1], sn * s[:, 0] + c * s[:, 1]], axis=-1)
    xy = np.concatenate([np.zeros((1, 2)), np.cumsum(step, axis=0)])
    return np.column_stack([xy, se2.wrap_angle(heading)])


def _split(poses: NDArray[np.float64], starts: NDArray[np.int64]
           ) -> tuple[NDArray[np.float64], ...]:
    ends = np.append(starts[1:], poses.shape[0] - 1)
    return tuple(poses[a:b + 1] for a, b in zip(starts, ends))


def trajectories(samples: MotionSamples, result: CalibrationResult, *,
                 nominal_wheel_radius_m: float, nominal_wheel_base_m: float,
                 initial_laser_pose: ArrayLike = (0.0, 0.0, 0.0),
                 bridge_outliers: bool = True) -> Trajectories:
    """The three trajectories of the picture: laser (scan matching), odometry before
    calibration (nominal radius for both wheels, nominal base, ``initial_laser_pose``
    (x [m], y [m], θ [rad])) and after (``result.estimate.params``).

    ``bridge_outliers``: over the samples outside ``result.inlier_mask`` (wheel slip, bad
    matches) both odometry trajectories take the scan-matching motion, so that a slipping
    wheel, which no calibration can fix, does not hide how well the calibration fits.
    """
    if len(samples) == 0:
        raise ValueError('no samples to draw')
    if result.inlier_mask.shape != (len(samples),):
        raise ValueError(f'{len(samples)} samples but the result is for {result.n_samples}')
    starts = chain_segment_starts(samples)
    nominal = np.array([nominal_wheel_radius_m, nominal_wheel_radius_m, nominal_wheel_base_m,
                        *np.asarray(initial_laser_pose, dtype=float).reshape(3)])

    def odometry(params: NDArray) -> tuple[NDArray[np.float64], ...]:
        motion = predict_laser_motion(params, samples)
        if bridge_outliers:
            motion[~result.inlier_mask] = samples.laser_motion[~result.inlier_mask]
        return _split(chain_poses(motion), starts)

    return Trajectories(laser=_split(chain_poses(samples.laser_motion), starts),
                        before=odometry(nominal), after=odometry(result.estimate.params),
                        segment_starts=starts)


# -- drawing helpers --------------------------------------------------------------------------

def nice_step(span: float, target_ticks: int) -> float:
    """A round step (1, 2 or 5 × 10^k) giving about ``target_ticks`` ticks over ``span``."""
    if not math.isfinite(span) or span <= 0.0:
        return 1.0
    raw = span / max(target_ticks, 1)
    mag = 10.0 ** math.floor(math.log10(raw))
    for m in (1.0, 2.0, 5.0, 10.0):
        if m * mag >= raw * 0.999:
            return m * mag
    return 10.0 * mag


def _fmt_tick(v: float, step: float) -> str:
    decimals = max(0, -int(math.floor(math.log10(step) + 1e-9))) if step < 1 else 0
    text = f'{v:.{decimals}f}'
    return '0' if float(text) == 0.0 else text


def _text(img: NDArray, text: str, org: tuple[float, float], *, scale: float = 0.5,
          color: tuple[int, int, int] = TEXT_COLOR, thickness: int = 1, font: int = FONT,
          align: str = 'left', valign: str = 'baseline') -> tuple[int, int]:
    """Draw ``text`` with its anchor at ``org``: align left/center/right, valign
    baseline/middle/top. Returns the text's (width, height)."""
    (w, h), _ = cv2.getTextSize(text, font, scale, thickness)
    x, y = org
    if align == 'right':
        x -= w
    elif align == 'center':
        x -= w / 2
    if valign == 'middle':
        y += h / 2
    elif valign == 'top':
        y += h
    cv2.putText(img, text, (int(round(x)), int(round(y))), font, scale, color, thickness, _AA)
    return w, h


def _text_width(text: str, scale: float = 0.5, thickness: int = 1, font: int = FONT) -> int:
    return cv2.getTextSize(text, font, scale, thickness)[0][0]


def _wrap(text: str, width_px: int, scale: float) -> list[str]:
    lines, line = [], ''
    for word in text.split():
        trial = f'{line} {word}'.strip()
        if line and _text_width(trial, scale) > width_px:
            lines.append(line)
            line = word
        else:
            line = trial
    return lines + ([line] if line else [])


def _polylines(img: NDArray, pts_px: NDArray, color: tuple[int, int, int], thickness: int,
               cuts: ArrayLike = ()) -> None:
    """Open antialiased polylines through ``pts_px`` (M, 2), split before the indices
    ``cuts``; sub-pixel placed, one OpenCV call for all."""
    fixed = np.round(pts_px * (1 << _SHIFT)).astype(np.int32).reshape(-1, 1, 2)
    lines = [p for p in np.split(fixed, np.asarray(cuts, dtype=np.int64)) if p.shape[0] >= 2]
    if lines:
        cv2.polylines(img, lines, False, color, thickness, _AA, _SHIFT)


def _circle(img: NDArray, centre: NDArray, radius: float, color: tuple[int, int, int],
            thickness: int) -> None:
    c = tuple(int(v) for v in np.round(np.asarray(centre) * (1 << _SHIFT)))
    cv2.circle(img, c, int(round(radius * (1 << _SHIFT))), color, thickness, _AA, _SHIFT)


@dataclass(frozen=True)
class _Box:
    x0: int
    y0: int
    x1: int
    y1: int

    @property
    def w(self) -> int:
        return self.x1 - self.x0

    @property
    def h(self) -> int:
        return self.y1 - self.y0


# -- the trajectory panel ---------------------------------------------------------------------

def _bounds(segments: Sequence[NDArray]) -> NDArray[np.float64]:
    xy = np.concatenate([s[:, :2] for s in segments])
    return np.array([xy.min(axis=0), xy.max(axis=0)])


def _draw_trajectory_panel(img: NDArray, box: _Box, traj: Trajectories, result: CalibrationResult,
                           *, nominal_wheel_radius_m: float, nominal_wheel_base_m: float,
                           bridged: bool) -> None:
    _text(img, 'Laser trajectory: scan matching vs. odometry', (box.x0, box.y0 - 14),
          scale=0.7, font=TITLE_FONT)
    cv2.rectangle(img, (box.x0, box.y0), (box.x1, box.y1), FRAME_COLOR, 1, _AA)

    core = np.concatenate([_bounds(traj.laser), _bounds(traj.after)])
    lo, hi = core.min(axis=0), core.max(axis=0)
    b_lo, b_hi = _bounds(traj.before)
    extent = max(float(np.max(hi - lo)), 1e-3)
    before_fits = float(np.max(np.maximum(b_hi, hi) - np.minimum(b_lo, lo))) \
        <= _BEFORE_MAX_EXTENT * extent
    if before_fits:
        lo, hi = np.minimum(lo, b_lo), np.maximum(hi, b_hi)
    # Room for the legend at the top and the scale bar at the bottom.
    pad_top, pad_bottom, pad_side = 150, 70, 40
    avail_w, avail_h = box.w - 2 * pad_side, box.h - pad_top - pad_bottom
    span = np.maximum(hi - lo, 1e-3)
    px_per_m = min(avail_w / span[0], avail_h / span[1])
    centre_m = 0.5 * (lo + hi)
    centre_px = np.array([box.x0 + pad_side + avail_w / 2, box.y0 + pad_top + avail_h / 2])

    def to_px(xy: NDArray) -> NDArray:
        out = np.empty((xy.shape[0], 2))
        out[:, 0] = centre_px[0] + (xy[:, 0] - centre_m[0]) * px_per_m
        out[:, 1] = centre_px[1] - (xy[:, 1] - centre_m[1]) * px_per_m
        return out

    # Grid at the scale bar's spacing.
    bar_m = nice_step(box.w / px_per_m, 5)
    if bar_m * px_per_m > 0.3 * box.w:
        bar_m = nice_step(box.w / px_per_m, 8)
    clip = img[box.y0 + 1:box.y1, box.x0 + 1:box.x1]
    origin = to_px(np.zeros((1, 2)))[0] - np.array([box.x0 + 1, box.y0 + 1])
    step_px = bar_m * px_per_m
    if step_px >= 8:
        for gx in np.arange(origin[0] % step_px, clip.shape[1], step_px):
            cv2.line(clip, (int(round(gx)), 0), (int(round(gx)), clip.shape[0]), GRID_COLOR, 1)
        for gy in np.arange(origin[1] % step_px, clip.shape[0], step_px):
            cv2.line(clip, (0, int(round(gy))), (clip.shape[1], int(round(gy))), GRID_COLOR, 1)

    # Lines, clipped to the panel: before underneath, the laser wide, 'after' narrow on top.
    panel = img[box.y0 + 1:box.y1, box.x0 + 1:box.x1]
    shift = np.array([box.x0 + 1, box.y0 + 1])
    for segments, color, width in ((traj.before, BEFORE_COLOR, 2), (traj.laser, LASER_COLOR, 6),
                                   (traj.after, AFTER_COLOR, 2)):
        cuts = np.cumsum([s.shape[0] for s in segments])[:-1]
        px = to_px(np.concatenate(segments)[:, :2]) - shift
        _polylines(panel, px, color, width, cuts)

    laser_all = np.concatenate([traj.laser[0][:1]] + [s[1:] for s in traj.laser])
    outliers = np.flatnonzero(~result.inlier_mask)
    if 0 < outliers.size <= _MAX_OUTLIER_MARKS:
        mid = 0.5 * (laser_all[outliers, :2] + laser_all[outliers + 1, :2])
        for p in to_px(mid) - shift:
            _circle(panel, p, 4.5, HIST_OUTLIER_COLOR, 2)
    if 0 < traj.n_breaks <= _MAX_BREAK_MARKS:
        for p in to_px(laser_all[traj.segment_starts[1:], :2]) - shift:
            cv2.drawMarker(panel, tuple(int(v) for v in np.round(p)), BREAK_COLOR,
                           cv2.MARKER_TILTED_CROSS, 12, 2, _AA)

    # Start and end points.
    start = to_px(np.zeros((1, 2)))[0] - shift
    _circle(panel, start, 7, TEXT_COLOR, 2)
    label_at = (start[0] + 11, start[1] - 11)
    _text(panel, 'start', label_at, scale=0.5, color=BACKGROUND, thickness=4)  # halo
    _text(panel, 'start', label_at, scale=0.5)
    for segments, color in ((traj.before, BEFORE_COLOR), (traj.laser, LASER_COLOR),
                            (traj.after, AFTER_COLOR)):
        _circle(panel, to_px(Trajectories.end(segments)[None, :2])[0] - shift, 6, color, -1)

    # Legend, top left, on a white box over the grid.
    end_laser = Trajectories.end(traj.laser)[:2]
    d_before = float(np.linalg.norm(Trajectories.end(traj.before)[:2] - end_laser))
    d_after = float(np.linalg.norm(Trajectories.end(traj.after)[:2] - end_laser))
    r_mm, b_mm = nominal_wheel_radius_m * 1e3, nominal_wheel_base_m * 1e3
    entries = [(LASER_COLOR, 6, 'laser, from scan matching'),
               (BEFORE_COLOR, 2, f'odometry before calibration (r {r_mm:.1f} mm, b {b_mm:.1f} mm):'
                                 f' ends {_fmt_distance(d_before)} from the laser'),
               (AFTER_COLOR, 2, f'odometry after calibration: ends {_fmt_distance(d_after)} '
                                'from the laser')]
    lx, ly = box.x0 + 14, box.y0 + 14
    legend_h = 26 * len(entries) + 34
    cv2.rectangle(img, (lx - 6, ly - 4), (box.x1 - 8, ly + legend_h), BACKGROUND, -1)
    for i, (color, width, label) in enumerate(entries):
        y = ly + 14 + 26 * i
        cv2.line(img, (lx, y), (lx + 40, y), color, width, _AA)
        _text(img, label, (lx + 52, y), scale=0.55, valign='middle')
    y = ly + 14 + 26 * len(entries)
    x = lx
    _circle(img, np.array([x + 20, y]), 4.5, HIST_OUTLIER_COLOR, 2)
    w, _ = _text(img, f'outlier interval ({outliers.size})', (x + 52, y), scale=0.5,
                 color=MUTED_TEXT_COLOR, valign='middle')
    x += 52 + w + 24
    cv2.drawMarker(img, (x + 6, y), BREAK_COLOR, cv2.MARKER_TILTED_CROSS, 12, 2, _AA)
    w, _ = _text(img, f'chain break ({traj.n_breaks})', (x + 20, y), scale=0.5,
                 color=MUTED_TEXT_COLOR, valign='middle')
    x += 20 + w + 24
    _circle(img, np.array([x + 6, y]), 6, MUTED_TEXT_COLOR, -1)
    w, _ = _text(img, 'end', (x + 18, y), scale=0.5, color=MUTED_TEXT_COLOR, valign='middle')
    if not before_fits:
        _text(img, '(before leaves the plot)', (x + 18 + w + 24, y), scale=0.5,
              color=BEFORE_COLOR, valign='middle')

    # Scale bar, bottom left.
    bar_px = bar_m * px_per_m
    sx, sy = box.x0 + 24, box.y1 - 28
    cv2.rectangle(img, (sx - 8, sy - 30), (int(sx + bar_px + 8), sy + 14), BACKGROUND, -1)
    cv2.line(img, (sx, sy), (int(round(sx + bar_px)), sy), TEXT_COLOR, 3)
    for tx in (sx, int(round(sx + bar_px))):
        cv2.line(img, (tx, sy - 7), (tx, sy + 7), TEXT_COLOR, 2)
    _text(img, _fmt_round(bar_m), (sx + bar_px / 2, sy - 12), scale=0.55, align='center')
    note = 'laser positions in the laser frame at the first sample; grid = scale bar'
    if bridged and outliers.size:
        note = 'odometry takes the scan-matching motion over outlier intervals; ' \
               'grid = scale bar'
    _text(img, note, (box.x1 - 12, box.y1 - 14), scale=0.42, color=MUTED_TEXT_COLOR,
          align='right')


def _fmt_round(d_m: float) -> str:
    """A round length (nice_step's) as '50 cm', '1 m', '2 mm'."""
    for unit, k in (('m', 1.0), ('cm', 1e-2), ('mm', 1e-3)):
        if d_m >= k * 0.999:
            return f'{d_m / k:g} {unit}'
    return f'{d_m * 1e3:g} mm'


def _fmt_distance(d_m: float) -> str:
    if d_m >= 1.0:
        return f'{d_m:.2f} m' if d_m < 100 else f'{d_m:.0f} m'
    if d_m >= 0.01:
        return f'{d_m * 100:.1f} cm' if d_m < 0.1 else f'{d_m * 100:.0f} cm'
    return f'{d_m * 1e3:.1f} mm'


# -- the residual histograms ------------------------------------------------------------------

def _draw_histogram(img: NDArray, box: _Box, values: NDArray, inlier: NDArray[np.bool_], *,
                    label: str, unit: str, noise_std: float, decimals: int = 2) -> None:
    """Stacked histogram of ``values`` (display units): inliers, then outliers on top."""
    inl = values[inlier]
    ref = np.abs(inl) if inl.size else np.abs(values)
    spread = float(np.quantile(ref, 0.99)) if ref.size else 0.0
    half = max(spread * 1.1, 4.5 * noise_std, 1e-9)
    tick = nice_step(2 * half, 6)
    half = math.ceil(half / tick - 1e-9) * tick
    n_bins = int(np.clip(round(2.0 * math.sqrt(max(values.size, 1))), 25, 81))
    edges = np.linspace(-half, half, n_bins + 1)
    clipped = np.clip(values, -half, half)
    beyond = int(np.sum(np.abs(values) > half))
    c_in, _ = np.histogram(clipped[inlier], edges)
    c_out, _ = np.histogram(clipped[~inlier], edges)
    top = max(int((c_in + c_out).max()), 1)
    y_tick = nice_step(top, 4)
    y_max = math.ceil(top * 1.08 / y_tick) * y_tick

    def xp(v: NDArray | float) -> NDArray:
        return box.x0 + (np.asarray(v) + half) / (2 * half) * box.w

    def yp(c: NDArray | float) -> NDArray:
        return box.y1 - np.asarray(c) / y_max * box.h

    for k in np.arange(0, y_max + 0.5 * y_tick, y_tick):
        y = int(round(yp(k)))
        if k > 0:
            cv2.line(img, (box.x0, y), (box.x1, y), GRID_COLOR, 1)
        _text(img, _fmt_tick(k, y_tick), (box.x0 - 6, y), scale=0.4, color=MUTED_TEXT_COLOR,
              align='right', valign='middle')
    for i in range(n_bins):
        xa, xb = int(round(xp(edges[i]))) + 1, int(round(xp(edges[i + 1])))
        ya, yb = int(round(yp(c_in[i]))), int(round(yp(c_in[i] + c_out[i])))
        if c_in[i]:
            cv2.rectangle(img, (xa, ya), (xb, box.y1), HIST_INLIER_COLOR, -1)
        if c_out[i]:
            cv2.rectangle(img, (xa, yb), (xb, ya), HIST_OUTLIER_COLOR, -1)
    if noise_std > 0 and inl.size:
        xs = np.linspace(-half, half, 200)
        bin_w = edges[1] - edges[0]
        pdf = inl.size * bin_w * np.exp(-0.5 * (xs / noise_std) ** 2) / (
            math.sqrt(2 * math.pi) * noise_std)
        pts = np.column_stack([xp(xs), np.maximum(yp(pdf), box.y0)])
        _polylines(img, pts, NOISE_CURVE_COLOR, 1)
    # Axes and x ticks.
    cv2.line(img, (box.x0, box.y1), (box.x1, box.y1), AXIS_COLOR, 1)
    cv2.line(img, (box.x0, box.y0), (box.x0, box.y1), AXIS_COLOR, 1)
    for v in np.arange(-half, half + 0.5 * tick, tick):
        x = int(round(xp(v)))
        cv2.line(img, (x, box.y1), (x, box.y1 + 4), AXIS_COLOR, 1)
        _text(img, _fmt_tick(v, tick), (x, box.y1 + 8), scale=0.4, color=MUTED_TEXT_COLOR,
              align='center', valign='top')
    _text(img, f'residual {label} [{unit}]', (box.x0, box.y0 - 8), scale=0.55, thickness=1)
    n_out = int((~inlier).sum())
    note = f'{inl.size} inliers, {n_out} outliers; noise sigma {noise_std:.{decimals}f} {unit}'
    _text(img, note, (box.x1, box.y0 - 8), scale=0.42, color=MUTED_TEXT_COLOR, align='right')
    if beyond:
        _text(img, f'{beyond} beyond +/-{_fmt_tick(half, tick)}, in the edge bins',
              (box.x1 - 4, box.y0 + 14), scale=0.4, color=HIST_OUTLIER_COLOR, align='right')


def _draw_histogram_legend(img: NDArray, x: int, y: int) -> None:
    for color, label, kind in ((HIST_INLIER_COLOR, 'inliers', 'bar'),
                               (HIST_OUTLIER_COLOR, 'outliers (not in the inlier set)', 'bar'),
                               (NOISE_CURVE_COLOR, 'Gaussian of the estimated noise', 'line')):
        if kind == 'bar':
            cv2.rectangle(img, (x, y - 6), (x + 18, y + 6), color, -1)
        else:
            cv2.line(img, (x, y), (x + 18, y), color, 1, _AA)
        w, _ = _text(img, label, (x + 26, y), scale=0.45, valign='middle')
        x += 26 + w + 22


# -- the parameter table ----------------------------------------------------------------------

def _draw_table(img: NDArray, box: _Box, result: CalibrationResult, initial: NDArray,
                truth: NDArray | None) -> None:
    est = result.estimate
    method = 'maximum likelihood' if result.refined else 'closed form'
    _text(img, f'Estimates ({method}) with 1 sigma (Cramer-Rao)', (box.x0, box.y0),
          scale=0.65, font=TITLE_FONT, valign='top')
    heads = ['before', 'estimate', '1 sigma']
    if truth is not None:
        heads += ['true', 'error', 'err/sig']
    label_w = max(_text_width(DISPLAY[n][0], 0.5) for n in PARAM_NAMES) + 8
    unit_w = 34
    col_w = min((box.w - label_w - unit_w) / len(heads), 92.0)
    y = box.y0 + 48
    row_h = 25
    _text(img, 'parameter', (box.x0, y), scale=0.45, color=MUTED_TEXT_COLOR)
    for j, h in enumerate(heads):
        _text(img, h, (box.x0 + label_w + col_w * (j + 1) - 6, y), scale=0.45,
              color=MUTED_TEXT_COLOR, align='right')
    table_x1 = int(box.x0 + label_w + col_w * len(heads) + unit_w + 4)
    cv2.line(img, (box.x0, y + 8), (table_x1, y + 8), FRAME_COLOR, 1)
    for i, name in enumerate(PARAM_NAMES):
        label, unit, k = DISPLAY[name]
        y += row_h
        if i % 2 == 1:
            cv2.rectangle(img, (box.x0, y - 17), (table_x1, y + 7), ROW_SHADE_COLOR, -1)
        cells = [f'{initial[i] * k:.3f}', f'{est.params[i] * k:.3f}', f'{est.std[i] * k:.3f}']
        if truth is not None:
            err = est.params[i] - truth[i]
            cells += [f'{truth[i] * k:.3f}', f'{err * k:+.3f}',
                      f'{err / est.std[i]:+.2f}' if est.std[i] > 0 else '-']
        _text(img, label, (box.x0, y), scale=0.5)
        for j, cell in enumerate(cells):
            _text(img, cell, (box.x0 + label_w + col_w * (j + 1) - 6, y), scale=0.48,
                  color=AFTER_COLOR if heads[j] == 'estimate' else TEXT_COLOR, align='right')
        _text(img, unit, (box.x0 + label_w + col_w * len(heads) + 4, y), scale=0.45,
              color=MUTED_TEXT_COLOR)
    n = result.noise
    kind = 'estimated' if n.estimated else 'given'
    ok = result.observability.sufficient
    paragraphs = [
        (f'samples: {result.n_samples} ({result.n_inliers} inliers, '
         f'{result.n_samples - result.n_inliers} outliers)', TEXT_COLOR),
        (f'scan-matching noise ({kind}) sigma: x {n.std[0] * 1e3:.2f} mm, '
         f'y {n.std[1] * 1e3:.2f} mm, theta {np.rad2deg(n.std[2]):.3f} deg; '
         f'chi2/dof {n.chi2_per_dof:.2f}', TEXT_COLOR),
        (f'observability: {result.observability.summary()}',
         TEXT_COLOR if ok else HIST_OUTLIER_COLOR)]
    y += 14
    for text, color in paragraphs:
        for line in _wrap(text, box.w, 0.45):
            y += 22
            if y > box.y1:
                return
            _text(img, line, (box.x0, y), scale=0.45, color=color)


# -- the picture ------------------------------------------------------------------------------

def _truth_array(truth: Mapping[str, float] | Sequence[float] | None) -> NDArray | None:
    if truth is None:
        return None
    if isinstance(truth, Mapping):
        missing = [n for n in PARAM_NAMES if n not in truth]
        if missing:
            raise ValueError(f'truth lacks {", ".join(missing)}')
        return np.array([float(truth[n]) for n in PARAM_NAMES])
    values = np.asarray(truth, dtype=float).reshape(-1)
    if values.size != len(PARAM_NAMES):
        raise ValueError(f'truth needs {len(PARAM_NAMES)} values, got {values.size}')
    return values


def render_report(samples: MotionSamples, result: CalibrationResult, *,
                  nominal_wheel_radius_m: float, nominal_wheel_base_m: float,
                  initial_laser_pose: ArrayLike = (0.0, 0.0, 0.0),
                  truth: Mapping[str, float] | Sequence[float] | None = None,
                  title: str = '', bridge_outliers: bool = True) -> NDArray[np.uint8]:
    """The report picture, ``(H, W, 3)`` uint8 BGR with ``(W, H) = IMAGE_SIZE``.

    ``result`` is :func:`estimator.calibrate` on ``samples``; the 'before' odometry uses
    ``nominal_wheel_radius_m`` for both wheels, ``nominal_wheel_base_m`` and
    ``initial_laser_pose`` (x [m], y [m], θ [rad]). ``truth`` (a mapping of the six
    PARAM_NAMES, SI units, or six values in that order) adds true values and errors.
    ``bridge_outliers``: see :func:`trajectories`.
    """
    if len(samples) != result.n_samples:
        raise ValueError(f'{len(samples)} samples but the result is for {result.n_samples}')
    initial = np.array([nominal_wheel_radius_m, nominal_wheel_radius_m, nominal_wheel_base_m,
                        *np.asarray(initial_laser_pose, dtype=float).reshape(3)])
    truth_values = _truth_array(truth)
    traj = trajectories(samples, result, nominal_wheel_radius_m=nominal_wheel_radius_m,
                        nominal_wheel_base_m=nominal_wheel_base_m,
                        initial_laser_pose=initial[3:], bridge_outliers=bridge_outliers)
    width, height = IMAGE_SIZE
    img = np.full((height, width, 3), BACKGROUND, dtype=np.uint8)

    _text(img, title or 'Odometry and laser calibration', (30, 42), scale=0.95, thickness=1,
          font=TITLE_FONT)
    summary = (f'{result.n_samples} samples, {traj.n_breaks + 1} chain segment'
               f'{"s" if traj.n_breaks else ""}')
    _text(img, summary, (width - 30, 42), scale=0.55, color=MUTED_TEXT_COLOR, align='right')
    cv2.line(img, (30, 58), (width - 30, 58), FRAME_COLOR, 1)

    _draw_trajectory_panel(img, _Box(*TRAJECTORY_PANEL), traj, result,
                           nominal_wheel_radius_m=nominal_wheel_radius_m,
                           nominal_wheel_base_m=nominal_wheel_base_m,
                           bridged=bridge_outliers)

    e = residuals(result.estimate.params, samples)
    _text(img, 'Residuals at the estimate: scan matching - odometry',
          (_RIGHT_X, 86), scale=0.65, font=TITLE_FONT)
    _draw_histogram_legend(img, _RIGHT_X, 112)
    for i, (label, unit, k, decimals) in enumerate(_RESIDUALS):
        _draw_histogram(img, _Box(*HISTOGRAM_PANELS[i]), e[:, i] * k, result.inlier_mask,
                        label=label, unit=unit, noise_std=float(result.noise.std[i]) * k,
                        decimals=decimals)
    _draw_table(img, _Box(*TABLE_PANEL), result, initial, truth_values)
    return img


def write_report(path: str | os.PathLike[str], image: NDArray[np.uint8]) -> Path:
    """Encode ``image`` (by the file's extension, PNG when it has none) and write it
    atomically: a temporary file in the same directory, then a rename. Raises
    OutputPathError."""
    p = Path(path).expanduser()
    ext = p.suffix.lower() or '.png'
    try:
        ok, buf = cv2.imencode(ext, np.ascontiguousarray(image))
    except cv2.error as exc:
        raise OutputPathError(f'cannot encode the picture as {ext} for {p}: '
                              'use a .png file name') from exc
    if not ok:
        raise OutputPathError(f'cannot encode the picture as {ext} for {p}')
    return write_bytes_atomic(p, buf.tobytes())

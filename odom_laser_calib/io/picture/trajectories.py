"""The trajectory panel: the laser's path from scan matching beside the odometry's before
and after calibration (Censi et al. 2013, eq. 2: ``⊖ℓ ⊕ r ⊕ ℓ``), in chain segments."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from odom_laser_calib.core import se2
from odom_laser_calib.core.estimator import CalibrationResult
from odom_laser_calib.core.likelihood import predict_laser_motion
from odom_laser_calib.core.samples import CHAIN_TOLERANCE_NS, MotionSamples
from odom_laser_calib.io.picture.draw import (
    Box,
    circle,
    fmt_distance,
    fmt_round,
    nice_step,
    polylines,
    put_text,
    text_height,
    text_width,
)
from odom_laser_calib.io.picture.style import (
    AA,
    AFTER_COLOR,
    BACKGROUND,
    BEFORE_COLOR,
    BREAK_COLOR,
    FRAME_COLOR,
    GRID_COLOR,
    HIST_OUTLIER_COLOR,
    LASER_COLOR,
    MUTED_TEXT_COLOR,
    TEXT_COLOR,
    TEXT_MARGIN,
    TITLE_FONT,
)

#: The 'before' trajectory is clipped (not fitted) when it spans more than this times the
#: laser's extent, so that a diverging nominal odometry does not shrink the rest to a dot.
_BEFORE_MAX_EXTENT = 2.5
#: Break and outlier marks are drawn only up to these counts (beyond, only the legend counts).
_MAX_BREAK_MARKS = 60
_MAX_OUTLIER_MARKS = 400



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
    """Indices of the samples that start a chain: 0 and every sample that does not continue
    the one before it (:meth:`MotionSamples.continues_previous`). Samples without stamps (the
    reference format) are one chain."""
    n = len(samples)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    if samples.start_ns is None or n == 1:
        return np.zeros(1, dtype=np.int64)
    broken = ~samples.continues_previous(tolerance_ns)
    broken[0] = True
    return np.flatnonzero(broken).astype(np.int64)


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


def _bounds(segments: Sequence[NDArray]) -> NDArray[np.float64]:
    xy = np.concatenate([s[:, :2] for s in segments])
    return np.array([xy.min(axis=0), xy.max(axis=0)])


def draw_trajectory_panel(img: NDArray, box: Box, traj: Trajectories, result: CalibrationResult,
                           *, nominal_wheel_radius_m: float, nominal_wheel_base_m: float,
                           bridged: bool) -> None:
    put_text(img, 'Laser trajectory: scan matching vs. odometry', (box.x0, box.y0 - 14),
             scale=0.7, font=TITLE_FONT, max_width=box.w)
    cv2.rectangle(img, (box.x0, box.y0), (box.x1, box.y1), FRAME_COLOR, 1, AA)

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
        polylines(panel, px, color, width, cuts)

    laser_all = np.concatenate([traj.laser[0][:1]] + [s[1:] for s in traj.laser])
    outliers = np.flatnonzero(~result.inlier_mask)
    if 0 < outliers.size <= _MAX_OUTLIER_MARKS:
        mid = 0.5 * (laser_all[outliers, :2] + laser_all[outliers + 1, :2])
        for p in to_px(mid) - shift:
            circle(panel, p, 4.5, HIST_OUTLIER_COLOR, 2)
    if 0 < traj.n_breaks <= _MAX_BREAK_MARKS:
        for p in to_px(laser_all[traj.segment_starts[1:], :2]) - shift:
            cv2.drawMarker(panel, tuple(int(v) for v in np.round(p)), BREAK_COLOR,
                           cv2.MARKER_TILTED_CROSS, 12, 2, AA)

    # Start and end points.
    start = to_px(np.zeros((1, 2)))[0] - shift
    circle(panel, start, 7, TEXT_COLOR, 2)
    label_w = text_width('start', 0.5)
    label_h, _ = text_height(0.5)
    # Beside the start point, on the side where the panel has room for it.
    label_at = (start[0] + 11 if start[0] + 11 + label_w + TEXT_MARGIN <= panel.shape[1]
                else start[0] - 11 - label_w,
                start[1] - 11 if start[1] - 11 - label_h - TEXT_MARGIN >= 0
                else start[1] + 11 + label_h)
    put_text(panel, 'start', label_at, scale=0.5, color=BACKGROUND, thickness=4)  # halo
    put_text(panel, 'start', label_at, scale=0.5)
    for segments, color in ((traj.before, BEFORE_COLOR), (traj.laser, LASER_COLOR),
                            (traj.after, AFTER_COLOR)):
        circle(panel, to_px(Trajectories.end(segments)[None, :2])[0] - shift, 6, color, -1)

    # Legend, top left, on a white box over the grid.
    end_laser = Trajectories.end(traj.laser)[:2]
    d_before = float(np.linalg.norm(Trajectories.end(traj.before)[:2] - end_laser))
    d_after = float(np.linalg.norm(Trajectories.end(traj.after)[:2] - end_laser))
    r_mm, b_mm = nominal_wheel_radius_m * 1e3, nominal_wheel_base_m * 1e3
    entries = [(LASER_COLOR, 6, 'laser, from scan matching'),
               (BEFORE_COLOR, 2, f'odometry before calibration (r {r_mm:.1f} mm, b {b_mm:.1f} mm):'
                                 f' ends {fmt_distance(d_before)} from the laser'),
               (AFTER_COLOR, 2, f'odometry after calibration: ends {fmt_distance(d_after)} '
                                'from the laser')]
    lx, ly = box.x0 + 14, box.y0 + 14
    legend_h = 26 * len(entries) + 34
    cv2.rectangle(img, (lx - 6, ly - 4), (box.x1 - 8, ly + legend_h), BACKGROUND, -1)
    for i, (color, width, label) in enumerate(entries):
        y = ly + 14 + 26 * i
        cv2.line(img, (lx, y), (lx + 40, y), color, width, AA)
        put_text(img, label, (lx + 52, y), scale=0.55, valign='middle',
                 max_width=box.x1 - 8 - TEXT_MARGIN - (lx + 52))
    y = ly + 14 + 26 * len(entries)
    x = lx
    circle(img, np.array([x + 20, y]), 4.5, HIST_OUTLIER_COLOR, 2)
    w, _ = put_text(img, f'outlier interval ({outliers.size})', (x + 52, y), scale=0.5,
                 color=MUTED_TEXT_COLOR, valign='middle')
    x += 52 + w + 24
    cv2.drawMarker(img, (x + 6, y), BREAK_COLOR, cv2.MARKER_TILTED_CROSS, 12, 2, AA)
    w, _ = put_text(img, f'chain break ({traj.n_breaks})', (x + 20, y), scale=0.5,
                 color=MUTED_TEXT_COLOR, valign='middle')
    x += 20 + w + 24
    circle(img, np.array([x + 6, y]), 6, MUTED_TEXT_COLOR, -1)
    w, _ = put_text(img, 'end', (x + 18, y), scale=0.5, color=MUTED_TEXT_COLOR, valign='middle')
    if not before_fits:
        put_text(img, '(before leaves the plot)', (x + 18 + w + 24, y), scale=0.5,
                 color=BEFORE_COLOR, valign='middle',
                 max_width=box.x1 - 8 - TEXT_MARGIN - (x + 18 + w + 24))

    # Scale bar, bottom left.
    bar_px = bar_m * px_per_m
    sx, sy = box.x0 + 24, box.y1 - 28
    cv2.rectangle(img, (sx - 8, sy - 30), (int(sx + bar_px + 8), sy + 14), BACKGROUND, -1)
    cv2.line(img, (sx, sy), (int(round(sx + bar_px)), sy), TEXT_COLOR, 3)
    for tx in (sx, int(round(sx + bar_px))):
        cv2.line(img, (tx, sy - 7), (tx, sy + 7), TEXT_COLOR, 2)
    put_text(img, fmt_round(bar_m), (sx + bar_px / 2, sy - 12), scale=0.55, align='center')
    note = 'laser positions in the laser frame at the first sample; grid = scale bar'
    if bridged and outliers.size:
        note = 'odometry takes the scan-matching motion over outlier intervals; ' \
               'grid = scale bar'
    put_text(img, note, (box.x1 - 12, box.y1 - 14), scale=0.42, color=MUTED_TEXT_COLOR,
             align='right', max_width=box.x1 - 12 - (sx + bar_px + 16))

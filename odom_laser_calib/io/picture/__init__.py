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

The drift picture of the ``monitor`` verb is :func:`render_drift` (:mod:`.drift`); both are
written by :func:`write_report`.

Only numpy and cv2: this module never imports rclpy.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Mapping, Sequence

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from odom_laser_calib.core.estimator import CalibrationResult
from odom_laser_calib.core.likelihood import PARAM_NAMES, residuals
from odom_laser_calib.core.samples import (  # noqa: F401
    CHAIN_TOLERANCE_NS,
    MotionSamples,
)
from odom_laser_calib.io.atomic import OutputPathError, expand_path, write_bytes_atomic
from odom_laser_calib.io.picture.draw import Box, put_text
from odom_laser_calib.io.picture.drift import DRIFT_IMAGE_SIZE, drift_series, render_drift
from odom_laser_calib.io.picture.histograms import (
    RESIDUALS,
    draw_histogram,
    draw_histogram_legend,
)
from odom_laser_calib.io.picture.style import *  # noqa: F401,F403 - the layout and colours, for tests
from odom_laser_calib.io.picture.style import (
    BACKGROUND,
    FRAME_COLOR,
    HISTOGRAM_PANELS,
    IMAGE_SIZE,
    MUTED_TEXT_COLOR,
    RIGHT_X,
    TABLE_PANEL,
    TITLE_FONT,
    TRAJECTORY_PANEL,
)
from odom_laser_calib.io.picture.table import draw_table
from odom_laser_calib.io.picture.trajectories import (
    Trajectories,
    chain_poses,
    chain_segment_starts,
    draw_trajectory_panel,
    trajectories,
)
from odom_laser_calib.io.png_text import png_with_text

__all__ = ['DRIFT_IMAGE_SIZE', 'IMAGE_SIZE', 'Trajectories', 'chain_poses',
           'chain_segment_starts', 'drift_series', 'render_drift', 'render_report',
           'trajectories', 'write_report']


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

    summary = (f'{result.n_samples} samples, {traj.n_breaks + 1} chain segment'
               f'{"s" if traj.n_breaks else ""}')
    summary_w, _ = put_text(img, summary, (width - 30, 42), scale=0.55, color=MUTED_TEXT_COLOR,
                            align='right')
    put_text(img, title or 'Odometry and laser calibration', (30, 42), scale=0.95, thickness=1,
             font=TITLE_FONT, max_width=width - 60 - summary_w - 30)
    cv2.line(img, (30, 58), (width - 30, 58), FRAME_COLOR, 1)

    draw_trajectory_panel(img, Box(*TRAJECTORY_PANEL), traj, result,
                           nominal_wheel_radius_m=nominal_wheel_radius_m,
                           nominal_wheel_base_m=nominal_wheel_base_m,
                           bridged=bridge_outliers)

    e = residuals(result.estimate.params, samples)
    put_text(img, 'Residuals at the estimate: scan matching − odometry',
             (RIGHT_X, 86), scale=0.65, font=TITLE_FONT, max_width=width - 30 - RIGHT_X)
    draw_histogram_legend(img, RIGHT_X, 112)
    for i, (label, unit, k, decimals) in enumerate(RESIDUALS):
        draw_histogram(img, Box(*HISTOGRAM_PANELS[i]), e[:, i] * k, result.inlier_mask,
                        label=label, unit=unit, noise_std=float(result.noise.std[i]) * k,
                        decimals=decimals)
    draw_table(img, Box(*TABLE_PANEL), result, initial, truth_values)
    return img


def write_report(path: str | os.PathLike[str], image: NDArray[np.uint8], *,
                 text: Mapping[str, str] | None = None) -> Path:
    """Encode ``image`` (by the file's extension, PNG when it has none) and write it
    atomically: a temporary file in the same directory, then a rename. ``text``: ``tEXt``
    chunks (keyword: text) for a PNG, such as the save id. Raises OutputPathError."""
    p = expand_path(path)
    ext = p.suffix.lower() or '.png'
    try:
        ok, buf = cv2.imencode(ext, np.ascontiguousarray(image))
    except cv2.error as exc:
        raise OutputPathError(f'cannot encode the picture as {ext} for {p}: '
                              'use a .png file name') from exc
    if not ok:
        raise OutputPathError(f'cannot encode the picture as {ext} for {p}')
    data = buf.tobytes()
    if ext == '.png':
        for keyword, value in (text or {}).items():
            data = png_with_text(data, keyword, value)
    return write_bytes_atomic(p, data)

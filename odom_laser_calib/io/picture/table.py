"""The parameter table: the six estimates with 1σ (and the truth and errors when known), the
samples, the scan-matching noise and the observability advice."""
from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from odom_laser_calib.core.estimator import CalibrationResult
from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.io.picture.draw import Box, put_text, text_width, wrap
from odom_laser_calib.io.picture.style import (
    AFTER_COLOR,
    FRAME_COLOR,
    HIST_OUTLIER_COLOR,
    MUTED_TEXT_COLOR,
    ROW_SHADE_COLOR,
    TEXT_COLOR,
    TITLE_FONT,
)
from odom_laser_calib.io.report import DISPLAY, time_offset_line


def draw_table(img: NDArray, box: Box, result: CalibrationResult, initial: NDArray,
                truth: NDArray | None) -> None:
    est = result.estimate
    method = 'maximum likelihood' if result.refined else 'closed form'
    put_text(img, f'Estimates ({method}) with 1 sigma (Cramer-Rao)', (box.x0, box.y0),
          scale=0.65, font=TITLE_FONT, valign='top')
    heads = ['before', 'estimate', '1 sigma']
    if truth is not None:
        heads += ['true', 'error', 'err/sig']
    label_w = max(text_width(DISPLAY[n][0], 0.5) for n in PARAM_NAMES) + 8
    unit_w = 34
    col_w = min((box.w - label_w - unit_w) / len(heads), 92.0)
    y = box.y0 + 48
    row_h = 25
    put_text(img, 'parameter', (box.x0, y), scale=0.45, color=MUTED_TEXT_COLOR)
    for j, h in enumerate(heads):
        put_text(img, h, (box.x0 + label_w + col_w * (j + 1) - 6, y), scale=0.45,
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
        put_text(img, label, (box.x0, y), scale=0.5)
        for j, cell in enumerate(cells):
            put_text(img, cell, (box.x0 + label_w + col_w * (j + 1) - 6, y), scale=0.48,
                  color=AFTER_COLOR if heads[j] == 'estimate' else TEXT_COLOR, align='right')
        put_text(img, unit, (box.x0 + label_w + col_w * len(heads) + 4, y), scale=0.45,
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
        (time_offset_line(result), TEXT_COLOR),
        (f'observability: {result.observability.summary()}',
         TEXT_COLOR if ok else HIST_OUTLIER_COLOR)]
    y += 14
    for text, color in paragraphs:
        for line in wrap(text, box.w, 0.45):
            y += 22
            if y > box.y1:
                return
            put_text(img, line, (box.x0, y), scale=0.45, color=color)

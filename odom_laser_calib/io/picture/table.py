"""The parameter table: the six estimates with 1σ (and the truth and errors when known), the
samples, the scan-matching noise, the time offset and the observability advice. The lines
below the table are wrapped to the panel's width and set at the largest font scale of
:data:`PARAGRAPH_SCALES` at which all of them fit its height (:func:`layout_paragraphs`)."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import cv2
import numpy as np
from numpy.typing import NDArray

from odom_laser_calib.core.estimator import CalibrationResult
from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.io.picture.draw import ELLIPSIS, Box, fit_text, put_text, text_height, \
    text_width, wrap
from odom_laser_calib.io.picture.style import (
    AFTER_COLOR,
    FRAME_COLOR,
    HIST_OUTLIER_COLOR,
    MUTED_TEXT_COLOR,
    PARAGRAPH_LINE_UNITS,
    PARAGRAPH_SCALES,
    ROW_SHADE_COLOR,
    TEXT_COLOR,
    TITLE_FONT,
)
from odom_laser_calib.io.report import DISPLAY, format_lasers, time_offset_line

#: Rows of the table [px]: the column heads' baseline below the panel's top, the row pitch.
_HEAD_Y, _ROW_H = 44, 23
#: Gap [px] between the table's last row and the first line below it.
_GAP = 8

Color = tuple[int, int, int]


@dataclass(frozen=True)
class ParagraphLayout:
    """The lines below the table: ``lines`` (text, colour) at font ``scale``, ``pitch_px``
    apart, the first baseline ``first_px`` below the top of the room; ``complete``: all of the
    text is there (False only when even the smallest scale could not hold it, and the last
    line ends with '…')."""

    scale: float
    pitch_px: float
    first_px: float
    lines: tuple[tuple[str, Color], ...]
    complete: bool


def layout_paragraphs(paragraphs: Sequence[tuple[str, Color]], width_px: float,
                      height_px: float) -> ParagraphLayout:
    """Wrap ``paragraphs`` to ``width_px`` at each of :data:`PARAGRAPH_SCALES` in turn and
    keep the first scale at which all lines (descenders included) fit ``height_px``; at the
    smallest, the lines that fit, the last ended with '…'."""
    for scale in PARAGRAPH_SCALES:
        above, below = text_height(scale)
        pitch = PARAGRAPH_LINE_UNITS * scale
        lines = [(line, color) for text, color in paragraphs for line in wrap(text, width_px,
                                                                              scale)]
        if above + (len(lines) - 1) * pitch + below <= height_px:
            return ParagraphLayout(scale, pitch, above, tuple(lines), True)
    n = max(int(math.floor((height_px - above - below) / pitch)) + 1, 1)
    kept = lines[:n]
    text, color = kept[-1]
    if text_width(text + ELLIPSIS, scale) > width_px:
        text, _ = fit_text(text + ' ' + ELLIPSIS, width_px, scale, min_scale=scale)
    else:
        text += ELLIPSIS
    return ParagraphLayout(scale, pitch, above, tuple(kept[:-1]) + ((text, color),), False)


def paragraphs(result: CalibrationResult) -> list[tuple[str, Color]]:
    """The lines below the table, each with its colour: samples, noise, time offset,
    observability (red when the data is not sufficient)."""
    n = result.noise
    kind = 'estimated' if n.estimated else 'given'
    ok = result.observability.sufficient
    return [
        (f'samples: {result.n_samples} ({result.n_inliers} inliers, '
         f'{result.n_samples - result.n_inliers} outliers)', TEXT_COLOR),
        (f'scan-matching noise ({kind}) σ: x {n.std[0] * 1e3:.2f} mm, '
         f'y {n.std[1] * 1e3:.2f} mm, θ {np.rad2deg(n.std[2]):.3f} deg; '
         f'χ²/dof {n.chi2_per_dof:.2f}', TEXT_COLOR),
        (time_offset_line(result), TEXT_COLOR),
        (f'observability: {result.observability.summary()}',
         TEXT_COLOR if ok else HIST_OUTLIER_COLOR),
        *(() if result.joint is None else
          ((line.strip(), HIST_OUTLIER_COLOR if 'left out' in line or 'DISAGREES' in line
            else TEXT_COLOR) for line in format_lasers(result.joint, compact=True)))]


def draw_table(img: NDArray, box: Box, result: CalibrationResult, initial: NDArray,
               truth: NDArray | None) -> None:
    est = result.estimate
    method = 'maximum likelihood' if result.refined else 'closed form'
    put_text(img, f'Estimates ({method}) with 1σ (Cramér–Rao)', (box.x0, box.y0),
             scale=0.65, font=TITLE_FONT, valign='top', max_width=box.w)
    heads = ['before', 'estimate', '1σ']
    if truth is not None:
        heads += ['true', 'error', 'err/σ']
    label_w = max(text_width(DISPLAY[n][0], 0.5) for n in PARAM_NAMES) + 8
    unit_w = 34
    col_w = min((box.w - label_w - unit_w) / len(heads), 92.0)
    y = box.y0 + _HEAD_Y
    put_text(img, 'parameter', (box.x0, y), scale=0.45, color=MUTED_TEXT_COLOR)
    for j, h in enumerate(heads):
        put_text(img, h, (box.x0 + label_w + col_w * (j + 1) - 6, y), scale=0.45,
                 color=MUTED_TEXT_COLOR, align='right')
    table_x1 = int(box.x0 + label_w + col_w * len(heads) + unit_w + 4)
    cv2.line(img, (box.x0, y + 8), (table_x1, y + 8), FRAME_COLOR, 1)
    for i, name in enumerate(PARAM_NAMES):
        label, unit, k = DISPLAY[name]
        y += _ROW_H
        if i % 2 == 1:
            cv2.rectangle(img, (box.x0, y - 16), (table_x1, y + 6), ROW_SHADE_COLOR, -1)
        cells = [f'{initial[i] * k:.3f}', f'{est.params[i] * k:.3f}', f'{est.std[i] * k:.3f}']
        if truth is not None:
            err = est.params[i] - truth[i]
            cells += [f'{truth[i] * k:.3f}', f'{err * k:+.3f}',
                      f'{err / est.std[i]:+.2f}' if est.std[i] > 0 else '-']
        put_text(img, label, (box.x0, y), scale=0.5)
        for j, cell in enumerate(cells):
            put_text(img, cell, (box.x0 + label_w + col_w * (j + 1) - 6, y), scale=0.48,
                     color=AFTER_COLOR if heads[j] == 'estimate' else TEXT_COLOR, align='right',
                     max_width=col_w - 6)
        put_text(img, unit, (box.x0 + label_w + col_w * len(heads) + 4, y), scale=0.45,
                 color=MUTED_TEXT_COLOR)
    top = y + text_height(0.5)[1] + _GAP
    layout = layout_paragraphs(paragraphs(result), box.w, box.y1 - top)
    for i, (line, color) in enumerate(layout.lines):
        put_text(img, line, (box.x0, top + layout.first_px + i * layout.pitch_px),
                 scale=layout.scale, color=color)

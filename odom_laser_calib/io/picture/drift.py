"""The drift picture of ``odom-laser-calib monitor --picture``, drawn with OpenCV (no matplotlib).

One image, :data:`DRIFT_IMAGE_SIZE` pixels, white background, one panel per parameter (the
wheels left, the laser right): the drift from the reference against driving time (minutes
since the first sample) in display units (% of the reference for the radii and the base, cm
for the laser position, degrees for the yaw), with its ±1σ band shaded, the design size of the
parameter's test as dashed lines at ±, and at an alarm a vertical line where the change began
("since") and one where it was found. Blocks where the driving does not determine the
parameter are left out; a panel whose parameter was never determined says so. The title names
the reference and when it was made.

Only numpy and cv2: this module never imports rclpy.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import cv2
import numpy as np
from numpy.typing import NDArray

from odom_laser_calib.core.drift import DriftState, Reference
from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.io.picture.draw import Box, fmt_tick, nice_step, polylines, put_text
from odom_laser_calib.io.report import DRIFT_DISPLAY, RELATIVE_DRIFT, drift_factor
from odom_laser_calib.io.picture.style import (
    AXIS_COLOR,
    BACKGROUND,
    FRAME_COLOR,
    GRID_COLOR,
    MUTED_TEXT_COLOR,
    TITLE_FONT,
)

#: (width, height) of the drift picture [px].
DRIFT_IMAGE_SIZE = (1600, 1000)
#: Plot areas (x0, y0, x1, y1) [px] of the six panels, in PARAM_NAMES order: the wheel
#: parameters in the left column, the laser's in the right one.
DRIFT_PANELS: tuple[tuple[int, int, int, int], ...] = tuple(
    (100 + 800 * col, 150 + 285 * row, 770 + 800 * col, 360 + 285 * row)
    for col in (0, 1) for row in (0, 1, 2))
#: Parameter → (label, display unit); the factor is :func:`drift_factor`'s.
DISPLAY_UNITS: dict[str, tuple[str, str]] = {
    name: (label, '% of the reference' if name in RELATIVE_DRIFT else unit)
    for name, (label, unit) in DRIFT_DISPLAY.items()}
#: The y range covers at least this many design sizes [-].
MIN_RANGE_DESIGN_SIZES = 1.5
#: Dash and gap of the design-size lines [px].
DASH_PX, GAP_PX = 10, 7

# Colours, BGR: each element its own, so that a test can find its pixels.
#: The drift estimate (dark blue).
DRIFT_COLOR = (150, 70, 20)
#: Its ±1σ band (light blue, filled).
BAND_COLOR = (245, 222, 196)
#: The design size of the test, dashed at ± (green).
DESIGN_COLOR = (70, 150, 40)
#: Where an alarm's change began (orange).
SINCE_COLOR = (20, 140, 250)
#: Where the alarm was raised (red).
DETECTED_COLOR = (40, 30, 210)


@dataclass(frozen=True)
class DriftSeries:
    """One parameter over the blocks, in display units: block ends ``t_min`` (minutes of data
    time since the start), the drift ``change`` and its σ ``std``, ``observable`` per block,
    the test's design size, and the alarm's begin and detection [min] (None without one)."""

    name: str
    t_min: NDArray[np.float64]
    change: NDArray[np.float64]
    std: NDArray[np.float64]
    observable: NDArray[np.bool_]
    design_size: float
    alarm_since_min: float | None
    alarm_detected_min: float | None

    @property
    def ever_observable(self) -> bool:
        return bool(np.any(self.observable))


def drift_series(states: Sequence[DriftState], *, start_ns: int) -> tuple[DriftSeries, ...]:
    """The six :class:`DriftSeries` (PARAM_NAMES order) of ``states`` (time order), the time
    axis starting at ``start_ns``. Raises ValueError without any state."""
    if not states:
        raise ValueError('no drift state: no block of driving was tested')
    t_min = np.array([(s.stamp_ns - start_ns) * 1e-9 / 60.0 for s in states])
    out = []
    for k, name in enumerate(PARAM_NAMES):
        params = [s.parameters[k] for s in states]
        factor = drift_factor(name, params[-1].reference)
        alarm = params[-1].alarm
        out.append(DriftSeries(
            name=name, t_min=t_min,
            change=np.array([p.change for p in params]) * factor,
            std=np.array([p.std for p in params]) * factor,
            observable=np.array([p.observable for p in params], dtype=bool),
            design_size=params[-1].design_size * factor,
            alarm_since_min=None if alarm is None else (alarm.since_ns - start_ns) * 1e-9 / 60.0,
            alarm_detected_min=None if alarm is None
            else (alarm.detected_ns - start_ns) * 1e-9 / 60.0))
    return tuple(out)


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """The [begin, end) index ranges where ``mask`` is true."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


def _dashed_hline(img: NDArray, x0: int, x1: int, y: int, color: tuple[int, int, int]) -> None:
    for x in range(x0, x1, DASH_PX + GAP_PX):
        cv2.line(img, (x, y), (min(x + DASH_PX, x1), y), color, 1, cv2.LINE_8)


def _y_half_range(series: DriftSeries) -> float:
    seen = series.observable
    reach = float(np.max(np.abs(series.change[seen]) + series.std[seen])) if seen.any() else 0.0
    half = max(reach * 1.05, MIN_RANGE_DESIGN_SIZES * series.design_size, 1e-9)
    step = nice_step(2.0 * half, 6)
    return math.ceil(half / step - 1e-9) * step


def draw_drift_panel(img: NDArray, box: Box, series: DriftSeries, *, t_max_min: float) -> None:
    """One parameter's panel in the plot area ``box``, time from 0 to ``t_max_min``."""
    label, unit = DISPLAY_UNITS[series.name]
    half = _y_half_range(series)
    y_step = nice_step(2.0 * half, 6)
    t_step = nice_step(t_max_min, 6)

    def xp(t: NDArray | float) -> NDArray:
        return box.x0 + np.asarray(t) / t_max_min * box.w

    def yp(v: NDArray | float) -> NDArray:
        return box.y0 + (half - np.clip(np.asarray(v), -half, half)) / (2.0 * half) * box.h

    for v in np.arange(-half, half + 0.5 * y_step, y_step):
        y = int(round(float(yp(v))))
        cv2.line(img, (box.x0, y), (box.x1, y), AXIS_COLOR if abs(v) < 1e-12 else GRID_COLOR, 1)
        put_text(img, fmt_tick(v, y_step), (box.x0 - 6, y), scale=0.4, color=MUTED_TEXT_COLOR,
                 align='right', valign='middle')
    for t in np.arange(0.0, t_max_min + 1e-9, t_step):
        x = int(round(float(xp(t))))
        cv2.line(img, (x, box.y1), (x, box.y1 + 4), AXIS_COLOR, 1)
        put_text(img, fmt_tick(t, t_step), (x, box.y1 + 8), scale=0.4, color=MUTED_TEXT_COLOR,
                 align='center', valign='top')
    for sign in (1.0, -1.0):
        _dashed_hline(img, box.x0, box.x1, int(round(float(yp(sign * series.design_size)))),
                      DESIGN_COLOR)
    for begin, end in _runs(series.observable):
        t = series.t_min[begin:end]
        lo, hi = series.change[begin:end] - series.std[begin:end], \
            series.change[begin:end] + series.std[begin:end]
        if end - begin == 1:  # one block: a bar of its ±σ
            x = int(round(float(xp(t[0]))))
            cv2.rectangle(img, (x - 2, int(round(float(yp(hi[0]))))),
                          (x + 2, int(round(float(yp(lo[0]))))), BAND_COLOR, -1, cv2.LINE_8)
            continue
        band = np.concatenate([np.column_stack([xp(t), yp(hi)]),
                               np.column_stack([xp(t[::-1]), yp(lo[::-1])])])
        cv2.fillPoly(img, [np.round(band).astype(np.int32)], BAND_COLOR, cv2.LINE_8)
    for marker, color in ((series.alarm_since_min, SINCE_COLOR),
                          (series.alarm_detected_min, DETECTED_COLOR)):
        if marker is not None:
            x = int(round(float(xp(min(max(marker, 0.0), t_max_min)))))
            cv2.line(img, (x, box.y0), (x, box.y1), color, 2, cv2.LINE_8)
    for begin, end in _runs(series.observable):
        pts = np.column_stack([xp(series.t_min[begin:end]), yp(series.change[begin:end])])
        polylines(img, pts, DRIFT_COLOR, 2)
        for p in pts:
            cv2.circle(img, (int(round(p[0])), int(round(p[1]))), 2, DRIFT_COLOR, -1,
                       cv2.LINE_8)
    cv2.rectangle(img, (box.x0, box.y0), (box.x1, box.y1), FRAME_COLOR, 1)
    title_w, _ = put_text(img, f'{label} [{unit}]', (box.x0, box.y0 - 10), scale=0.55)
    if not series.ever_observable:
        put_text(img, 'not observable in this driving', ((box.x0 + box.x1) / 2,
                                                         box.y0 + box.h / 4),
                 scale=0.6, color=MUTED_TEXT_COLOR, align='center', valign='middle')
        return
    last = int(np.flatnonzero(series.observable)[-1])
    note = f'now {series.change[last]:+.2f} ± {series.std[last]:.2f}'
    if series.alarm_detected_min is not None:
        note += f'; alarm raised at {series.alarm_detected_min:.1f} min'
    elif not series.observable.all():
        unseen = int(np.count_nonzero(~series.observable))
        note += f'; not observable in {unseen} block{"s" if unseen > 1 else ""}'
    put_text(img, note, (box.x1, box.y0 - 10), scale=0.42, color=MUTED_TEXT_COLOR,
             align='right', max_width=box.w - title_w - 16)


def _legend(img: NDArray, x: int, y: int) -> None:
    for color, label, kind in ((DRIFT_COLOR, 'drift from the reference', 'line'),
                               (BAND_COLOR, '±1σ', 'bar'),
                               (DESIGN_COLOR, '± the change the test is tuned to', 'dash'),
                               (SINCE_COLOR, 'alarm: the change began', 'vline'),
                               (DETECTED_COLOR, 'alarm raised', 'vline')):
        if kind == 'bar':
            cv2.rectangle(img, (x, y - 6), (x + 18, y + 6), color, -1)
        elif kind == 'vline':
            cv2.line(img, (x + 9, y - 8), (x + 9, y + 8), color, 2)
        elif kind == 'dash':
            cv2.line(img, (x, y), (x + 7, y), color, 1)
            cv2.line(img, (x + 11, y), (x + 18, y), color, 1)
        else:
            cv2.line(img, (x, y), (x + 18, y), color, 2)
        w, _ = put_text(img, label, (x + 26, y), scale=0.45, valign='middle')
        x += 26 + w + 22


def render_drift(states: Sequence[DriftState], reference: Reference, *, start_ns: int,
                 title: str = '') -> NDArray[np.uint8]:
    """The drift picture, ``(H, W, 3)`` uint8 BGR with ``(W, H) = DRIFT_IMAGE_SIZE``, of the
    monitor's ``states`` (one per block, time order) against ``reference``, time from
    ``start_ns`` (data time [ns]). Raises ValueError without any state."""
    series = drift_series(states, start_ns=start_ns)
    width, height = DRIFT_IMAGE_SIZE
    img = np.full((height, width, 3), BACKGROUND, dtype=np.uint8)
    t_max = max(float(series[0].t_min[-1]), 1e-3)
    made = reference.made or 'unknown date'
    summary = f'{len(states)} blocks, {t_max:.1f} min of driving'
    summary_w, _ = put_text(img, summary, (width - 30, 42), scale=0.55, color=MUTED_TEXT_COLOR,
                            align='right')
    put_text(img, title or f'Drift against the calibration of {made}', (30, 42), scale=0.95,
             font=TITLE_FONT, max_width=width - 60 - summary_w - 30)
    cv2.line(img, (30, 58), (width - 30, 58), FRAME_COLOR, 1)
    _legend(img, 30, 86)
    put_text(img, f'reference: {reference.source or "(given)"}', (30, 114), scale=0.42,
             color=MUTED_TEXT_COLOR, max_width=width - 60)
    for s, panel in zip(series, DRIFT_PANELS):
        draw_drift_panel(img, Box(*panel), s, t_max_min=t_max)
    put_text(img, 'driving time since the first sample [min]', (width / 2, height - 12),
             scale=0.5, color=MUTED_TEXT_COLOR, align='center')
    return img

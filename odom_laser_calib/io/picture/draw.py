"""Drawing primitives of the report picture: text, antialiased sub-pixel lines and circles,
round tick steps and lengths."""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from odom_laser_calib.io.picture.style import AA, FONT, SHIFT, TEXT_COLOR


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


def fmt_tick(v: float, step: float) -> str:
    decimals = max(0, -int(math.floor(math.log10(step) + 1e-9))) if step < 1 else 0
    text = f'{v:.{decimals}f}'
    return '0' if float(text) == 0.0 else text


def put_text(img: NDArray, text: str, org: tuple[float, float], *, scale: float = 0.5,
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
    cv2.putText(img, text, (int(round(x)), int(round(y))), font, scale, color, thickness, AA)
    return w, h


def text_width(text: str, scale: float = 0.5, thickness: int = 1, font: int = FONT) -> int:
    return cv2.getTextSize(text, font, scale, thickness)[0][0]


def wrap(text: str, width_px: int, scale: float) -> list[str]:
    lines, line = [], ''
    for word in text.split():
        trial = f'{line} {word}'.strip()
        if line and text_width(trial, scale) > width_px:
            lines.append(line)
            line = word
        else:
            line = trial
    return lines + ([line] if line else [])


def polylines(img: NDArray, pts_px: NDArray, color: tuple[int, int, int], thickness: int,
               cuts: ArrayLike = ()) -> None:
    """Open antialiased polylines through ``pts_px`` (M, 2), split before the indices
    ``cuts``; sub-pixel placed, one OpenCV call for all."""
    fixed = np.round(pts_px * (1 << SHIFT)).astype(np.int32).reshape(-1, 1, 2)
    lines = [p for p in np.split(fixed, np.asarray(cuts, dtype=np.int64)) if p.shape[0] >= 2]
    if lines:
        cv2.polylines(img, lines, False, color, thickness, AA, SHIFT)


def circle(img: NDArray, centre: NDArray, radius: float, color: tuple[int, int, int],
            thickness: int) -> None:
    c = tuple(int(v) for v in np.round(np.asarray(centre) * (1 << SHIFT)))
    cv2.circle(img, c, int(round(radius * (1 << SHIFT))), color, thickness, AA, SHIFT)


@dataclass(frozen=True)
class Box:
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


def fmt_round(d_m: float) -> str:
    """A round length (nice_step's) as '50 cm', '1 m', '2 mm'."""
    for unit, k in (('m', 1.0), ('cm', 1e-2), ('mm', 1e-3)):
        if d_m >= k * 0.999:
            return f'{d_m / k:g} {unit}'
    return f'{d_m * 1e3:g} mm'


def fmt_distance(d_m: float) -> str:
    if d_m >= 1.0:
        return f'{d_m:.2f} m' if d_m < 100 else f'{d_m:.0f} m'
    if d_m >= 0.01:
        return f'{d_m * 100:.1f} cm' if d_m < 0.1 else f'{d_m * 100:.0f} cm'
    return f'{d_m * 1e3:.1f} mm'

"""Drawing primitives of the report picture: text (OpenCV's Hershey fonts, with the characters
beyond ASCII drawn by :mod:`.glyphs`), fitted to a width or wrapped, antialiased sub-pixel
lines and circles, round tick steps and lengths."""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import ArrayLike, NDArray

from odom_laser_calib.io.picture import glyphs
from odom_laser_calib.io.picture.style import AA, FONT, MIN_TEXT_SCALE, SHIFT, TEXT_COLOR

#: What ends a text shortened to fit (drawn by :mod:`.glyphs`).
ELLIPSIS = '…'
#: A shortened text ends at a space when one is at most this many characters before the cut.
_WORD_CUT_CHARS = 12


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


def text_width(text: str, scale: float = 0.5, thickness: int = 1, font: int = FONT) -> int:
    """Width [px] of ``text`` as :func:`put_text` draws it, glyphs beyond ASCII included."""
    advance = sum(glyphs.ascii_advance(run, font, scale, thickness) if isinstance(run, str)
                  else run.advance * scale for run in glyphs.split_runs(text))
    return int(math.ceil(advance)) + thickness if text else 0


def text_height(scale: float = 0.5, thickness: int = 1, font: int = FONT) -> tuple[int, int]:
    """(height above the baseline, depth below it) [px] of any text in ``font``."""
    (_, h), baseline = cv2.getTextSize('Ag', font, scale, thickness)
    return h, baseline


def fit_text(text: str, max_width_px: float, scale: float, *, thickness: int = 1,
             font: int = FONT, min_scale: float = MIN_TEXT_SCALE) -> tuple[str, float]:
    """``(text, scale)`` that fits ``max_width_px``: the scale lowered, as far as
    ``min_scale``; when even that is too wide, the text at ``scale``, cut (at a space near the
    cut if there is one) and ended with '…'."""
    if text_width(text, scale, thickness, font) <= max_width_px:
        return text, scale
    smaller = scale * max_width_px / max(text_width(text, scale, thickness, font), 1)
    for s in (smaller, smaller * 0.98, smaller * 0.95):  # the advances are rounded per run
        if s >= min_scale and text_width(text, s, thickness, font) <= max_width_px:
            return text, s
    lo, hi = 0, len(text)  # the longest prefix that fits with the ellipsis: lo
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if text_width(text[:mid].rstrip() + ELLIPSIS, scale, thickness, font) <= max_width_px:
            lo = mid
        else:
            hi = mid - 1
    cut = text[:lo]
    space = cut.rfind(' ')
    if space > 0 and lo - space <= _WORD_CUT_CHARS:
        cut = cut[:space]
    return cut.rstrip() + ELLIPSIS, scale


def put_text(img: NDArray, text: str, org: tuple[float, float], *, scale: float = 0.5,
             color: tuple[int, int, int] = TEXT_COLOR, thickness: int = 1, font: int = FONT,
             align: str = 'left', valign: str = 'baseline',
             max_width: float | None = None) -> tuple[int, int]:
    """Draw ``text`` with its anchor at ``org``: align left/center/right, valign
    baseline/middle/top; with ``max_width`` [px], fitted to it (:func:`fit_text`). Characters
    beyond ASCII are drawn by :mod:`.glyphs`. Returns the text's (width, height)."""
    if max_width is not None:
        text, scale = fit_text(text, max_width, scale, thickness=thickness, font=font)
    w = text_width(text, scale, thickness, font)
    h, _ = text_height(scale, thickness, font)
    x, y = org
    if align == 'right':
        x -= w
    elif align == 'center':
        x -= w / 2
    if valign == 'middle':
        y += h / 2
    elif valign == 'top':
        y += h
    x, y = float(round(x)), float(round(y))
    for run in glyphs.split_runs(text):
        if isinstance(run, str):
            cv2.putText(img, run, (int(round(x)), int(y)), font, scale, color, thickness, AA)
            x += glyphs.ascii_advance(run, font, scale, thickness)
        else:
            x += glyphs.draw_glyph(img, run, (x, y), font=font, scale=scale, color=color,
                                   thickness=thickness, line_type=AA, shift=SHIFT)
    return w, h


def wrap(text: str, width_px: float, scale: float, *, thickness: int = 1,
         font: int = FONT) -> list[str]:
    """``text`` in lines no wider than ``width_px`` [px], broken at spaces; a word wider than
    that is broken between characters."""
    lines, line = [], ''
    for word in text.split():
        while text_width(word, scale, thickness, font) > width_px and len(word) > 1:
            if line:
                lines.append(line)
                line = ''
            cut = len(word) - 1
            while cut > 1 and text_width(word[:cut], scale, thickness, font) > width_px:
                cut -= 1
            lines.append(word[:cut])
            word = word[cut:]
        trial = f'{line} {word}'.strip()
        if line and text_width(trial, scale, thickness, font) > width_px:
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

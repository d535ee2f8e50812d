"""The characters beyond ASCII that the picture draws, as strokes beside OpenCV's Hershey fonts.

``cv2.putText`` knows only printable ASCII (and Cyrillic in one font): it draws every other
byte of the UTF-8 text as '?', so ``−`` came out as '???' and ``±`` as '??'. Here each such
character the package writes (``−``, ``±``, ``σ``, ``δ``, ``θ``, ``χ``, ``²``, ``°``, ``×``,
``–``, ``…`` and a few more) is drawn in the Hershey fonts' own units: a unit is one pixel at
scale 1; x to the right of the pen, y up from the baseline; capitals are 21 high, small letters
14, descenders reach -7; the ASCII minus '-' runs from x 4 to 22 at y 9 within an advance of 26,
like '+'. A glyph is polylines, round dots, and ASCII pieces drawn by the Hershey font itself
(a smaller '2' for ``²``, '...' for ``…``). Any other character is drawn as its ASCII letter
when it has one (``é`` → 'e', by Unicode decomposition), else as an empty box: never '?'.
"""
from __future__ import annotations

import math
import unicodedata
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

#: Points of a circle of radius 1 (closed), for round strokes.
_CIRCLE = np.array([(math.cos(a), math.sin(a)) for a in np.linspace(0.0, 2 * math.pi, 25)])
#: Characters cv2.putText draws as themselves.
PRINTABLE_ASCII = frozenset(chr(c) for c in range(32, 127))


@dataclass(frozen=True)
class Glyph:
    """One character: its ``advance`` (units), ``strokes`` (polylines of (x, y) units) and
    ``pieces`` (ASCII text drawn by the Hershey font at ``(dx, dy)`` units, ``scale`` times the
    text's scale)."""

    char: str
    advance: float
    strokes: tuple[tuple[tuple[float, float], ...], ...] = ()
    pieces: tuple[tuple[str, float, float, float], ...] = ()


def _ellipse(cx: float, cy: float, rx: float, ry: float) -> tuple[tuple[float, float], ...]:
    return tuple((cx + rx * c, cy + ry * s) for c, s in _CIRCLE)


def _glyphs() -> dict[str, Glyph]:
    table = [
        Glyph('−', 26, (((4, 9), (22, 9)),)),
        Glyph('±', 26, (((13, 19), (13, 5)), ((4, 12), (22, 12)), ((4, 0), (22, 0)))),
        Glyph('×', 22, (((5, 3), (17, 15)), ((17, 3), (5, 15)))),
        Glyph('°', 14, (_ellipse(7, 17.5, 3.5, 3.5),)),
        Glyph('²', 14, pieces=(('2', 1, 9, 0.6),)),
        Glyph('³', 14, pieces=(('3', 1, 9, 0.6),)),
        Glyph('¹', 14, pieces=(('1', 1, 9, 0.6),)),
        Glyph('⁻', 14, (((2, 15.5), (12, 15.5)),)),
        Glyph('–', 20, (((2, 9), (18, 9)),)),
        Glyph('—', 32, (((2, 9), (30, 9)),)),
        Glyph('…', 30, pieces=(('...', 0, 0, 1.0),)),
        Glyph('·', 10, (_ellipse(5, 9, 1, 1),)),
        Glyph('σ', 21, (_ellipse(9.5, 7, 6.5, 7), ((9.5, 14), (19, 14)))),
        Glyph('δ', 19, (_ellipse(9.5, 6, 6, 6),
                        ((9.5, 12), (7.5, 14), (6, 16.5), (6.5, 19), (9, 21), (12, 21),
                         (15, 19.5)))),
        Glyph('θ', 20, (_ellipse(10, 10.5, 6.5, 10.5), ((3.5, 10.5), (16.5, 10.5)))),
        Glyph('χ', 19, (((2, 14), (4, 14), (6, 12), (13, -5), (15, -7), (17, -7)),
                        ((16, 14), (3, -7)))),
        Glyph('µ', 19, (((4, 14), (4, -7)),), (('u', 0, 0, 1.0),)),
        Glyph('Δ', 20, (((10, 21), (2, 0), (18, 0), (10, 21)),)),
        Glyph('≤', 26, (((22, 19), (4, 12), (22, 5)), ((4, 1), (22, 1)))),
        Glyph('≥', 26, (((4, 19), (22, 12), (4, 5)), ((4, 1), (22, 1)))),
        Glyph('≈', 26, (((4, 11), (8, 13), (13, 11), (18, 9), (22, 11)),
                        ((4, 5), (8, 7), (13, 5), (18, 3), (22, 5)))),
        Glyph('→', 26, (((4, 9), (22, 9)), ((16, 14), (22, 9), (16, 4)))),
        Glyph('⊕', 26, (_ellipse(13, 9, 8.5, 8.5), ((4.5, 9), (21.5, 9)), ((13, 0.5), (13, 17.5)))),
        Glyph('⊖', 26, (_ellipse(13, 9, 8.5, 8.5), ((4.5, 9), (21.5, 9)))),
        Glyph('‘', 8, pieces=(("'", 0, 0, 1.0),)),
        Glyph('’', 8, pieces=(("'", 0, 0, 1.0),)),
        Glyph('“', 16, pieces=(('"', 0, 0, 1.0),)),
        Glyph('”', 16, pieces=(('"', 0, 0, 1.0),)),
    ]
    out = {g.char: g for g in table}
    out['μ'] = Glyph('μ', out['µ'].advance, out['µ'].strokes, out['µ'].pieces)  # Greek mu
    return out


#: What a character with neither a drawing nor an ASCII letter is drawn as: an empty box
#: (the replacement character's drawing).
MISSING = Glyph('\ufffd', 20, (((3, 0), (17, 0), (17, 21), (3, 21), (3, 0)),))
#: The characters beyond ASCII that have a drawing.
GLYPHS = _glyphs() | {MISSING.char: MISSING}


def ascii_letter(char: str) -> str:
    """The ASCII of ``char`` by Unicode decomposition ('é' → 'e'), '' when it has none."""
    base = unicodedata.normalize('NFKD', char)
    out = ''.join(c for c in base if c in PRINTABLE_ASCII)
    return out if out and all(c in PRINTABLE_ASCII or unicodedata.combining(c) for c in base) \
        else ''


def split_runs(text: str) -> list[str | Glyph]:
    """``text`` as runs of printable ASCII (for cv2.putText) and single glyphs, in order;
    white space that is not ASCII becomes a space."""
    runs: list[str | Glyph] = []
    ascii_run: list[str] = []
    for char in text:
        if char in PRINTABLE_ASCII:
            ascii_run.append(char)
            continue
        if char.isspace():
            ascii_run.append(' ')
            continue
        glyph = GLYPHS.get(char)
        letter = '' if glyph is not None else ascii_letter(char)
        if letter:
            ascii_run.append(letter)
            continue
        if ascii_run:
            runs.append(''.join(ascii_run))
            ascii_run = []
        runs.append(glyph or MISSING)
    if ascii_run:
        runs.append(''.join(ascii_run))
    return runs


def ascii_advance(text: str, font: int, scale: float, thickness: int) -> float:
    """Pen advance [px] of printable-ASCII ``text`` in a Hershey font (its width without the
    stroke thickness)."""
    return float(cv2.getTextSize(text, font, scale, thickness)[0][0] - thickness) if text else 0.0


def draw_glyph(img: NDArray, glyph: Glyph, pen: tuple[float, float], *, font: int,
               scale: float, color: tuple[int, int, int], thickness: int, line_type: int,
               shift: int) -> float:
    """Draw ``glyph`` with its origin at the pen ``(x, baseline y)`` [px]; returns its
    advance [px]."""
    x, y = pen
    k = float(1 << shift)
    lines = [np.round(np.array([(x + u * scale, y - v * scale) for u, v in stroke]) * k)
             .astype(np.int32).reshape(-1, 1, 2) for stroke in glyph.strokes]
    if lines:
        cv2.polylines(img, lines, False, color, thickness, line_type, shift)
    for text, du, dv, factor in glyph.pieces:
        cv2.putText(img, text, (int(round(x + du * scale)), int(round(y - dv * scale))), font,
                    scale * factor, color, thickness, line_type)
    return glyph.advance * scale

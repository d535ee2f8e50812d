"""The cubic spline of the wheel angles between odometry messages (de Boor, *A Practical
Guide to Splines*, 2001, ch. IV): the Hermite cubic of an interval, Bessel's slope and the
slopes of the C2 (complete) spline at the messages, and the cut of long intervals into equal
sub-steps. Plain functions of floats or arrays; the buffer that uses them is
:class:`~odom_laser_calib.pipeline.odom_buffer.WheelOdometryBuffer`.
"""
from __future__ import annotations

from typing import TypeVar

import numpy as np
from numpy.typing import NDArray

#: Plain floats (for every scan) or arrays (for paths).
Real = TypeVar('Real', float, NDArray[np.float64])


def hermite(u: Real, h: Real, y0: Real, y1: Real, m0: Real, m1: Real) -> Real:
    """The cubic Hermite interpolant at ``u = (t − t0) / h`` in [0, 1] with values ``y0, y1``
    and slopes ``m0, m1`` (per unit of t) at its ends (de Boor, *A Practical Guide to
    Splines*, 2001, ch. IV). Floats or broadcasting arrays alike."""
    u2 = u * u
    u3 = u2 * u
    return ((2.0 * u3 - 3.0 * u2 + 1.0) * y0 + (u3 - 2.0 * u2 + u) * (h * m0)
            + (3.0 * u2 - 2.0 * u3) * y1 + (u3 - u2) * (h * m1))


def bessel_slope(h0: float, s0: float, h1: float, s1: float) -> float:
    """The slope at the middle of three points of the parabola through them, from the
    slopes ``s0, s1`` of the intervals of lengths ``h0, h1`` before and after it
    (Bessel's slope, de Boor 2001, ch. IV): exact for constant acceleration. 0 when the
    wheel stood over either interval (``s == 0``): it stood at the point too, and the
    parabola would make it roll backwards before it starts or after it stops."""
    if s0 == 0.0 or s1 == 0.0:
        return 0.0
    return (h1 * s0 + h0 * s1) / (h0 + h1)


def spline_slopes(h: list[int], s: list[float], first: float, last: float) -> list[float]:
    """The slopes at the inner points of the C2 cubic spline through K + 1 points, from the
    K interval lengths ``h`` and slopes ``s`` and the slopes ``first``, ``last`` at its ends
    (de Boor 2001, ch. IV, the complete spline): at each inner point i, with ``h_{i−1}``
    before and ``h_i`` after it, ``h_i m_{i−1} + 2 (h_{i−1} + h_i) m_i + h_{i−1} m_{i+1}
    = 3 (h_i s_{i−1} + h_{i−1} s_i)``; a tridiagonal system, solved by elimination (plain
    floats: this runs once per message)."""
    n = len(h) - 1
    upper: list[float] = []
    rhs: list[float] = []
    for i in range(1, n + 1):
        left, right = h[i - 1], h[i]
        b = 3.0 * (right * s[i - 1] + left * s[i])
        if i == 1:
            b -= right * first
        if i == n:
            b -= left * last
        diag = 2.0 * (left + right)
        if upper:  # eliminate the sub-diagonal entry ``right``
            diag -= right * upper[-1]
            b -= right * rhs[-1]
        upper.append(left / diag)
        rhs.append(b / diag)
    m = [0.0] * n
    for i in range(n - 1, -1, -1):
        m[i] = rhs[i] - (upper[i] * m[i + 1] if i + 1 < n else 0.0)
    return m


def cut_pieces(times_ns: NDArray[np.int64], max_step_ns: int) -> NDArray[np.int64]:
    """``times_ns`` (increasing) with every piece longer than ``max_step_ns`` cut into the
    fewest equal parts no longer than it (``max_step_ns <= 0``: none cut)."""
    if max_step_ns <= 0 or times_ns.size < 2:
        return times_ns
    length = np.diff(times_ns)
    parts = np.maximum(-(-length // max_step_ns), 1)
    if np.all(parts == 1):
        return times_ns
    piece = np.repeat(np.arange(length.size), parts)
    k = np.arange(piece.size) - np.repeat(np.cumsum(parts) - parts, parts)
    inner = times_ns[piece] + (length[piece] * k) // parts[piece]
    return np.concatenate([inner, times_ns[-1:]]).astype(np.int64)

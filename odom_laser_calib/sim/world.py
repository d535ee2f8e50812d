"""A 2D world of straight walls: building it, ray-casting into it, measuring clearance to it.

A world is an array of wall segments ``(S, 4)`` = ``(x0, y0, x1, y1)`` [m] in the world frame.
Walls have no thickness and are seen from both sides, so a closed polygon is a room (seen from
inside) or an obstacle (seen from outside), and an open polyline is a free-standing wall.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: Rays closer than this to parallel with a wall never hit it.
_PARALLEL_EPS = 1.0e-12
#: Hits closer than this to the ray origin are ignored (a ray starting on a wall leaves it).
_MIN_HIT_DISTANCE_M = 1.0e-9


def polyline(vertices_xy_m: Sequence[tuple[float, float]], *, closed: bool) -> NDArray[np.float64]:
    """Segments ``(S, 4)`` joining consecutive vertices (and the last to the first if closed)."""
    v = np.asarray(vertices_xy_m, dtype=float).reshape(-1, 2)
    if v.shape[0] < 2:
        raise ValueError(f'a polyline needs at least 2 vertices, got {v.shape[0]}')
    end = np.roll(v, -1, axis=0) if closed else v[1:]
    start = v if closed else v[:-1]
    return np.column_stack([start, end])


def box(center_x_m: float, center_y_m: float, width_m: float, depth_m: float, *,
        yaw_rad: float = 0.0) -> NDArray[np.float64]:
    """The 4 walls of a rectangle of size ``width × depth`` centred at (x, y), turned by yaw."""
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    half = [(-width_m / 2, -depth_m / 2), (width_m / 2, -depth_m / 2),
            (width_m / 2, depth_m / 2), (-width_m / 2, depth_m / 2)]
    corners = [(center_x_m + c * dx - s * dy, center_y_m + s * dx + c * dy) for dx, dy in half]
    return polyline(corners, closed=True)


def pillar(center_x_m: float, center_y_m: float, radius_m: float, *, sides: int = 8) -> NDArray[np.float64]:
    """A round pillar approximated by a regular polygon with ``sides`` walls."""
    a = np.arange(sides) * (2.0 * np.pi / sides)
    return polyline(np.column_stack([center_x_m + radius_m * np.cos(a),
                                     center_y_m + radius_m * np.sin(a)]), closed=True)


def default_world() -> NDArray[np.float64]:
    """A 12 m × 9 m room with a cut corner, an L-shaped wall, three boxes and two pillars.

    Nothing is symmetric and every part of the free space sees corners within a few metres, so
    scan matching is well conditioned everywhere (no featureless corridor). The free space
    around the origin is wide open; :data:`DEFAULT_START_POSE` lies there.
    """
    room = polyline([(-6.0, -4.5), (6.0, -4.5), (6.0, 3.0), (4.5, 4.5), (-6.0, 4.5)], closed=True)
    l_wall = polyline([(-3.5, 2.6), (-3.5, 0.8), (-2.0, 0.8)], closed=False)
    return np.vstack([
        room,
        l_wall,
        box(3.3, -2.4, 1.2, 0.8, yaw_rad=0.35),
        box(-3.8, -2.8, 0.8, 0.8),
        box(1.5, 2.9, 1.6, 0.5, yaw_rad=-0.2),
        pillar(-0.8, -2.6, 0.2),
        pillar(3.8, 1.2, 0.15, sides=6),
    ])


def corner_world() -> NDArray[np.float64]:
    """A 10 m × 8 m room with many corners: saw-tooth and stepped walls, seven small boxes
    and four pillars, so that a good share of every scan lies near a corner (the hard case for
    line fits). The free space around :data:`DEFAULT_START_POSE` is open as well."""
    saw = [(-5.0 + 0.5 * i, 4.0 - 0.3 * (i % 2)) for i in range(21)]      # top wall, 40 teeth
    steps = [(5.0, 4.0), (5.0, 2.5), (4.4, 2.5), (4.4, 1.0), (5.0, 1.0), (5.0, -1.5),
             (4.3, -1.5), (4.3, -2.5), (5.0, -2.5), (5.0, -4.0)]
    bottom = [(5.0 - 0.6 * i, -4.0 + 0.25 * (i % 2)) for i in range(1, 17)] + [(-5.0, -4.0)]
    left = [(-5.0, -4.0), (-5.0, -1.0), (-4.3, -0.6), (-5.0, -0.2), (-5.0, 4.0)]
    room = polyline(saw[1:] + steps[1:] + bottom + left[1:-1], closed=True)
    return np.vstack([
        room,
        box(2.6, 2.4, 0.5, 0.4, yaw_rad=0.5), box(-2.8, 2.3, 0.6, 0.6, yaw_rad=0.2),
        box(2.8, -2.4, 0.4, 0.7, yaw_rad=-0.4), box(-2.6, -2.4, 0.7, 0.4),
        box(0.4, 2.6, 0.4, 0.4, yaw_rad=0.8), box(-0.4, -2.8, 0.5, 0.3, yaw_rad=-0.3),
        box(3.6, 0.2, 0.3, 0.3),
        pillar(-1.8, 0.6, 0.15, sides=6), pillar(1.8, -0.9, 0.2), pillar(-3.6, -1.2, 0.12, sides=5),
        pillar(1.2, 1.4, 0.1, sides=4),
    ])


#: A start pose (x, y, yaw) [m, m, rad] in open space of :func:`default_world`.
DEFAULT_START_POSE: tuple[float, float, float] = (0.5, -0.5, 0.3)


def raycast(world: NDArray[np.float64], origins_xy_m: ArrayLike, directions_rad: ArrayLike,
            ) -> NDArray[np.float64]:
    """Distance [m] along each ray to the first wall it hits, +inf if none; shape (B,).

    Rays have origins ``o`` ``(B, 2)`` and world-frame directions ``(B,)``, unit vector ``d``.
    A wall from ``a`` along ``e`` is hit at ray distance ``t = (a − o) × e / (d × e)`` and wall
    fraction ``u = (a − o) × d / (d × e)``, a hit when ``t > 0`` and ``0 ≤ u ≤ 1``. The cross
    products are expanded so that every (B, S) temporary is one outer product; the caller
    batches very large B (memory B·S floats per temporary).
    """
    o = np.asarray(origins_xy_m, dtype=float).reshape(-1, 2)
    theta = np.asarray(directions_rad, dtype=float).reshape(-1)
    ox, oy = o[:, 0:1], o[:, 1:2]                               # (B, 1)
    dx, dy = np.cos(theta)[:, None], np.sin(theta)[:, None]
    ax, ay = world[:, 0], world[:, 1]                          # (S,)
    ex, ey = world[:, 2] - ax, world[:, 3] - ay
    denom = dx * ey - dy * ex                                  # d × e, (B, S)
    num_t = (ax * ey - ay * ex) - (ox * ey - oy * ex)          # (a − o) × e
    num_u = (ax * dy - ay * dx) - (ox * dy - oy * dx)          # (a − o) × d
    sign = np.sign(denom)                                      # make the denominator positive
    num_t *= sign
    num_u *= sign
    np.abs(denom, out=denom)
    hit = ((denom > _PARALLEL_EPS) & (num_u >= 0.0) & (num_u <= denom)
           & (num_t > _MIN_HIT_DISTANCE_M * denom))
    with np.errstate(divide='ignore', invalid='ignore'):
        t = np.where(hit, num_t / denom, np.inf)
    return t.min(axis=1)


def clearance(world: NDArray[np.float64], points_xy_m: ArrayLike) -> NDArray[np.float64]:
    """Distance [m] from each point ``(P, 2)`` to the nearest wall; shape (P,)."""
    p = np.asarray(points_xy_m, dtype=float).reshape(-1, 1, 2)
    a = world[:, 0:2]
    e = world[:, 2:4] - a                                       # (S, 2)
    length2 = np.maximum(np.einsum('ij,ij->i', e, e), 1e-18)
    w = p - a                                                   # (P, S, 2)
    u = np.clip(np.einsum('psk,sk->ps', w, e) / length2, 0.0, 1.0)
    d = w - u[..., None] * e
    return np.sqrt(np.einsum('psk,psk->ps', d, d)).min(axis=1)

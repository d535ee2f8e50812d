"""Differential-drive kinematics (Censi et al. 2013, Sec. II).

Wheel angular velocities ``(ω_L, ω_R)`` map to body velocities by
``(v, ω) = J (ω_L, ω_R)`` with ``J = [[r_L/2, r_R/2], [-r_L/b, r_R/b]]`` (eq. 4). Over a
sub-step in which both wheel speeds are constant the robot moves on an exact circular arc, so
only the wheel *rotations* of the sub-step matter, not its duration.

Everything here is vectorised and accepts complex parameters, so that the estimator can take
exact complex-step derivatives of the motion model.
"""
from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray


def sinc(x_rad: ArrayLike) -> NDArray:
    """``sin x / x``, exactly 1 at x = 0; accurate for all x (no series branch needed)."""
    x = np.asarray(x_rad)
    zero = x == 0
    return np.where(zero, 1.0, np.sin(x) / np.where(zero, 1.0, x))


def arc_factors(dtheta_rad: ArrayLike) -> tuple[NDArray, NDArray]:
    """``(sin θ / θ, (1 − cos θ) / θ)``: the chord of a unit-length arc that turns by θ.

    Written with the half angle h = θ/2 as ``q cos h`` and ``q sin h``, ``q = sin h / h``:
    accurate for every θ (no cancellation) and exact at θ = 0.
    """
    half = 0.5 * np.asarray(dtheta_rad)
    q = sinc(half)
    return q * np.cos(half), q * np.sin(half)


def arc_factor_derivatives(dtheta_rad: NDArray) -> tuple[NDArray, NDArray]:
    """d/dθ of :func:`arc_factors`, via ``q' = (cos h − q) / h`` (series near h = 0)."""
    half = 0.5 * dtheta_rad
    s, c = np.sin(half), np.cos(half)
    q = sinc(half)
    small = np.abs(half) < 1.0e-3
    dq = np.where(small, -half / 3.0 + half ** 3 / 30.0,
                  (c - q) / np.where(small, 1.0, half))
    return 0.5 * (dq * c - q * s), 0.5 * (dq * s + q * c)


def segment_exclusive_cumsum(values: NDArray, offsets: NDArray[np.int64]) -> NDArray:
    """For each step, the sum of the values of the earlier steps of its segment (axis 0)."""
    cum = np.cumsum(values, axis=0) - values
    counts = np.diff(offsets)
    return cum - np.repeat(cum[offsets[:-1]], counts, axis=0)


def arc_motion(dphi_left_rad: ArrayLike, dphi_right_rad: ArrayLike, *,
               radius_left_m: ArrayLike, radius_right_m: ArrayLike,
               wheel_base_m: ArrayLike) -> NDArray:
    """Robot motion ``(x, y, θ)`` of one constant-wheel-speed sub-step, in the start frame.

    ``ds = (r_L Δφ_L + r_R Δφ_R) / 2`` and ``Δθ = (r_R Δφ_R − r_L Δφ_L) / b`` (eq. 4 integrated
    at constant speeds), then ``(x, y) = ds · (sin Δθ / Δθ, (1 − cos Δθ) / Δθ)``.
    """
    dl = np.asarray(dphi_left_rad)
    dr = np.asarray(dphi_right_rad)
    ds = 0.5 * (radius_left_m * dl + radius_right_m * dr)
    dth = (radius_right_m * dr - radius_left_m * dl) / wheel_base_m
    sinc, cosc = arc_factors(dth)
    return np.stack(np.broadcast_arrays(ds * sinc, ds * cosc, dth), axis=-1)


def compose_segments(steps: NDArray, offsets: NDArray[np.int64]) -> NDArray:
    """Compose consecutive sub-step motions ``steps (M, 3)`` into one motion per segment.

    Segment k is ``steps[offsets[k]:offsets[k+1]]`` (every segment non-empty); returns
    ``(len(offsets) − 1, 3)``. Vectorised: each step's translation is rotated by the heading
    accumulated before it within its segment, then summed.
    """
    starts = offsets[:-1]
    if starts.size == steps.shape[0]:
        return steps  # one sub-step per segment
    theta = steps[:, 2]
    heading_before = segment_exclusive_cumsum(theta, offsets)
    c, s = np.cos(heading_before), np.sin(heading_before)
    x = c * steps[:, 0] - s * steps[:, 1]
    y = s * steps[:, 0] + c * steps[:, 1]
    return np.stack([np.add.reduceat(x, starts), np.add.reduceat(y, starts),
                     np.add.reduceat(theta, starts)], axis=-1)


def wheel_rotations_from_motion(motion: tuple[float, float, float], *, radius_m: float,
                                wheel_base_m: float) -> tuple[float, float]:
    """Invert :func:`arc_motion` for equal nominal radii: one body motion ``(x, y, θ)`` [m, m,
    rad] → ``(Δφ_L, Δφ_R)`` [rad].

    Used to recover wheel rotations from the pose increments of a robot's own odometry, which
    was integrated with the nominal ``radius_m`` and ``wheel_base_m``; it runs for every
    odometry message, so it is plain floats (numpy's per-call cost would dominate). The arc
    length is the chord over ``sinc(Δθ/2)``; its sign comes from the chord's direction
    relative to the mean heading, so reverse driving gives negative rotations.
    """
    x, y, dth = (float(v) for v in motion)
    half = 0.5 * dth
    # Forward component of the chord along the mean heading of the arc, over sinc(half).
    along = x * math.cos(half) + y * math.sin(half)
    ds = along if half == 0.0 else along * half / math.sin(half)
    return ((ds - 0.5 * wheel_base_m * dth) / radius_m,
            (ds + 0.5 * wheel_base_m * dth) / radius_m)


def integrate_path(steps: NDArray, *, radius_left_m: float, radius_right_m: float,
                   wheel_base_m: float) -> NDArray[np.float64]:
    """Robot poses ``(K + 1, 3)`` after each of ``steps (K, 3)`` [Δφ_L, Δφ_R, Δt], starting at
    the identity: the path within one interval, e.g. over a laser sweep for deskewing."""
    arcs = arc_motion(steps[:, 0], steps[:, 1], radius_left_m=radius_left_m,
                      radius_right_m=radius_right_m, wheel_base_m=wheel_base_m)
    poses = np.zeros((steps.shape[0] + 1, 3))
    for k, arc in enumerate(arcs):
        c, s = np.cos(poses[k, 2]), np.sin(poses[k, 2])
        poses[k + 1] = poses[k] + [c * arc[0] - s * arc[1], s * arc[0] + c * arc[1], arc[2]]
    return poses


def merge_similar_steps(steps: NDArray, *, tolerance_rad: float) -> NDArray[np.float64]:
    """Merge runs of consecutive sub-steps ``(K, 3)`` whose wheel-rotation direction
    ``atan2(Δφ_R, Δφ_L)`` stays within ``tolerance_rad`` of the run's first: sub-steps of
    equal wheel-speed ratio are arcs of equal curvature and compose *exactly* into one arc,
    so nearly equal ones merge with an error of second order in the difference. Steps with
    no wheel rotation merge into their neighbours. Fewer sub-steps make every solve cheaper.
    ``tolerance_rad <= 0`` merges nothing.
    """
    if steps.shape[0] < 2 or tolerance_rad <= 0.0:
        return steps
    psi = np.arctan2(steps[:, 1], steps[:, 0])
    moving = np.hypot(steps[:, 0], steps[:, 1]) > 0.0
    out = [steps[0].copy()]
    run_psi = psi[0] if moving[0] else None
    for k in range(1, steps.shape[0]):
        same = (not moving[k] or run_psi is None
                or abs(np.angle(np.exp(1j * (psi[k] - run_psi)))) <= tolerance_rad)
        if same:
            out[-1] += steps[k]
            if run_psi is None and moving[k]:
                run_psi = psi[k]
        else:
            out.append(steps[k].copy())
            run_psi = psi[k]
    return np.array(out)

"""Rigid motions in the plane as ``(x, y, theta)`` arrays, vectorised over leading axes.

A pose ``a = (x, y, theta)`` maps points of frame B into frame A: ``p_A = R(theta) p_B + t``.
``compose(a, b)`` is ``a ⊕ b`` (b expressed in a's frame), ``inverse(a)`` is ``⊖a`` and
``between(a, b)`` is ``⊖a ⊕ b``, the motion from a to b in a's frame. All functions accept any
array of shape ``(..., 3)`` (real or complex, so that complex-step derivatives go through).
"""
from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def wrap_angle(theta_rad: ArrayLike) -> NDArray[np.float64]:
    """Wrap angles to ``[-pi, pi)``."""
    theta = np.asarray(theta_rad, dtype=float)
    return (theta + np.pi) % (2.0 * np.pi) - np.pi


def compose(a: ArrayLike, b: ArrayLike) -> NDArray:
    """``a ⊕ b``: the pose b, given in frame a, expressed in a's parent frame."""
    a = np.asarray(a)
    b = np.asarray(b)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    return np.stack([x, y, a[..., 2] + b[..., 2]], axis=-1)


def inverse(a: ArrayLike) -> NDArray:
    """``⊖a``, so that ``compose(a, inverse(a))`` is the identity."""
    a = np.asarray(a)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = -c * a[..., 0] - s * a[..., 1]
    y = s * a[..., 0] - c * a[..., 1]
    return np.stack([x, y, -a[..., 2]], axis=-1)


def between(a: ArrayLike, b: ArrayLike) -> NDArray:
    """``⊖a ⊕ b``: the motion from pose a to pose b, in a's frame, angle wrapped."""
    d = compose(inverse(a), b)
    if not np.iscomplexobj(d):
        d[..., 2] = wrap_angle(d[..., 2])
    return d


def conjugate(offset: ArrayLike, motion: ArrayLike) -> NDArray:
    """``⊖ℓ ⊕ r ⊕ ℓ``: a body motion r seen by a sensor mounted at pose ℓ on the body.

    This is Censi et al. (2013), eq. (2): the sensor displacement ``s = ⊖ℓ ⊕ r ⊕ ℓ``.
    """
    return compose(compose(inverse(offset), motion), offset)


def transform_points(pose: ArrayLike, points_xy: ArrayLike) -> NDArray[np.float64]:
    """Apply a single pose ``(3,)`` to points ``(N, 2)``: ``R p + t``."""
    pose = np.asarray(pose, dtype=float)
    pts = np.asarray(points_xy, dtype=float)
    c, s = np.cos(pose[2]), np.sin(pose[2])
    out = np.empty_like(pts)
    out[:, 0] = c * pts[:, 0] - s * pts[:, 1] + pose[0]
    out[:, 1] = s * pts[:, 0] + c * pts[:, 1] + pose[1]
    return out

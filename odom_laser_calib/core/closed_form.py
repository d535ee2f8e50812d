"""The closed-form two-step solution of Censi et al. (2013), Sec. IV.

Step 1 (Sec. IV-A): the laser and the robot turn by the same angle, so each sample's measured
rotation is linear in ``(J21, J22) = (−r_L/b, r_R/b)``:
``s_θ,k = J21 Φ_L,k + J22 Φ_R,k`` (eq. 9); weighted linear least squares gives them.

Step 2 (Sec. IV-B): with J21, J22 known, the robot's translation is ``b · c_k`` with ``c_k``
known, and ``ℓ ⊕ s_k = r_k ⊕ ℓ`` becomes linear in ``x = (b, ℓ_x, ℓ_y, cos ℓ_θ, sin ℓ_θ)``:
``L_k x = 0`` (eq. 14) with ``L_k = [−c_k, I − R(θ_k), [[s_x, −s_y], [s_y, s_x]]]``. Minimise
``xᵀ M x``, ``M = Σ_k L_kᵀ W_k L_k``, under ``x₄² + x₅² = 1`` (eq. 16) with a Lagrange multiplier:
``(M + λW) x = 0``, ``W = diag(0, 0, 0, 1, 1)``. Eliminating ``(b, ℓ_x, ℓ_y)`` by the Schur
complement, ``det(M + λW) = det(A) · (λ² + tr(S) λ + det(S))`` (eq. 18): a quadratic in λ,
solved exactly (its roots are always real: S is symmetric); each root's null vector is a
candidate and the one of least cost is kept. The
sign ambiguity of the null vector is resolved so that ``b > 0``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from odom_laser_calib.config import EstimatorConfig
from odom_laser_calib.core.noise import SampleNoise
from odom_laser_calib.core.odometry import arc_factors, compose_segments
from odom_laser_calib.core.samples import MotionSamples
from odom_laser_calib.errors import (
    NoTranslationError,
    SingleCurvatureError,
    SingularLinearStepError,
    SpinOnlyError,
    StraightOnlyError,
)

#: Wheel-space direction within this angle [rad] of (1, 1) is "straight", of (−1, 1) "in place".
_DIRECTION_TOL_RAD = 0.1
#: Step 2's (b, ℓ_x, ℓ_y) block with a larger normalised condition number is singular.
_MAX_STEP2_CONDITION = 1.0e10


@dataclass(frozen=True)
class ClosedFormSolution:
    """``params`` = (r_L, r_R, b, ℓ_x, ℓ_y, ℓ_θ) [m, m, m, m, m, rad]; the step diagnostics."""

    params: NDArray[np.float64]
    j21: float
    j22: float
    linear_condition: float
    step2_cost: float
    #: (N, 3) robot motion of every sample (inliers or not) under ``params``: ``(b c_k, θ_k)``.
    robot_motion: NDArray[np.float64]


def solve_linear_step(samples: MotionSamples, weight_theta: NDArray[np.float64], *,
                      config: EstimatorConfig) -> tuple[float, float, float]:
    """Step 1, eq. (9): ``(J21, J22, condition)`` by weighted least squares on the rotations.

    Raises a DegenerateDataError naming what is missing when the wheel motions span a single
    direction in (Φ_L, Φ_R): straight only, in place only, or one curvature.
    """
    phi = samples.wheel_totals_rad
    a = phi * np.sqrt(weight_theta)[:, None]
    normal = a.T @ a
    evals, evecs = np.linalg.eigh(normal)
    if not np.isfinite(evals).all() or evals[1] <= 0.0:
        raise SingularLinearStepError('The wheels never turned in any sample.')
    condition = float(np.sqrt(evals[1] / evals[0])) if evals[0] > 0.0 else float('inf')
    if condition > config.max_linear_condition:
        _raise_single_direction(evecs[:, 1], condition)
    rhs = a.T @ (samples.laser_motion[:, 2] * np.sqrt(weight_theta))
    j21, j22 = np.linalg.solve(normal, rhs)
    return float(j21), float(j22), condition


def _raise_single_direction(direction: NDArray[np.float64], condition: float) -> None:
    psi = float(np.arctan2(direction[1], direction[0]) % np.pi)
    what = f'(linear step condition {condition:.3g})'
    if abs(psi - np.pi / 4) < _DIRECTION_TOL_RAD:
        raise StraightOnlyError(f'All motions were straight lines {what}.')
    if abs(psi - 3 * np.pi / 4) < _DIRECTION_TOL_RAD:
        raise SpinOnlyError(f'All motions were turns in place {what}.')
    ratio = np.tan(psi)
    raise SingleCurvatureError(
        f'All motions had the same right/left wheel rotation ratio {ratio:.3f} {what}.')


def unit_translations(samples: MotionSamples, j21: float, j22: float) -> NDArray[np.float64]:
    """``(N, 3)``: robot motion per unit wheel base, ``(c_x, c_y, θ)``, given J21 and J22."""
    dl, dr = samples.steps[:, 0], samples.steps[:, 1]
    dth = j21 * dl + j22 * dr
    ds_per_b = 0.5 * (j22 * dr - j21 * dl)
    sinc, cosc = arc_factors(dth)
    return compose_segments(np.stack([ds_per_b * sinc, ds_per_b * cosc, dth], axis=-1),
                            samples.offsets)


def _step2_matrix(c: NDArray, sm: NDArray, w00: NDArray, w01: NDArray,
                  w11: NDArray) -> NDArray[np.float64]:
    """``M = Σ_k L_kᵀ W_k L_k`` (5×5), eq. (15), with ``W_k = [[w00, w01], [w01, w11]]``.

    ``L_k``'s rows are ``[−c_x, 1 − cos θ, sin θ, s_x, −s_y]`` and
    ``[−c_y, −sin θ, 1 − cos θ, s_y, s_x]``.
    """
    ct, st = np.cos(c[:, 2]), np.sin(c[:, 2])
    row0 = np.column_stack([-c[:, 0], 1.0 - ct, st, sm[:, 0], -sm[:, 1]])
    row1 = np.column_stack([-c[:, 1], -st, 1.0 - ct, sm[:, 1], sm[:, 0]])
    a0 = w00[:, None] * row0 + w01[:, None] * row1
    a1 = w01[:, None] * row0 + w11[:, None] * row1
    return row0.T @ a0 + row1.T @ a1


def _rotate_weights(w00: NDArray, w01: NDArray, w11: NDArray, angle_rad: float
                    ) -> tuple[NDArray, NDArray, NDArray]:
    """The entries of ``R W Rᵀ`` for symmetric 2×2 ``W`` and rotation ``R(angle)``."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return (c * c * w00 - 2 * c * s * w01 + s * s * w11,
            c * s * (w00 - w11) + (c * c - s * s) * w01,
            s * s * w00 + 2 * c * s * w01 + c * c * w11)


def solve_constrained(m: NDArray[np.float64]) -> tuple[NDArray[np.float64], float]:
    """Minimise ``xᵀ M x`` s.t. ``x₄² + x₅² = 1`` (eqs. 16–18); returns ``(x, cost)``, b > 0."""
    a, bm, cm = m[:3, :3], m[:3, 3:], m[3:, 3:]
    d = np.sqrt(np.maximum(np.diag(a), np.finfo(float).tiny))
    an = a / np.outer(d, d)
    evals, evecs = np.linalg.eigh(an)
    if evals[0] <= evals[2] / _MAX_STEP2_CONDITION:
        weak = np.abs(evecs[:, 0])
        if weak[0] >= max(weak[1], weak[2]):
            raise NoTranslationError('The wheel base is unobservable: no sample translates.')
        raise StraightOnlyError('The laser position is unobservable: no sample rotates.')
    a_inv_b = np.linalg.solve(a, bm)
    schur = cm - bm.T @ a_inv_b
    schur = 0.5 * (schur + schur.T)
    # λ² + tr(S) λ + det(S) = 0. S is symmetric, so the discriminant tr² − 4 det equals
    # (s₀₀ − s₁₁)² + 4 s₀₁² ≥ 0: both roots are real (no "no real root" case exists).
    tr = schur[0, 0] + schur[1, 1]
    root_disc = np.hypot(schur[0, 0] - schur[1, 1], 2.0 * schur[0, 1])
    best: tuple[NDArray[np.float64], float] | None = None
    for lam in ((-tr + root_disc) / 2.0, (-tr - root_disc) / 2.0):
        x2 = _null_vector(schur + lam * np.eye(2))
        x = np.concatenate([-a_inv_b @ x2, x2])
        cost = float(x @ m @ x)
        if best is None or cost < best[1]:
            best = (x, cost)
    x, cost = best
    if x[0] < 0.0:
        x = -x
    return x, cost


def _null_vector(s: NDArray[np.float64]) -> NDArray[np.float64]:
    """Unit vector of the 2×2 (numerically) singular symmetric matrix's null space."""
    _, vecs = np.linalg.eigh(s)
    v = vecs[:, 0]
    return v / np.linalg.norm(v)


def solve_closed_form(samples: MotionSamples, noise: SampleNoise, inliers: NDArray[np.bool_],
                      *, config: EstimatorConfig, rotate_weights: bool = True
                      ) -> ClosedFormSolution:
    """Both steps over the ``inliers`` (the others get zero weight), weighted by each sample's
    laser-motion noise.

    With ``rotate_weights``, step 2 is solved twice: first with the translation weights in the
    laser frame, then with them rotated by the first estimate of ℓ_θ, since the residual of
    ``L_k x`` is ``R(ℓ_θ) ε`` (the outlier rounds, which only rank samples, skip this).
    """
    mask = inliers.astype(float)
    j21, j22, condition = solve_linear_step(samples, mask / noise.var_theta, config=config)
    c = unit_translations(samples, j21, j22)
    w = (noise.info_xy[:, 0, 0] * mask, noise.info_xy[:, 0, 1] * mask,
         noise.info_xy[:, 1, 1] * mask)
    x, cost = solve_constrained(_step2_matrix(c, samples.laser_motion, *w))
    if rotate_weights:
        w = _rotate_weights(*w, float(np.arctan2(x[4], x[3])))
        x, cost = solve_constrained(_step2_matrix(c, samples.laser_motion, *w))
    b = float(x[0])
    params = np.array([-j21 * b, j22 * b, b, x[1], x[2], np.arctan2(x[4], x[3])])
    robot = np.column_stack([b * c[:, 0], b * c[:, 1], c[:, 2]])
    return ClosedFormSolution(params, j21, j22, condition, cost, robot)

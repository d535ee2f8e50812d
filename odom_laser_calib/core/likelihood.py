"""The measurement model and its likelihood (Censi et al. 2013, Sec. III and VI).

Parameters are ``p = (r_L [m], r_R [m], b [m], ℓ_x [m], ℓ_y [m], ℓ_θ [rad])``. Sample k predicts
the laser motion ``s_k(p) = ⊖ℓ ⊕ r_k(r_L, r_R, b) ⊕ ℓ`` (eq. 2), with ``r_k`` the composition of
the exact arcs of its wheel sub-steps. The measured motion is ``s_k(p) + ε_k``,
``ε_k ~ N(0, Σ_k)``. This module gives the residuals, their exact analytic Jacobian
(forward mode through the sub-steps; the tests check it against complex-step
differentiation), the Fisher information ``Σ_k J_kᵀ Σ_k⁻¹ J_k`` whose
inverse is the Cramér–Rao bound (Sec. VI), and the maximum-likelihood refinement.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from odom_laser_calib.core import se2
from odom_laser_calib.core.noise import SampleNoise
from odom_laser_calib.core.odometry import (
    arc_factor_derivatives,
    arc_factors,
    arc_motion,
    compose_segments,
    segment_exclusive_cumsum,
)
from odom_laser_calib.core.samples import MotionSamples

PARAM_NAMES: tuple[str, ...] = ('wheel_radius_left', 'wheel_radius_right', 'wheel_base',
                                'laser_x', 'laser_y', 'laser_yaw')
PARAM_UNITS: tuple[str, ...] = ('m', 'm', 'm', 'm', 'm', 'rad')
N_PARAMS = 6


def predict_robot_motion(params: NDArray, samples: MotionSamples) -> NDArray:
    """``(N, 3)`` robot motion of every sample, from its wheel sub-steps (eq. 4 integrated)."""
    arcs = arc_motion(samples.steps[:, 0], samples.steps[:, 1], radius_left_m=params[0],
                      radius_right_m=params[1], wheel_base_m=params[2])
    return compose_segments(arcs, samples.offsets)


def predict_laser_motion(params: NDArray, samples: MotionSamples) -> NDArray:
    """``(N, 3)`` predicted laser motion ``⊖ℓ ⊕ r_k ⊕ ℓ`` (eq. 2); complex params allowed."""
    return se2.conjugate(params[3:6], predict_robot_motion(params, samples))


def residuals(params: NDArray, samples: MotionSamples,
              robot_motion: NDArray | None = None) -> NDArray[np.float64]:
    """``(N, 3)`` measured minus predicted laser motion, angle wrapped to [−π, π).

    ``robot_motion`` (N, 3), when the caller has it for ``params``, saves the integration.
    """
    p = np.asarray(params, dtype=float)
    robot = predict_robot_motion(p, samples) if robot_motion is None else robot_motion
    e = samples.laser_motion - se2.conjugate(p[3:6], robot)
    e[:, 2] = se2.wrap_angle(e[:, 2])
    return e


def robot_motion_jacobian(params: NDArray, samples: MotionSamples
                          ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Robot motions ``(N, 3)`` and their exact derivatives ``(N, 3, 3)`` w.r.t. (r_L, r_R, b).

    Forward-mode through the sub-steps: with ``Δθ_j = (r_R Δφ_R − r_L Δφ_L)/b``,
    ``ds_j = (r_L Δφ_L + r_R Δφ_R)/2``, ``t_j = ds_j (A(Δθ_j), B(Δθ_j))`` and ``H_j`` the heading
    before step j, ``∂T/∂p = Σ_j R(H_j) (∂t_j/∂p + ∂H_j/∂p · t_j^⊥)``, ``t^⊥ = (−t_y, t_x)``.
    """
    r_l, r_r, b = (float(v) for v in params[:3])
    dl, dr = samples.steps[:, 0], samples.steps[:, 1]
    dth = (r_r * dr - r_l * dl) / b
    ds = 0.5 * (r_l * dl + r_r * dr)
    a, bb = arc_factors(dth)
    da, dbb = arc_factor_derivatives(dth)
    d_dth = np.stack([-dl / b, dr / b, -dth / b], axis=-1)          # (M, 3)
    d_ds = np.stack([0.5 * dl, 0.5 * dr, np.zeros_like(dl)], axis=-1)
    tx, ty = ds * a, ds * bb
    d_tx = d_ds * a[:, None] + (ds * da)[:, None] * d_dth
    d_ty = d_ds * bb[:, None] + (ds * dbb)[:, None] * d_dth
    heading = segment_exclusive_cumsum(dth, samples.offsets)
    d_heading = segment_exclusive_cumsum(d_dth, samples.offsets)
    c, s = np.cos(heading)[:, None], np.sin(heading)[:, None]
    gx, gy = d_tx - d_heading * ty[:, None], d_ty + d_heading * tx[:, None]
    starts = samples.offsets[:-1]
    robot = np.stack([np.add.reduceat(c[:, 0] * tx - s[:, 0] * ty, starts),
                      np.add.reduceat(s[:, 0] * tx + c[:, 0] * ty, starts),
                      np.add.reduceat(dth, starts)], axis=-1)
    jac = np.stack([np.add.reduceat(c * gx - s * gy, starts, axis=0),
                    np.add.reduceat(s * gx + c * gy, starts, axis=0),
                    np.add.reduceat(d_dth, starts, axis=0)], axis=1)
    return robot, jac


def jacobian(params: NDArray, samples: MotionSamples) -> NDArray[np.float64]:
    """``(N, 3, 6)`` exact ∂s_k/∂p, chaining the robot-motion Jacobian through eq. (2).

    With ``s_t = R(−ℓ_θ)(r_t + R(r_θ) ℓ_t − ℓ_t)`` and ``s_θ = r_θ``:
    ``∂s_t/∂r_t = R(−ℓ_θ)``, ``∂s_t/∂r_θ = R(−ℓ_θ) R(r_θ) ℓ_t^⊥``,
    ``∂s_t/∂ℓ_t = R(−ℓ_θ)(R(r_θ) − I)`` and ``∂s_t/∂ℓ_θ = −s_t^⊥``.
    """
    p = np.asarray(params, dtype=float)
    robot, d_robot = robot_motion_jacobian(p, samples)
    lx, ly, lth = p[3:6]
    cl, sl = np.cos(lth), np.sin(lth)
    rot_inv = np.array([[cl, sl], [-sl, cl]])                        # R(−ℓ_θ)
    cr, sr = np.cos(robot[:, 2]), np.sin(robot[:, 2])
    n = robot.shape[0]
    rot_l_perp = np.stack([-(sr * lx + cr * ly), cr * lx - sr * ly], axis=-1)  # R(r_θ) ℓ_t^⊥
    dst_dth = rot_l_perp @ rot_inv.T                                 # ∂s_t/∂r_θ, (N, 2)
    out = np.empty((n, 3, N_PARAMS))
    # ∂s/∂(r_L, r_R, b) = ∂s/∂r · ∂r/∂(r_L, r_R, b), written out (batched 3×3 products are slow).
    out[:, 0, :3] = cl * d_robot[:, 0] + sl * d_robot[:, 1] + dst_dth[:, 0, None] * d_robot[:, 2]
    out[:, 1, :3] = -sl * d_robot[:, 0] + cl * d_robot[:, 1] + dst_dth[:, 1, None] * d_robot[:, 2]
    out[:, 2, :3] = d_robot[:, 2]
    # ∂s_t/∂ℓ_t = R(−ℓ_θ)(R(r_θ) − I), entry by entry.
    a, b = cl * (cr - 1.0) + sl * sr, sl * (cr - 1.0) - cl * sr
    out[:, 0, 3], out[:, 0, 4], out[:, 1, 3], out[:, 1, 4] = a, b, -b, a
    s_t = se2.conjugate(p[3:6], robot)[:, :2]
    out[:, 0, 5], out[:, 1, 5] = s_t[:, 1], -s_t[:, 0]
    out[:, 2, 3:6] = 0.0
    return out


#: Fewest pairs of consecutive samples for the correlation of their residuals.
MIN_CHAIN_PAIRS = 20
#: The estimated correlation is shrunk by n / (n + this) over n pairs: with few pairs it is
#: noisy (each entry ±1/√n), and a noisy correlation makes σ noisy, too small as often as not.
CHAIN_SHRINKAGE_PAIRS = 100


def chain_covariance(jw: NDArray[np.float64], ew: NDArray[np.float64],
                     chained: NDArray[np.bool_]) -> NDArray[np.float64]:
    """The covariance of the estimate when consecutive samples' errors are correlated.

    Consecutive keyframe intervals share a scan, so the scan-matching errors of samples k − 1
    and k are correlated (about −0.3 per component here: the shared scan's error enters one
    as the end and the other as the start). The estimators weight samples as independent;
    their covariance is then the sandwich ``F⁻¹ M F⁻¹`` (Huber–White with one lag, as in
    Newey–West): ``F = Σ_k J̃_kᵀ J̃_k`` (the Fisher information of eq. 25, ``J̃`` whitened
    Jacobians ``(N, 3, P)``, zero outside the inliers) and
    ``M = F + Σ_pairs (J̃_{k−1}ᵀ R J̃_k + J̃_kᵀ Rᵀ J̃_{k−1})``, R the 3×3 cross-correlation of
    the whitened residuals ``ew`` (N, 3) of the pairs (``chained[k]``: sample k continues
    k − 1, both inliers), shrunk towards 0 when the pairs are few. For a scale, errors telescope and F⁻¹ is pessimistic; for a time
    offset, seen in differences of consecutive samples, optimistic. Without enough pairs,
    ``F⁻¹``.

    No parameter's variance is reported below its heteroscedasticity-consistent one (the
    same sandwich with each sample's own score ``g_k = J̃_kᵀ ẽ_k`` in the meat, and its lag
    one, Newey–West): errors that grow with the motion (stamps that jitter, scans paired with
    a neighbouring odometry message) weigh most on the samples that inform the wheel base
    most, which the common noise level does not see. Where it is larger, the row and column
    are scaled up to it (:func:`_at_least_consistent`). Raises numpy.linalg.LinAlgError when
    F is singular.
    """
    p = jw.shape[2]
    flat = jw.reshape(-1, p)
    fisher = flat.T @ flat
    f_inv = np.linalg.inv(fisher)
    k = np.flatnonzero(chained)
    used = np.any(jw != 0.0, axis=(1, 2))
    rms = np.sqrt(np.mean(ew[used] ** 2, axis=0))
    e = ew / np.maximum(rms, 1e-300)
    covariance = f_inv
    if k.size >= MIN_CHAIN_PAIRS:
        r = e[k - 1].T @ e[k] / (k.size + CHAIN_SHRINKAGE_PAIRS)   # 3×3 lag-1, shrunk
        cross = np.einsum('nip,ij,njq->pq', jw[k - 1], r, jw[k])
        for _ in range(4):
            meat = fisher + cross + cross.T
            if np.linalg.eigvalsh(0.5 * (meat + meat.T))[0] > 0.0:
                covariance = f_inv @ meat @ f_inv
                break
            cross = 0.5 * cross  # an estimated R beyond what a chain allows: shrink it
    return _at_least_consistent(covariance, f_inv, jw, e, k)


def _at_least_consistent(covariance: NDArray[np.float64], f_inv: NDArray[np.float64],
                         jw: NDArray[np.float64], e: NDArray[np.float64],
                         chained: NDArray[np.intp]) -> NDArray[np.float64]:
    """``covariance`` with each row and column scaled so that no variance is below the
    heteroscedasticity-consistent sandwich ``F⁻¹ (Σ g_k g_kᵀ + Σ_pairs g_{k−1} g_kᵀ + g_k
    g_{k−1}ᵀ) F⁻¹``, ``g_k = J̃_kᵀ e_k`` (``chained``: the indices k of the pairs), ``e`` the
    whitened residuals at unit RMS per component over the samples used: it weighs how the
    errors are spread over the samples, not their level (the callers scale that)."""
    g = np.einsum('nip,ni->np', jw, e)
    meat = g.T @ g + g[chained - 1].T @ g[chained] + g[chained].T @ g[chained - 1]
    consistent = np.diag(f_inv @ meat @ f_inv)
    scale = np.sqrt(np.maximum(1.0, consistent / np.maximum(np.diag(covariance), 1e-300)))
    return covariance * np.outer(scale, scale)


#: ``Refinement.status`` (and ``CalibrationResult.refinement``) when it converged.
REFINEMENT_CONVERGED = 'converged'
#: Most residual evaluations the refinement may take; from the closed form it converges in 3–5.
REFINE_MAX_EVALUATIONS = 50


@dataclass(frozen=True)
class Refinement:
    """The outcome of :func:`refine_maximum_likelihood`: the parameters where it stopped
    (6,), whether it converged (scipy's ``success``, a status > 0 — status 0 is ``max_nfev``
    reached — and a finite cost), scipy's message, its evaluations and the cost
    ``½ Σ_k ε_kᵀ Σ_k⁻¹ ε_k`` [-] there."""

    params: NDArray[np.float64]
    converged: bool
    message: str
    evaluations: int
    cost: float

    @property
    def status(self) -> str:
        """``'converged'`` or ``'not converged: <why>'``, as the result and the report say it."""
        return REFINEMENT_CONVERGED if self.converged else f'not converged: {self.message}'


def refine_maximum_likelihood(params0: NDArray, samples: MotionSamples, noise: SampleNoise, *,
                              max_evaluations: int = REFINE_MAX_EVALUATIONS) -> Refinement:
    """Levenberg–Marquardt on ``Σ_k ε_kᵀ Σ_k⁻¹ ε_k`` from the closed form.

    At the optimum the estimate attains the Cramér–Rao bound asymptotically (Sec. VI). The
    caller decides what a refinement that has not converged is worth (the estimator keeps the
    closed form then).
    """
    def fun(p: NDArray) -> NDArray:
        return noise.whiten(residuals(p, samples)).ravel()

    def jac(p: NDArray) -> NDArray:
        return -noise.whiten(jacobian(p, samples)).reshape(-1, N_PARAMS)

    p0 = np.asarray(params0, dtype=float)
    scale = np.maximum(np.abs(p0), 1e-3)
    sol = least_squares(fun, p0, jac=jac, method='lm', x_scale=scale, xtol=1e-10, ftol=1e-12,
                        gtol=1e-12, max_nfev=max_evaluations)
    x = np.asarray(sol.x, dtype=float)
    cost = float(sol.cost)
    finite = bool(np.isfinite(cost) and np.all(np.isfinite(x)))
    message = str(sol.message) if finite else \
        f'the cost or the parameters are not finite (cost {cost}); scipy: {sol.message}'
    return Refinement(params=x, converged=bool(sol.success) and sol.status > 0 and finite,
                      message=message, evaluations=int(sol.nfev), cost=cost)

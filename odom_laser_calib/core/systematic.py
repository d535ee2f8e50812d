"""The scan matcher's systematic error (its floor) in the covariance of the estimate.

The Cramér–Rao bound of :mod:`~odom_laser_calib.core.likelihood` (Censi et al. 2013, Sec. VI)
covers the random error of the laser motions, which averages out: σ shrinks as 1/√N. A bias
that all samples share does not, and after hours of driving it exceeds σ. It is modelled as
an unknown constant: the measured laser motion of sample k is ``s_k(p) + D_k β + ε_k``, with
``D_k`` (3, Q) known for each sample and ``β`` (Q,) unknown, a priori ``N(0, diag(σ_β²))``,
σ_β the floor measured against the simulator's truth (``benchmarks/matching_floor.py``):

- ``β_0..2``: a constant error of x [m], y [m] and θ [rad] per sample (``D_k`` = I);
- ``β_3, β_4``: a scale and a turn of the sample's translation t_k [-]
  (``D_k t-rows = [t_k, t_k^⊥]``, ``t^⊥ = (−t_y, t_x)``), e.g. a matcher that stops short;
- ``β_5``: a scale of the sample's rotation θ_k [-];
- ``β_6, β_7``: an error of x and y in proportion to the sample's rotation [m/rad]
  (``D_k t-rows = θ_k I``), as a lever arm would give: it moves the laser position.

The weighted least-squares estimate (eq. 25 minimised, as the refinement does; the closed
form is close to it, its larger sensitivities within a few percent) moves by ``Δp = A β``, ``A = (J̃ᵀJ̃)⁻¹ J̃ᵀ D̃``, the tilde whitening by the
samples' noise ``U_k`` (zero outside the inliers), for any β: ``A`` is an average over the
samples and does not shrink with N. Over the prior, ``Cov(Δp) = A Σ_β Aᵀ``, independent of the
random error, so it adds to the covariance: :func:`systematic_covariance`. ``A`` does not
depend on the scale of the noise (a χ²/dof scaling of given covariances leaves it alone).

With a time offset δ as a seventh unknown, the same call with the (N, 3, 7) whitened
Jacobian of (p, δ) gives the 7×7 addition (``core.time_offset.joint_covariance``, after its
χ²/dof scaling; ``CalibrationResult.matching_floor`` is the floor the estimator used)::

    jw = noise.whiten(j) * inliers[:, None, None]          # j: (N, 3, 7), as there
    covariance = covariance + systematic_covariance(jw, noise, moved.laser_motion,
                                                    result.matching_floor)
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from odom_laser_calib.config import EstimatorConfig
from odom_laser_calib.core.noise import SampleNoise

#: The bias terms, in the order of β: constant x, y, θ; translation scale and turn; rotation
#: scale; x and y per rotation.
BIAS_TERMS: tuple[str, ...] = ('x', 'y', 'theta', 'translation_scale', 'translation_turn',
                               'rotation_scale', 'x_per_rotation', 'y_per_rotation')


@dataclass(frozen=True)
class MatchingFloor:
    """Prior 1σ of a bias common to all samples' laser motions (see the module docstring):
    constant per sample along x and y [m] and θ [rad]; in proportion to the sample's motion,
    of its translation (a scale and a turn, each) [-] and of its rotation [-]; of x and y in
    proportion to its rotation [m/rad]. Zero: none."""

    translation_m: float = 0.0
    rotation_rad: float = 0.0
    translation_fraction: float = 0.0
    rotation_fraction: float = 0.0
    translation_per_rotation_m_rad: float = 0.0

    @staticmethod
    def of(config: EstimatorConfig) -> 'MatchingFloor':
        """The floor the estimator's settings give (``EstimatorConfig.matching_floor_*``)."""
        return MatchingFloor(config.matching_floor_translation_m,
                             config.matching_floor_rotation_rad,
                             config.matching_floor_translation_fraction,
                             config.matching_floor_rotation_fraction,
                             config.matching_floor_translation_per_rotation_m_rad)

    def prior_std(self) -> NDArray[np.float64]:
        """σ_β (8,), in the order of :data:`BIAS_TERMS`."""
        return np.array([self.translation_m, self.translation_m, self.rotation_rad,
                         self.translation_fraction, self.translation_fraction,
                         self.rotation_fraction, self.translation_per_rotation_m_rad,
                         self.translation_per_rotation_m_rad], dtype=float)

    @property
    def enabled(self) -> bool:
        return bool(np.any(self.prior_std() > 0.0))


def bias_design(laser_motion: NDArray[np.float64]) -> NDArray[np.float64]:
    """``D`` (N, 3, 8): how each term of β (:data:`BIAS_TERMS`) moves each sample's laser
    motion ``(x [m], y [m], θ [rad])`` (N, 3)."""
    s = np.asarray(laser_motion, dtype=float)
    d = np.zeros((s.shape[0], 3, len(BIAS_TERMS)))
    d[:, 0, 0] = d[:, 1, 1] = d[:, 2, 2] = 1.0
    d[:, 0, 3], d[:, 1, 3] = s[:, 0], s[:, 1]
    d[:, 0, 4], d[:, 1, 4] = -s[:, 1], s[:, 0]
    d[:, 2, 5] = s[:, 2]
    d[:, 0, 6] = d[:, 1, 7] = s[:, 2]
    return d


def bias_sensitivity(jw: NDArray[np.float64], dw: NDArray[np.float64]) -> NDArray[np.float64]:
    """``A = (J̃ᵀJ̃)⁻¹ J̃ᵀ D̃`` (P, Q): the move of the weighted least-squares estimate per unit
    of a bias common to the samples, from the whitened Jacobian ``jw`` (N, 3, P) and the
    whitened bias design ``dw`` (N, 3, Q), both zero outside the samples used. Raises
    numpy.linalg.LinAlgError when ``J̃ᵀJ̃`` is singular."""
    p, q = jw.shape[2], dw.shape[2]
    flat_j, flat_d = jw.reshape(-1, p), dw.reshape(-1, q)
    return np.linalg.solve(flat_j.T @ flat_j, flat_j.T @ flat_d)


def systematic_covariance(jw: NDArray[np.float64], noise: SampleNoise,
                          laser_motion: NDArray[np.float64], floor: MatchingFloor, *,
                          inliers: NDArray[np.bool_] | None = None) -> NDArray[np.float64]:
    """``A Σ_β Aᵀ`` (P, P): the covariance the matcher's floor adds to the estimate.

    ``jw`` (N, 3, P) is the whitened Jacobian of the estimate's unknowns (six, or seven with
    a time offset), zero outside the inliers (or give ``inliers`` (N,)); ``noise`` whitens the
    bias design as it whitened ``jw``; ``laser_motion`` (N, 3) the samples' measured motions
    (``MotionSamples.laser_motion``). Zero when the floor is off. Raises
    numpy.linalg.LinAlgError when ``J̃ᵀJ̃`` is singular.
    """
    p = jw.shape[2]
    std = floor.prior_std()
    if not np.any(std > 0.0):
        return np.zeros((p, p))
    used = np.any(jw != 0.0, axis=(1, 2)) if inliers is None else np.asarray(inliers, bool)
    dw = noise.whiten(bias_design(laser_motion)) * used[:, None, None]
    a = bias_sensitivity(jw * used[:, None, None], dw) * std
    return a @ a.T

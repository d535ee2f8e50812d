"""Per-sample scan-matching noise in the forms the solver steps need, computed once."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True)
class SampleNoise:
    """Noise of N laser motions ``(x [m], y [m], θ [rad])``.

    ``covariance`` (N, 3, 3); ``whitening`` (N, 3, 3) upper-triangular ``U_k`` with
    ``U_kᵀ U_k = Σ_k⁻¹``, so ``U_k ε_k`` is white; ``info_xy`` (N, 2, 2) the inverse of the
    translation block (step 2's weights); ``var_theta`` (N,) the rotation variance (step 1's).
    """

    covariance: NDArray[np.float64]
    whitening: NDArray[np.float64]
    info_xy: NDArray[np.float64]
    var_theta: NDArray[np.float64]
    #: (3,) 1/σ when every sample has the same diagonal noise (fast paths), else None.
    inverse_std: NDArray[np.float64] | None = None

    def __len__(self) -> int:
        return int(self.var_theta.shape[0])

    @staticmethod
    def from_covariance(covariance: ArrayLike) -> 'SampleNoise':
        cov = np.asarray(covariance, dtype=float)
        info = np.linalg.inv(cov)
        return SampleNoise(cov, np.swapaxes(np.linalg.cholesky(info), -1, -2),
                           np.linalg.inv(cov[:, :2, :2]), cov[:, 2, 2].copy())

    @staticmethod
    def diagonal(std: ArrayLike, n: int) -> 'SampleNoise':
        """The same independent (σ_x, σ_y, σ_θ) for all n samples (no matrix inverses)."""
        s = np.asarray(std, dtype=float)
        return SampleNoise(np.broadcast_to(np.diag(s ** 2), (n, 3, 3)),
                           np.broadcast_to(np.diag(1.0 / s), (n, 3, 3)),
                           np.broadcast_to(np.diag(1.0 / s[:2] ** 2), (n, 2, 2)),
                           np.full(n, s[2] ** 2), 1.0 / s)

    def subset(self, mask: NDArray[np.bool_]) -> 'SampleNoise':
        return SampleNoise(self.covariance[mask], self.whitening[mask], self.info_xy[mask],
                           self.var_theta[mask], self.inverse_std)

    def whiten(self, e: NDArray[np.float64]) -> NDArray[np.float64]:
        """``U_k e_k`` for residuals ``e`` (N, 3), or Jacobians ``(N, 3, P)``."""
        if self.inverse_std is not None:
            return e * (self.inverse_std if e.ndim == 2 else self.inverse_std[:, None])
        if e.ndim == 2:
            return np.einsum('nij,nj->ni', self.whitening, e)
        return np.einsum('nij,njk->nik', self.whitening, e)

    def chi2(self, e: NDArray[np.float64]) -> NDArray[np.float64]:
        """``e_kᵀ Σ_k⁻¹ e_k`` for residuals ``e`` (N, 3)."""
        w = self.whiten(e)
        return np.einsum('ni,ni->n', w, w)

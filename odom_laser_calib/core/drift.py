"""Drift of a calibration in ordinary driving: a sequential test against a reference.

Model. The reference calibration ``θ_ref`` (covariance ``C_ref``) linearises the measurement
model of :mod:`~odom_laser_calib.core.likelihood` (eq. 2): for sample k,
``e_k(θ_ref + Δ) ≈ e_k(θ_ref) − J_k Δ``. A block of samples (``block_s`` of data time) gives
its whitened normal equations ``F_n = Σ J̃ᵀJ̃`` and ``g_n = Σ J̃ᵀẽ``: ``g_n = F_n Δ + w_n``,
``Cov(w_n) = M_n`` (``F_n`` plus the lag-one terms of chained samples, as in
:func:`~odom_laser_calib.core.likelihood.chain_covariance`).

Anchor. A Kalman filter for a constant ``Δ`` with the prior ``N(0, C_ref)`` runs over the
blocks. While nothing changes, its innovations ``ν_n = g_n − F_n Δ̂_{n−1}`` are independent
``N(0, S_n)``, ``S_n = M_n + F_n P_{n−1} F_n``: the reference's own uncertainty is in them.

Test. For each parameter k and sign, Page's CUSUM of the log-likelihood ratio of "k moved
by ±μ_k" (innovation mean ``a = ±μ_k F_n e_k``) against "nothing moved",
``l_n = aᵀS⁺ν_n − aᵀS⁺a / 2``, alarms at ``h``. As ``E₀[exp l_n] = 1``, the mean time to a
false alarm of one CUSUM is at least ``e^h`` blocks (Lorden 1971); with 12 CUSUMs and at most
``B = 3600 / block_s`` blocks per hour of driving, ``h = ln(12 B / α)`` keeps false alarms
below ``α`` per hour. What the driving does not determine adds nothing to any CUSUM (``F_n e_k``
is zero there): no false alarm, and :attr:`ParameterDrift.observable` says so.

Estimate. The drift over the last ``window_s`` (or since the change, once found) is
``Δ̂ = (Σ F + Λ₀)⁻¹ Σ g`` with a weak prior ``Λ₀`` (what is not determined stays at the
reference), its covariance the sandwich ``(ΣF + Λ₀)⁻¹ (Σ M) (ΣF + Λ₀)⁻¹``.

The matching floor (:mod:`~odom_laser_calib.core.systematic`). The scan matcher's bias β,
common to all samples, does not average out over hours of blocks: it adds ``G_n β`` to
every block's score, ``G_n = Σ J̃ᵀ D̃`` (D the bias design, β a priori ``N(0, Σ_β)``). The
reference's own share of it is in ``C_ref`` (the estimator adds it; the time offset's joint
covariance, which a reference with an estimated δ carries, does not yet). The monitoring's
share is the reference's only when the driving is alike, which navigation and a calibration
drive are not: it is taken as independent of it (not as cancelling it). So β joins the
anchor's state, ``(Δ, β)`` with the prior ``N(0, diag(C_ref, Σ_β))`` and
``g_n = F_n Δ + G_n β + w_n``: the filter learns the common bias as it learns the
reference's error, and the innovations stay independent ``N(0, S_n)``,
``S_n = M_n + H_n P H_nᵀ``, ``H_n = [F_n, G_n]``, as the CUSUM's false-alarm rate needs
(a bias left out is a constant mean in every innovation once ``P`` has shrunk). The
attribution's covariance of the summed scores and the drift estimate's covariance include it
alike (``+ ΣG Σ_β ΣGᵀ``; ``+ A Σ_β Aᵀ``, ``A = (ΣF + Λ₀)⁻¹ ΣG``).
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray
from scipy.stats import chi2 as chi2_dist

from odom_laser_calib.config import EstimatorConfig, MonitorConfig
from odom_laser_calib.core.likelihood import N_PARAMS, PARAM_NAMES, jacobian, residuals
from odom_laser_calib.core.samples import MotionSample, MotionSamples
from odom_laser_calib.core.systematic import MatchingFloor, bias_design

#: The tests: (parameter index, sign) for each parameter and both directions.
N_TESTS = 2 * N_PARAMS
#: Samples of memory of the running noise level and lag-one correlation [samples].
NOISE_MEMORY_SAMPLES = 500
#: The lag-one correlation is shrunk by n / (n + this) over n pairs (as chain_covariance).
CHAIN_SHRINKAGE_PAIRS = 100
#: Median of χ²₁: a component's σ² from the median of its squared residuals.
MEDIAN_CHI2_1 = 0.45493642311957283
#: The prior of the drift estimate, in design sizes: a parameter the window does not
#: determine stays within this many design sizes of the reference [-].
PRIOR_DESIGN_SIZES = 10.0
#: Eigenvalues of S below this fraction of the largest are a direction the block does not
#: see (pseudo-inverse) [-].
PINV_RCOND = 1e-10
#: Data time going back by more than this restarts the monitor's clock after the last
#: sample [ns] (consecutive samples share their end and start scan).
TIME_BACK_TOLERANCE_NS = 1_000_000_000
#: Another parameter is named as an alternative explanation when the best one explains the
#: data less than this many times better [-].
ALTERNATIVE_LIKELIHOOD_RATIO = 20.0
#: Least-squares rounds of a block's own fit (each drops the samples beyond the χ² cut).
BLOCK_FIT_ROUNDS = 2
#: A block is fitted on its own (for its noise level) from this many samples on: six
#: parameters on fewer would take most of their scatter [samples].
MIN_FIT_SAMPLES = 10
#: The test starts once the noise level rests on this many samples (the reference's level
#: counts as REFERENCE_NOISE_SAMPLES of them) [samples].
NOISE_WARMUP_SAMPLES = 50
#: The reference's noise level weighs as this many samples of the monitor's [samples].
REFERENCE_NOISE_SAMPLES = 50
#: Floors of the per-component noise [m, m, rad].
MIN_NOISE_STD = np.array([1e-5, 1e-5, 1e-6])
#: The outlier gate stays within this many times the reference's noise level (when it has
#: one): samples that do not fit at all (another robot's reference: radii ×2) must not teach
#: the running level that they are normal and then pass as evidence of a drift [-].
MAX_NOISE_RATIO = 10.0


def alarm_threshold(config: MonitorConfig) -> float:
    """``h = ln(N_TESTS · B / α)``, ``B = 3600 / block_s`` blocks per hour (see module)."""
    blocks_per_hour = 3600.0 / config.block_s
    return math.log(N_TESTS * blocks_per_hour / config.false_alarms_per_hour)


def design_sizes(reference_params: NDArray[np.float64], config: MonitorConfig
                 ) -> NDArray[np.float64]:
    """``μ_k``: the change each test is tuned to, in the parameters' units (m, m, m, m, m, rad)."""
    p = np.asarray(reference_params, dtype=float)
    return np.array([config.detect_radius_fraction * abs(p[0]),
                     config.detect_radius_fraction * abs(p[1]),
                     config.detect_base_fraction * abs(p[2]),
                     config.detect_position_m, config.detect_position_m,
                     config.detect_yaw_rad])


@dataclass(frozen=True)
class Reference:
    """The calibration the monitor compares with: the six parameters (PARAM_NAMES order,
    m and rad), their covariance, the noise level it found (σ_x [m], σ_y [m], σ_θ [rad]; None
    if unknown), the time offset [s], where it came from and when it was made."""

    params: NDArray[np.float64]
    covariance: NDArray[np.float64]
    noise_std: tuple[float, float, float] | None = None
    time_offset_s: float = 0.0
    source: str = ''
    #: When the reference was made (ISO 8601 date or time, '' if unknown).
    made: str = ''
    save_id: str = ''


@dataclass(frozen=True)
class Alarm:
    """A CUSUM crossed its threshold: parameter ``index`` moved in direction ``sign``; the
    change began about ``since_ns`` (the CUSUM last left zero) and was found at
    ``detected_ns`` (data time), with the drift estimated then."""

    index: int
    sign: int
    since_ns: int
    detected_ns: int
    change: float
    std: float
    #: Parameters that would explain the data nearly as well (likelihood ratio below
    #: :data:`ALTERNATIVE_LIKELIHOOD_RATIO`): the driving cannot tell them apart.
    alternatives: tuple[str, ...] = ()

    @property
    def name(self) -> str:
        return PARAM_NAMES[self.index]


@dataclass(frozen=True)
class ParameterDrift:
    """One parameter now: the drift from the reference (unit of the parameter), its σ over
    the window, ``z`` against the reference (its σ included), whether the driving determines
    it (σ at most the design size), the CUSUM statistics of both signs over ``h`` and the
    alarm, if any."""

    name: str
    reference: float
    change: float
    std: float
    z: float
    observable: bool
    design_size: float
    cusum_fraction: tuple[float, float]
    alarm: Alarm | None


@dataclass(frozen=True)
class DriftState:
    """The monitor's state after the last block (``stamp_ns``, data time)."""

    stamp_ns: int
    blocks: int
    samples: int
    outliers: int
    #: Outliers among the samples of the window [-].
    window_outlier_fraction: float
    #: Data time the drift estimate covers [s].
    window_s: float
    parameters: tuple[ParameterDrift, ...]
    #: The six drift values and their covariance (PARAM_NAMES order).
    change: NDArray[np.float64]
    covariance: NDArray[np.float64]
    threshold: float
    noise_std: tuple[float, float, float]

    @property
    def alarms(self) -> list[Alarm]:
        return [p.alarm for p in self.parameters if p.alarm is not None]


@dataclass
class _Block:
    end_ns: int
    n_samples: int
    n_outliers: int
    duration_s: float
    fisher: NDArray[np.float64]
    score: NDArray[np.float64]
    meat: NDArray[np.float64]
    #: ``G_n Σ_β^½`` (6, Q): the score's move per prior σ of each matching-floor term.
    bias: NDArray[np.float64]


@dataclass
class _Cusum:
    value: float = 0.0
    since_ns: int = 0


def _pinv_psd(s: NDArray[np.float64]) -> NDArray[np.float64]:
    """Pseudo-inverse of a symmetric positive semi-definite matrix."""
    w, v = np.linalg.eigh(0.5 * (s + s.T))
    keep = w > PINV_RCOND * max(float(w[-1]), 0.0)
    if not np.any(keep):
        return np.zeros_like(s)
    vk = v[:, keep]
    return (vk / w[keep]) @ vk.T


def _median_var(e: NDArray[np.float64], *, dof_share: float) -> NDArray[np.float64]:
    """Per-component σ² of residuals ``e`` (N, 3) from their median square (robust to a
    few outliers), times ``dof_share`` for the degrees of freedom a fit took."""
    return np.median(e ** 2, axis=0) / MEDIAN_CHI2_1 * dof_share


def _evidence(blocks: list[_Block], ref_cov: NDArray[np.float64], ramped: list[int]
              ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``u = Hᵀ Σ⁺ y`` and ``V = Hᵀ Σ⁺ H`` of the blocks' summed scores for a shift of the
    six and, for each of ``ramped``, a rate: ``y = (Σ g_n, e_jᵀ Σ τ_n g_n)`` with ``τ_n`` the
    blocks' centred times has the mean ``H (δ, ρ)``, ``H = [[F, F_τ E], [Eᵀ F_τ, Eᵀ F_ττ E]]``
    (``F_τ = Σ τ_n F_n``, ``F_ττ = Σ τ_n² F_n``), and the covariance Σ with
    ``M + F C_ref F`` for the shifts (the rates' parts as their Fisher information), plus the
    matching floor's ``B Bᵀ``, ``B = (Σ G_n, Eᵀ Σ τ_n G_n) Σ_β^½``."""
    f = sum((b.fisher for b in blocks), np.zeros((N_PARAMS, N_PARAMS)))
    m = sum((b.meat for b in blocks), np.zeros((N_PARAMS, N_PARAMS)))
    g = sum((b.score for b in blocks), np.zeros(N_PARAMS))
    n_bias = blocks[0].bias.shape[1] if blocks else 0
    bias = sum((b.bias for b in blocks), np.zeros((N_PARAMS, n_bias)))
    if not ramped:
        sigma_inv = _pinv_psd(m + f @ ref_cov @ f + bias @ bias.T)
        return f @ sigma_inv @ g, f @ sigma_inv @ f
    t = np.array([b.end_ns * 1e-9 - 0.5 * b.duration_s for b in blocks])
    tau = (t - t.mean()) / 3600.0  # hours: the rates per hour, well scaled
    f_t = sum((w * b.fisher for w, b in zip(tau, blocks)), np.zeros((N_PARAMS, N_PARAMS)))
    f_tt = sum((w * w * b.fisher for w, b in zip(tau, blocks)),
               np.zeros((N_PARAMS, N_PARAMS)))
    g_t = sum((w * b.score for w, b in zip(tau, blocks)), np.zeros(N_PARAMS))
    bias_t = sum((w * b.bias for w, b in zip(tau, blocks)), np.zeros_like(bias))
    e = np.eye(N_PARAMS)[:, ramped]
    h = np.block([[f, f_t @ e], [e.T @ f_t, e.T @ f_tt @ e]])
    b_all = np.vstack([bias, e.T @ bias_t])
    sigma = np.block([[m + f @ ref_cov @ f, f_t @ e], [e.T @ f_t, e.T @ f_tt @ e]]) + \
        b_all @ b_all.T
    sigma_inv = _pinv_psd(sigma)
    y = np.concatenate([g, e.T @ g_t])
    return h.T @ sigma_inv @ y, h.T @ sigma_inv @ h


def _gain(u: NDArray[np.float64], v: NDArray[np.float64], free: list[int]) -> float:
    """Twice the log-likelihood gain of the best shift of the ``free`` parameters."""
    if not free:
        return 0.0
    return float(u[free] @ _pinv_psd(v[np.ix_(free, free)]) @ u[free])


def _fit(u: NDArray[np.float64], v: NDArray[np.float64], free: list[int]
         ) -> NDArray[np.float64]:
    """The best shift of the ``free`` parameters (their order)."""
    return _pinv_psd(v[np.ix_(free, free)]) @ u[free]


@dataclass
class DriftMonitor:
    """Feed motion samples in time order (:meth:`add`); read :meth:`state`. Memory is
    bounded: a block's samples are dropped once it closes, ``history_blocks`` are kept.
    ``floor``: the scan matcher's floor in the monitoring's samples (see the module
    docstring; the estimator's default)."""

    reference: Reference
    config: MonitorConfig = field(default_factory=MonitorConfig)
    floor: MatchingFloor = field(default_factory=lambda: MatchingFloor.of(EstimatorConfig()))

    def __post_init__(self) -> None:
        ref = self.reference
        self._theta = np.asarray(ref.params, dtype=float)
        self._mu = design_sizes(self._theta, self.config)
        cov = np.asarray(ref.covariance, dtype=float)
        cov = 0.5 * (cov + cov.T)
        # A reference without a usable covariance: as good as a tenth of a design size.
        floor = np.diag((0.1 * self._mu) ** 2)
        if not np.all(np.isfinite(cov)) or np.linalg.eigvalsh(cov)[0] <= 0.0:
            cov = floor
        self._ref_cov = cov
        self.threshold = alarm_threshold(self.config)
        self._chi2_cut = float(chi2_dist.ppf(self.config.outlier_quantile, 3))
        self._prior_info = np.diag(1.0 / (PRIOR_DESIGN_SIZES * self._mu) ** 2)
        self._floor_std = self.floor.prior_std()
        n_bias = self._floor_std.size
        self._delta = np.zeros(N_PARAMS)          # the filter's Δ̂
        self._bias = np.zeros(n_bias)             # its floor β / σ_β
        self._p = np.zeros((N_PARAMS + n_bias,) * 2)  # and their covariance
        self._p[:N_PARAMS, :N_PARAMS] = cov
        self._p[N_PARAMS:, N_PARAMS:] = np.eye(n_bias)
        self._cusums = [_Cusum() for _ in range(N_TESTS)]
        self._alarms: list[Alarm | None] = [None] * N_PARAMS
        self._pending: list[MotionSample] = []
        self._pending_start_ns: int | None = None
        self._blocks: deque[_Block] = deque(maxlen=self.config.history_blocks)
        noise = ref.noise_std
        self._noise_var = None if noise is None else np.maximum(
            np.asarray(noise, dtype=float), MIN_NOISE_STD) ** 2
        self._gate_cap = None if self._noise_var is None else \
            MAX_NOISE_RATIO * np.sqrt(self._noise_var)
        #: Squared residuals (N, 3) of the last samples, for the noise level; the
        #: reference's level stands for REFERENCE_NOISE_SAMPLES of them.
        self._squares: deque[NDArray[np.float64]] = deque(maxlen=NOISE_MEMORY_SAMPLES)
        if self._noise_var is not None:
            self._squares.extend([self._noise_var * MEDIAN_CHI2_1] * REFERENCE_NOISE_SAMPLES)
        self._lag1 = np.zeros((3, 3))
        self._lag1_pairs = 0.0
        self.n_blocks = self.n_samples = self.n_outliers = 0
        self.n_invalid = self.n_time_jumps = 0
        self._time_shift_ns = 0  # added to the data time after it went back
        self._last_ns = 0
        self._state: DriftState | None = None

    # -- input -----------------------------------------------------------------------------
    def add(self, sample: MotionSample) -> DriftState | None:
        """One motion sample; the new state when it closed a block, else None. A sample
        with non-finite values is counted (:attr:`n_invalid`) and left out; data time that
        goes back (a bag played again) continues after the last sample, so that the
        blocks' times stay in order."""
        if not (np.all(np.isfinite(sample.wheel_steps))
                and np.all(np.isfinite(sample.laser_motion))):
            self.n_invalid += 1
            return None
        start = int(sample.start_ns or 0) + self._time_shift_ns
        if start < self._last_ns - TIME_BACK_TOLERANCE_NS:
            self._time_shift_ns += self._last_ns - start
            start = self._last_ns
            self.n_time_jumps += 1
        end = start + int(round(sample.duration_s * 1e9))
        if self._pending_start_ns is None:
            self._pending_start_ns = start
        self._pending.append(sample)
        self._last_ns = max(self._last_ns, end)
        long_enough = (end - self._pending_start_ns) * 1e-9 >= self.config.block_s
        if long_enough and len(self._pending) >= self.config.min_block_samples:
            return self._close_block(end)
        return None

    def _close_block(self, end_ns: int) -> DriftState:
        samples = MotionSamples.pack(self._pending, validate=False)
        duration = (end_ns - int(self._pending_start_ns or end_ns)) * 1e-9
        self._pending, self._pending_start_ns = [], None
        e = residuals(self._theta, samples)
        jac = jacobian(self._theta, samples)
        e_now = self._block_fit_residuals(e, jac)
        # Outliers by the noise level known before this block (once it is known): a block of
        # bad matches must not widen its own gate.
        known = len(self._squares) >= NOISE_WARMUP_SAMPLES
        before = self._noise_var
        self._update_noise(e_now)
        std = np.sqrt(self._noise_var)
        gate = np.sqrt(before) if known and before is not None else std
        capped = self._gate_cap is not None and bool(np.any(gate > self._gate_cap))
        if capped:
            gate = np.minimum(gate, self._gate_cap)
        chi2 = np.sum((e_now / gate) ** 2, axis=1)
        inlier = chi2 <= self._chi2_cut
        jw = (jac / std[None, :, None]) * inlier[:, None, None]
        ew = (e / std) * inlier[:, None]
        flat = jw.reshape(-1, N_PARAMS)
        fisher = flat.T @ flat
        score = flat.T @ ew.reshape(-1)
        dw = bias_design(samples.laser_motion) * self._floor_std / std[None, :, None]
        bias = flat.T @ dw.reshape(-1, self._floor_std.size)
        chained = samples.continues_previous() & inlier & np.roll(inlier, 1)
        chained[0] = False
        self._update_lag1((e_now / std), chained)
        meat = self._meat(fisher, jw, chained)
        block = _Block(end_ns, len(samples), int(np.count_nonzero(~inlier)), duration,
                       fisher, score, meat, bias)
        self._blocks.append(block)
        self.n_blocks += 1
        self.n_samples += block.n_samples
        self.n_outliers += block.n_outliers
        fits = not capped or \
            block.n_outliers <= self.config.max_outlier_fraction * block.n_samples
        if fits and (len(self._squares) >= NOISE_WARMUP_SAMPLES + block.n_samples or
                     len(self._squares) == NOISE_MEMORY_SAMPLES):
            # Else the noise level is not known well enough yet, or it is beyond the cap and
            # most of the block does not fit the reference at all: no evidence of a drift.
            self._test(block)
        self._state = self._make_state(end_ns)
        return self._state

    def _block_fit_residuals(self, e: NDArray[np.float64], jac: NDArray[np.float64]
                             ) -> NDArray[np.float64]:
        """The residuals at the block's own best fit, once it has :data:`MIN_FIT_SAMPLES`
        (else at the filter's estimate): :data:`BLOCK_FIT_ROUNDS` of least squares on the
        samples within the χ² cut of the last fit, from the filter's estimate (the first
        cut at the block's own scale, the next at the running noise level once known). The noise level and the
        outliers are judged there: at the reference, or at the filter's slowly moving
        estimate, a real change would pass for noise (a laser turned by 2° inflated σ_y
        threefold and hid itself)."""
        delta = self._delta
        if e.shape[0] < MIN_FIT_SAMPLES:
            return e - np.einsum('nij,j->ni', jac, delta)
        known = len(self._squares) >= NOISE_WARMUP_SAMPLES
        for round_ in range(BLOCK_FIT_ROUNDS):
            r = e - np.einsum('nij,j->ni', jac, delta)
            # The first cut is the block's own (median) scale: at the filter's estimate a
            # real change makes every sample look like an outlier of the known level (a
            # 0.5 % radius change is 17 σ_θ on a 0.5 m sample in the simulator).
            own = round_ == 0 or not known
            std = np.sqrt(np.maximum(_median_var(r, dof_share=1.0), MIN_NOISE_STD ** 2)
                          if own else self._noise_var)
            inlier = np.sum((r / std) ** 2, axis=1) <= self._chi2_cut
            jw = (jac / std[None, :, None]) * inlier[:, None, None]
            flat = jw.reshape(-1, N_PARAMS)
            ew = ((e / std) * inlier[:, None]).reshape(-1)
            delta = np.linalg.solve(flat.T @ flat + self._prior_info, flat.T @ ew)
        return e - np.einsum('nij,j->ni', jac, delta)

    def _update_noise(self, e: NDArray[np.float64]) -> None:
        """The noise level σ² per component: the median of the squared residuals of the last
        :data:`NOISE_MEMORY_SAMPLES` samples (each at its block's own fit, the fit's six
        degrees of freedom added back), robust to wheel slip and bad matches as long as they
        are fewer than half of those samples, however they fall into blocks (a slip over
        three of a block's five samples is no level). The reference's noise level starts
        it, as :data:`REFERENCE_NOISE_SAMPLES` samples (navigation's noise is not the
        calibration drive's)."""
        fitted = e.shape[0] >= MIN_FIT_SAMPLES
        dof_share = e.size / max(e.size - N_PARAMS, 1) if fitted else 1.0
        self._squares.extend(e ** 2 * dof_share)
        self._noise_var = np.maximum(np.median(np.asarray(self._squares), axis=0)
                                     / MEDIAN_CHI2_1, MIN_NOISE_STD ** 2)

    def _update_lag1(self, ew: NDArray[np.float64], chained: NDArray[np.bool_]) -> None:
        k = np.flatnonzero(chained)
        if k.size == 0:
            return
        n = float(k.size)
        decay = NOISE_MEMORY_SAMPLES / (NOISE_MEMORY_SAMPLES + n)
        self._lag1 = decay * self._lag1 + ew[k - 1].T @ ew[k]
        self._lag1_pairs = decay * self._lag1_pairs + n

    def _meat(self, fisher: NDArray, jw: NDArray, chained: NDArray[np.bool_]) -> NDArray:
        """``F + C + Cᵀ``, ``C = Σ_pairs J̃_{k−1}ᵀ R J̃_k`` with the running lag-one R."""
        k = np.flatnonzero(chained)
        if k.size == 0 or self._lag1_pairs <= 0.0:
            return fisher
        r = self._lag1 / (self._lag1_pairs + CHAIN_SHRINKAGE_PAIRS)
        cross = np.einsum('nip,ij,njq->pq', jw[k - 1], r, jw[k])
        for _ in range(4):
            meat = fisher + cross + cross.T
            if np.linalg.eigvalsh(0.5 * (meat + meat.T))[0] >= -1e-9 * np.trace(fisher):
                return meat
            cross = 0.5 * cross
        return fisher

    # -- the test --------------------------------------------------------------------------
    def _test(self, block: _Block) -> None:
        f, m = block.fisher, block.meat
        h = np.hstack([f, block.bias])               # the score's mean is H (Δ, β/σ_β)
        nu = block.score - f @ self._delta - block.bias @ self._bias
        s = m + h @ self._p @ h.T
        s_inv = _pinv_psd(s)
        crossed: set[int] = set()
        for k in range(N_PARAMS):
            a = self._mu[k] * f[:, k]
            gain, cost = float(a @ s_inv @ nu), 0.5 * float(a @ s_inv @ a)
            for j, sign in enumerate((1, -1)):
                c = self._cusums[2 * k + j]
                if c.value <= 0.0:
                    c.since_ns = block.end_ns - int(round(block.duration_s * 1e9))
                c.value = max(0.0, c.value + sign * gain - cost)
                if c.value > self.threshold and self._alarms[k] is None:
                    crossed.add(2 * k + j)
        for test in sorted(crossed, key=lambda t: -self._cusums[t].value):
            self._attribute(self._cusums[test].since_ns, block.end_ns)
        # The Kalman update (y = g, R = M): x̂ += P Hᵀ S⁺ ν, P −= P Hᵀ S⁺ H P.
        gain_matrix = self._p @ h.T @ s_inv
        x = np.concatenate([self._delta, self._bias]) + gain_matrix @ nu
        self._delta, self._bias = x[:N_PARAMS], x[N_PARAMS:]
        p = self._p - gain_matrix @ h @ self._p
        self._p = 0.5 * (p + p.T)

    def _attribute(self, since_ns: int, now_ns: int) -> None:
        """A CUSUM crossed: name the parameter whose move, beside those already alarmed,
        explains the blocks since ``since_ns`` best (a CUSUM also grows when a parameter it
        is correlated with moved), if that explanation is itself worth an alarm: twice its
        log-likelihood gain at least ``2 h``. The blocks' summed scores ``g`` have the mean
        ``F δ`` for a shift δ from the reference and the covariance ``M + F C_ref F`` (the
        reference's own error in it), so ``u = F Σ⁺ g`` and ``V = F Σ⁺ F`` give the gain of
        any set of free parameters (:func:`_gain`); a parameter already alarmed may also
        drift on, linearly (:func:`_evidence`: a tyre wearing on must not pass for a second
        change). Not the filter's innovations: the filter absorbs a change block by block,
        which a constant shift does not describe."""
        blocks = [b for b in self._blocks if b.end_ns > since_ns]
        alarmed = [k for k in range(N_PARAMS) if self._alarms[k] is not None]
        u, v = _evidence(blocks, self._ref_cov, alarmed)
        ramps = list(range(N_PARAMS, N_PARAMS + len(alarmed)))
        base = _gain(u, v, alarmed + ramps)
        gains = {k: _gain(u, v, alarmed + ramps + [k]) - base for k in range(N_PARAMS)
                 if self._alarms[k] is None}
        if not gains:
            return
        best = max(gains, key=gains.__getitem__)
        if gains[best] < 2.0 * self.threshold:
            return
        fit = _fit(u, v, alarmed + ramps + [best])
        margin = 2.0 * math.log(ALTERNATIVE_LIKELIHOOD_RATIO)
        others = tuple(PARAM_NAMES[k] for k, gain in gains.items()
                       if k != best and gain >= gains[best] - margin)
        change, cov = self._estimate(since_ns=since_ns)
        self._alarms[best] = Alarm(best, 1 if fit[-1] > 0 else -1, since_ns, now_ns,
                                   float(change[best]), float(np.sqrt(cov[best, best])),
                                   others)

    def _window(self, since_ns: int | None = None) -> list[_Block]:
        """The blocks of the last ``window_s`` of data time (those after ``since_ns``, when
        given)."""
        if not self._blocks:
            return []
        last = self._blocks[-1].end_ns
        begin = last - int(self.config.window_s * 1e9) if since_ns is None else since_ns
        return [b for b in self._blocks if b.end_ns > begin]

    def _estimate(self, *, since_ns: int | None = None
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The drift over the window (or since ``since_ns``) and its covariance: the
        sandwich, plus the matching floor's ``A Σ_β Aᵀ``."""
        blocks = self._window(since_ns)
        f = self._prior_info + sum((b.fisher for b in blocks), np.zeros((N_PARAMS, N_PARAMS)))
        m = self._prior_info + sum((b.meat for b in blocks), np.zeros((N_PARAMS, N_PARAMS)))
        g = sum((b.score for b in blocks), np.zeros(N_PARAMS))
        bias = sum((b.bias for b in blocks), np.zeros((N_PARAMS, self._floor_std.size)))
        f_inv = np.linalg.inv(f)
        a = f_inv @ bias
        cov = f_inv @ m @ f_inv + a @ a.T
        return f_inv @ g, 0.5 * (cov + cov.T)

    def _make_state(self, stamp_ns: int) -> DriftState:
        alarms = [a for a in self._alarms if a is not None]
        since = min(a.since_ns for a in alarms) if alarms else None
        window = self._window()
        if since is not None and window and since > window[0].end_ns:
            window = self._window(since)
        else:
            since = None
        change, cov = self._estimate(since_ns=since)
        std = np.sqrt(np.diag(cov))
        z = change / np.sqrt(np.diag(cov) + np.diag(self._ref_cov))
        n_win = sum(b.n_samples for b in window)
        out_win = sum(b.n_outliers for b in window)
        params = []
        for k, name in enumerate(PARAM_NAMES):
            fractions = (self._cusums[2 * k].value / self.threshold,
                         self._cusums[2 * k + 1].value / self.threshold)
            params.append(ParameterDrift(
                name=name, reference=float(self._theta[k]), change=float(change[k]),
                std=float(std[k]), z=float(z[k]), observable=bool(std[k] <= self._mu[k]),
                design_size=float(self._mu[k]), cusum_fraction=fractions,
                alarm=self._alarms[k]))
        span = sum(b.duration_s for b in window)
        noise = np.sqrt(self._noise_var)
        return DriftState(stamp_ns=stamp_ns, blocks=self.n_blocks, samples=self.n_samples,
                          outliers=self.n_outliers,
                          window_outlier_fraction=out_win / n_win if n_win else 0.0,
                          window_s=span, parameters=tuple(params), change=change,
                          covariance=cov, threshold=self.threshold,
                          noise_std=(float(noise[0]), float(noise[1]), float(noise[2])))

    # -- queries ---------------------------------------------------------------------------
    def state(self) -> DriftState | None:
        """The state after the last closed block (None before the first)."""
        return self._state

    @property
    def pending_samples(self) -> int:
        return len(self._pending)

    def accepted(self) -> Reference:
        """The reference moved by the drift (each parameter the driving determines; the
        others keep the reference's value and σ), with the window's covariance there."""
        state = self._state
        if state is None:
            return self.reference
        seen = np.array([p.observable for p in state.parameters])
        params = self._theta + np.where(seen, state.change, 0.0)
        cov = np.where(np.outer(seen, seen), state.covariance, 0.0)
        cov = cov + np.where(np.outer(~seen, ~seen), self._ref_cov, 0.0)
        return Reference(params=params, covariance=cov, noise_std=state.noise_std,
                         time_offset_s=self.reference.time_offset_s,
                         source=self.reference.source, made=self.reference.made,
                         save_id=self.reference.save_id)

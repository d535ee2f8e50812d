"""Several lasers on one robot: one estimate of the shared wheels and of every laser's pose.

Each laser k gives its own motion samples and, through :func:`calibrate_with_time_offset`,
its own estimate ``z_k = (r_L, r_R, b, ℓ_k)`` with covariance ``C_k`` and its own time offset
δ_k (Censi et al. 2013, Sec. IV–VI, every step per laser: outliers, the gate, the advice).
The wheel rotations are the measured input the paper's model treats as exact (Sec. III) and
the lasers' matching errors are independent, so the lasers' likelihoods multiply and the
joint maximum-likelihood estimate of ``θ = (r_L, r_R, b, ℓ_1, …, ℓ_K)`` is, to first order,
the information-weighted combination (the Cramér–Rao bound of the joint problem, Sec. VI)

    ``P = (Σ_k H_kᵀ C_k⁻¹ H_k)⁻¹``,   ``θ̂ = P Σ_k H_kᵀ C_k⁻¹ z_k``,

with ``H_k`` picking the wheels and ℓ_k out of θ. A laser's pose gains from the others too:
its correlation with the wheels is resolved by their sharper wheels. The relative pose of
two lasers ``ℓ_a⁻¹ ⊕ ℓ_b`` follows with its covariance by first-order propagation.

A laser whose estimate failed, whose result fails the plausibility gate, or whose wheels
disagree with the others' (χ² of the difference over its covariance beyond
``PlausibilityConfig.max_laser_disagreement_chi2``: another robot's topic, a laser mounted
upside down, scans that do not move with this base) is named and left out.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Callable, Sequence

import numpy as np
from numpy.typing import NDArray

from odom_laser_calib.config import PlausibilityConfig
from odom_laser_calib.core import se2
from odom_laser_calib.core.estimator import CalibrationResult, Estimate
from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.core.plausibility import Plausibility
from odom_laser_calib.errors import CalibrationError

WHEEL_NAMES, POSE_NAMES = PARAM_NAMES[:3], PARAM_NAMES[3:]


def _block(k: int) -> list[int]:
    """The indices in θ of the wheels and laser ``k``'s pose (its six parameters)."""
    return [0, 1, 2, 3 + 3 * k, 4 + 3 * k, 5 + 3 * k]


@dataclass(frozen=True)
class LaserOutcome:
    """One laser's own calibration: its ``frame`` (the scans' frame_id), ``topic``, its
    estimate (None when it failed) with the gate's verdict, and ``left_out``: why it is not
    in the joint estimate ('' when it is)."""

    frame: str
    topic: str
    result: CalibrationResult | None
    plausibility: Plausibility | None = None
    left_out: str = ''
    #: χ² of its wheels against the other lasers' joint wheels (3 dof; None: not compared).
    disagreement_chi2: float | None = None
    #: Its scans were mirrored (mounted upside down): its pose is the upright frame's, its
    #: transform adds roll π.
    upside_down: bool = False


@dataclass(frozen=True)
class JointEstimate:
    """θ = (r_L, r_R, b, then x, y, yaw of each laser in ``used``) [m, rad] and its full
    covariance; ``lasers`` every laser's outcome, in input order."""

    lasers: tuple[LaserOutcome, ...]
    used: tuple[str, ...]
    params: NDArray[np.float64]
    covariance: NDArray[np.float64]
    #: The lasers' relative poses matched directly (``pipeline.cross_check.CrossCheck``).
    cross_checks: tuple[Any, ...] = ()

    @property
    def names(self) -> tuple[str, ...]:
        return WHEEL_NAMES + tuple(f'{f}.{n}' for f in self.used for n in POSE_NAMES)

    def outcome(self, frame: str) -> LaserOutcome:
        return next(o for o in self.lasers if o.frame == frame)

    def _index(self, frame: str) -> list[int]:
        return _block(self.used.index(frame))

    def laser_estimate(self, frame: str) -> Estimate:
        """The six parameters (wheels, this laser's pose) and their covariance."""
        i = self._index(frame)
        return Estimate(self.params[i], self.covariance[np.ix_(i, i)])

    def relative_pose(self, a: str, b: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Laser ``b``'s pose in laser ``a``'s frame, ``ℓ_a⁻¹ ⊕ ℓ_b`` (x [m], y [m], yaw
        [rad]), and its 3×3 covariance (the lasers' poses are correlated through the
        wheels)."""
        ia, ib = self._index(a)[3:], self._index(b)[3:]
        la, lb = self.params[ia], self.params[ib]
        rel = se2.compose(se2.inverse(la), lb)
        rel[2] = se2.wrap_angle(rel[2])
        c, s = np.cos(la[2]), np.sin(la[2])
        d = lb[:2] - la[:2]
        # ∂rel/∂ℓ_a and ∂rel/∂ℓ_b of rel = (Rᵀ(a)(b_xy − a_xy), b_θ − a_θ).
        ja = np.array([[-c, -s, -s * d[0] + c * d[1]],
                       [s, -c, -c * d[0] - s * d[1]],
                       [0.0, 0.0, -1.0]])
        jb = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        j = np.hstack([ja, jb])
        idx = ia + ib
        cov = j @ self.covariance[np.ix_(idx, idx)] @ j.T
        return rel, 0.5 * (cov + cov.T)

    def to_dict(self) -> dict[str, Any]:
        return {'names': list(self.names), 'params': self.params.tolist(),
                'covariance': self.covariance.tolist(), 'used': list(self.used),
                'left_out': {o.frame: o.left_out for o in self.lasers if o.left_out},
                'cross_checks': [c.to_dict() for c in self.cross_checks]}


def combine(outcomes: Sequence[LaserOutcome],
            config: PlausibilityConfig = PlausibilityConfig()) -> JointEstimate | None:
    """The joint estimate of the lasers with a plausible result (None when there is none);
    lasers whose wheels disagree with the others' are left out one by one, the worst first
    (with two, the one whose motions the wheels explain worse)."""
    out = [replace(o, left_out=o.left_out or _failure(o)) for o in outcomes]
    while True:
        used = [i for i, o in enumerate(out) if not o.left_out]
        if not used:
            return None
        chi2 = {i: _disagreement([out[j] for j in used if j != i], out[i]) for i in used}
        for i, value in chi2.items():
            out[i] = replace(out[i], disagreement_chi2=value)
        worst = max(used, key=lambda i: _misfit(out[i]) if len(used) == 2
                    else (chi2[i] or 0.0, _misfit(out[i])))
        if chi2[worst] is None or chi2[worst] <= config.max_laser_disagreement_chi2:
            return _fuse(out, [out[i] for i in used])
        others = ', '.join(out[j].frame for j in used if j != worst)
        out[worst] = replace(out[worst], left_out=(
            f'its wheels disagree with those of {others} (chi2 {chi2[worst]:.1f} over 3 dof, '
            f'more than {config.max_laser_disagreement_chi2:g}): scans that do not move with '
            'this base (another robot\'s topic, a wrong frame_id, a laser mounted upside down)'))


def joint_result(joint: JointEstimate) -> CalibrationResult:
    """The first laser in the joint estimate's own result with the joint wheels and pose
    (what one-laser readers show), carrying ``joint``."""
    first = joint.outcome(joint.used[0])
    assert first.result is not None
    return replace(first.result, estimate=joint.laser_estimate(first.frame), joint=joint)


def calibrate_lasers(lasers: Sequence[tuple[LaserOutcome, Any]],
                     solve: Callable[[int, Any], CalibrationResult],
                     gate: Callable[[CalibrationResult], Plausibility],
                     config: PlausibilityConfig = PlausibilityConfig()) -> CalibrationResult:
    """``solve(k, samples)`` each laser's samples (``lasers[k]``: the laser, as a
    LaserOutcome without a result, and its samples), judge each by ``gate`` and
    :func:`combine`. When no laser calibrates, the first laser's CalibrationError is raised,
    with the others' as notes; when every one calibrates but none is plausible, the first
    one's result is returned (its gate says why)."""
    outcomes, errors = [], []
    for k, (laser, samples) in enumerate(lasers):
        try:
            result = solve(k, samples)
        except CalibrationError as exc:
            errors.append((laser.frame, exc))
            outcomes.append(replace(laser, left_out=f'{exc}'))
            continue
        outcomes.append(replace(laser, result=result, plausibility=gate(result)))
    joint = combine(outcomes, config)
    if joint is None:
        if errors:
            first = errors[0][1]
            for frame, exc in errors[1:]:
                first.add_note(f'laser {frame}: {exc}')
            raise first
        return outcomes[0].result  # type: ignore[return-value]
    return joint_result(joint)


def _failure(o: LaserOutcome) -> str:
    """Why a laser cannot join ('' when it can)."""
    if o.result is None:
        return 'its estimate failed'
    if o.plausibility is not None and not o.plausibility.ok:
        return f'its result is {o.plausibility.summary()}'
    return ''


def _misfit(o: LaserOutcome) -> float:
    fit = None if o.result is None else o.result.fit
    return 0.0 if fit is None else fit.unexplained_rotation + fit.unexplained_translation


def _disagreement(others: list[LaserOutcome], o: LaserOutcome) -> float | None:
    """χ² of laser ``o``'s wheels against the joint wheels of ``others`` (3 dof)."""
    if not others:
        return None
    rest = _fuse(list(others), others)
    assert o.result is not None
    d = o.result.estimate.params[:3] - rest.params[:3]
    s = o.result.estimate.covariance[:3, :3] + rest.covariance[:3, :3]
    return float(d @ np.linalg.solve(s, d))


def _fuse(outcomes: list[LaserOutcome], used: list[LaserOutcome]) -> JointEstimate:
    n = 3 + 3 * len(used)
    info, vec = np.zeros((n, n)), np.zeros(n)
    for k, o in enumerate(used):
        assert o.result is not None
        idx = _block(k)
        z = np.array(o.result.estimate.params, dtype=float)
        w = np.linalg.inv(o.result.estimate.covariance)
        info[np.ix_(idx, idx)] += w
        vec[idx] += w @ z
    cov = np.linalg.inv(info)
    params = cov @ vec
    return JointEstimate(tuple(outcomes), tuple(o.frame for o in used), params,
                         0.5 * (cov + cov.T))

"""Ground-truth motion samples for the solver tests: owned by the tests, independent of the
package's motion model (fine midpoint integration and homogeneous matrices, not the exact
arcs and se2 helpers that the estimator uses)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from odom_laser_calib.core.samples import MotionSample, MotionSamples

#: r_L, r_R, b, l_x, l_y, l_theta of the simulated robot [m, m, m, m, m, rad].
TRUE_PARAMS = np.array([0.0485, 0.0510, 0.331, 0.124, -0.041, np.deg2rad(3.0)])
NOISE_STD = np.array([0.002, 0.002, 0.002])  # scan-matching noise [m, m, rad]
MICRO_STEPS = 64


def _matrix(x: float, y: float, th: float) -> np.ndarray:
    c, s = np.cos(th), np.sin(th)
    return np.array([[c, -s, x], [s, c, y], [0.0, 0.0, 1.0]])


def _pose(m: np.ndarray) -> np.ndarray:
    return np.array([m[0, 2], m[1, 2], np.arctan2(m[1, 0], m[0, 0])])


def _integrate(steps: np.ndarray, params: np.ndarray) -> np.ndarray:
    """Robot motion over wheel sub-steps by midpoint integration of (v, ω) = J (ω_L, ω_R),
    MICRO_STEPS per sub-step."""
    r_l, r_r, b = params[:3]
    ds = np.repeat(0.5 * (r_l * steps[:, 0] + r_r * steps[:, 1]) / MICRO_STEPS, MICRO_STEPS)
    dth = np.repeat((r_r * steps[:, 1] - r_l * steps[:, 0]) / b / MICRO_STEPS, MICRO_STEPS)
    heading_mid = np.cumsum(dth) - 0.5 * dth
    return np.array([np.sum(ds * np.cos(heading_mid)), np.sum(ds * np.sin(heading_mid)),
                     np.sum(dth)])


def laser_motion(robot_motion: np.ndarray, params: np.ndarray) -> np.ndarray:
    """s = ⊖ℓ ⊕ r ⊕ ℓ with homogeneous matrices."""
    ell = _matrix(*params[3:6])
    return _pose(np.linalg.inv(ell) @ _matrix(*robot_motion) @ ell)


@dataclass
class Draw:
    samples: MotionSamples
    outlier: np.ndarray  # bool (N,): samples with injected wheel slip


def _wheel_steps(rng: np.random.Generator, kind: str, n_steps: int) -> np.ndarray:
    """Teleop-like wheel sub-steps [rad, rad, s] for one keyframe interval."""
    direction = rng.choice([-1.0, 1.0])
    if kind == 'straight':
        ratio = 1.0
    elif kind == 'spin':
        ratio = -1.0
    else:
        ratio = rng.uniform(-0.6, 0.85) if rng.random() < 0.5 else 1.0 / rng.uniform(-0.6, 0.85)
    steps = []
    for _ in range(n_steps):
        dt = rng.uniform(0.05, 0.15)
        speed = rng.uniform(4.0, 10.0) * direction  # rad/s of the faster wheel
        wobble = 1.0 + rng.normal(0.0, 0.03)
        left, right = (speed, speed * ratio * wobble) if abs(ratio) <= 1 else \
            (speed / (ratio * wobble), speed)
        if kind == 'spin':
            left, right = -speed * 0.6, speed * 0.6
        steps.append([left * dt, right * dt, dt])
    return np.array(steps)


def draw(rng: np.random.Generator, n: int, *, params: np.ndarray = TRUE_PARAMS,
         noise_std: np.ndarray = NOISE_STD, outlier_fraction: float = 0.0,
         kinds: tuple[str, ...] = ('straight', 'spin', 'arc', 'arc'),
         max_sub_steps: int = 4, with_covariance: bool = False,
         heteroscedastic: bool = False, mix_within: bool = False) -> Draw:
    """n samples of mixed motion. Outliers: one wheel slips (encoder reports 15–40 % more).

    ``mix_within``: each sub-step of an interval picks its own kind of motion (e.g. a turn in
    place followed by a straight run), instead of one kind per interval.
    """
    items = []
    outlier = rng.random(n) < outlier_fraction
    for k in range(n):
        n_steps = int(rng.integers(1, max_sub_steps + 1))
        if mix_within:
            steps = np.concatenate([_wheel_steps(rng, kinds[rng.integers(len(kinds))], 1)
                                    for _ in range(n_steps)])
        else:
            steps = _wheel_steps(rng, kinds[rng.integers(len(kinds))], n_steps)
        true_motion = laser_motion(_integrate(steps, params), params)
        scale = rng.uniform(0.5, 2.0) if heteroscedastic else 1.0
        std = noise_std * scale
        measured = true_motion + rng.normal(0.0, 1.0, 3) * std
        reported = steps.copy()
        if outlier[k]:
            reported[:, rng.integers(2)] *= 1.0 + rng.uniform(0.15, 0.4)
        cov = np.diag(std ** 2) if with_covariance else None
        items.append(MotionSample(reported, measured, cov, start_ns=k * 1_000_000_000))
    return Draw(MotionSamples.pack(items), outlier)

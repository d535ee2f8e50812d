"""The simulated differential-drive robot: true kinematics, wheel slip, encoders, odometry.

Within one physics step both wheels turn at constant speed, so the robot moves on an exact
circular arc: with wheel rotations ``Δφ_L, Δφ_R`` [rad], ``Δs = (r_L Δφ_L + r_R Δφ_R) / 2`` and
``Δθ = (r_R Δφ_R − r_L Δφ_L) / b``, and the chord of the arc has length
``Δs · sinc(Δθ/2)`` in the direction of the *mean* heading ``θ + Δθ/2``.

The robot's own odometry does the same with the *nominal* radius and base and the quantised
encoder readings, which is what makes it wrong in the way the calibration must undo. This
module is deliberately independent of ``odom_laser_calib.odometry`` (the product's model), so
that the simulator is a check on that model rather than a copy of it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from odom_laser_calib.sim.config import SimConfig

LEFT, RIGHT = 0, 1


def sinc(x: NDArray[np.float64] | float) -> NDArray[np.float64]:
    """``sin x / x`` with the value 1 at 0."""
    x = np.asarray(x, dtype=float)
    safe = np.where(x == 0.0, 1.0, x)
    return np.where(x == 0.0, 1.0, np.sin(safe) / safe)


def arc_of_wheels(dphi_left_rad: NDArray | float, dphi_right_rad: NDArray | float, *,
                  radius_left_m: float, radius_right_m: float,
                  wheel_base_m: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Arc length ``Δs`` [m] and turn ``Δθ`` [rad] of the body for the given wheel rotations."""
    left = radius_left_m * np.asarray(dphi_left_rad, dtype=float)
    right = radius_right_m * np.asarray(dphi_right_rad, dtype=float)
    return 0.5 * (left + right), (right - left) / wheel_base_m


def integrate_arcs(start_pose: tuple[float, float, float], ds_m: NDArray[np.float64],
                   dtheta_rad: NDArray[np.float64]) -> NDArray[np.float64]:
    """Poses ``(N + 1, 3)`` after each of N consecutive arcs from ``start_pose`` (first row).

    Heading is not wrapped (it is continuous, so it can be differenced and interpolated).
    """
    x0, y0, th0 = start_pose
    theta = th0 + np.concatenate([[0.0], np.cumsum(dtheta_rad)])
    chord = ds_m * sinc(0.5 * dtheta_rad)
    mean_heading = theta[:-1] + 0.5 * dtheta_rad
    x = x0 + np.concatenate([[0.0], np.cumsum(chord * np.cos(mean_heading))])
    y = y0 + np.concatenate([[0.0], np.cumsum(chord * np.sin(mean_heading))])
    return np.column_stack([x, y, theta])


def advance_along_arcs(poses: NDArray[np.float64], ds_m: NDArray[np.float64],
                       dtheta_rad: NDArray[np.float64]) -> NDArray[np.float64]:
    """Each pose ``(..., 3)`` moved along its own arc ``(Δs, Δθ)`` (vectorised :func:`step_pose`)."""
    chord = ds_m * sinc(0.5 * dtheta_rad)
    heading = poses[..., 2] + 0.5 * dtheta_rad
    return np.stack([poses[..., 0] + chord * np.cos(heading), poses[..., 1] + chord * np.sin(heading),
                     poses[..., 2] + dtheta_rad], axis=-1)


def step_pose(x: float, y: float, theta: float, ds_m: float, dtheta_rad: float,
              ) -> tuple[float, float, float]:
    """One arc in plain floats (the driver's inner loop): the same formula as integrate_arcs."""
    half = 0.5 * dtheta_rad
    chord = ds_m * (math.sin(half) / half if half != 0.0 else 1.0)
    heading = theta + half
    return x + chord * math.cos(heading), y + chord * math.sin(heading), theta + dtheta_rad


def wheel_speeds_for_twist(linear_m_s: float, angular_rad_s: float, *, radius_m: float,
                           wheel_base_m: float) -> tuple[float, float]:
    """Wheel speed set-points ``(ω_L, ω_R)`` [rad/s] for a body twist, by the nominal model.

    This is what the robot's motor controller does with a ``cmd_vel``: it believes the nominal
    values, so the true motion differs from the command by the calibration error.
    """
    half = 0.5 * wheel_base_m * angular_rad_s
    return (linear_m_s - half) / radius_m, (linear_m_s + half) / radius_m


def command_to_true_twist_matrix(config: SimConfig) -> NDArray[np.float64]:
    """2×2 matrix mapping a commanded twist (v, ω) to the true one: J_true · J_nominal⁻¹."""
    rl, rr, b = (config.true_wheel_radius_left_m, config.true_wheel_radius_right_m,
                 config.true_wheel_base_m)
    j_true = np.array([[rl / 2, rr / 2], [-rl / b, rr / b]])
    rn, bn = config.nominal_wheel_radius_m, config.nominal_wheel_base_m
    j_nominal = np.array([[rn / 2, rn / 2], [-rn / bn, rn / bn]])
    return j_true @ np.linalg.inv(j_nominal)


@dataclass(frozen=True)
class SlipEpisode:
    """One wheel's encoder over-reads its ground rotation by ``excess`` during [start, end)."""

    start_ns: int
    end_ns: int
    #: 0 = left, 1 = right.
    wheel: int
    #: Extra encoder rotation as a fraction of the ground rotation (e.g. 0.25 = 25 % more).
    excess: float

    def contains(self, t_ns: int | NDArray[np.int64]) -> bool | NDArray[np.bool_]:
        return (self.start_ns <= t_ns) & (t_ns < self.end_ns)


class SlipProcess:
    """Slip episodes as a Poisson process in time, drawn lazily and never overlapping."""

    def __init__(self, config: SimConfig, rng: np.random.Generator, start_ns: int) -> None:
        self._config = config
        self._rng = rng
        self._rate_per_s = config.slip_episodes_per_minute / 60.0
        self._next: SlipEpisode | None = self._draw(start_ns)

    def _draw(self, after_ns: int) -> SlipEpisode | None:
        if self._rate_per_s <= 0.0:
            return None
        c = self._config
        start = after_ns + int(self._rng.exponential(1.0 / self._rate_per_s) * 1e9)
        duration = self._rng.uniform(c.slip_duration_min_s, c.slip_duration_max_s)
        return SlipEpisode(start_ns=start, end_ns=start + int(duration * 1e9),
                           wheel=int(self._rng.integers(0, 2)),
                           excess=float(self._rng.uniform(c.slip_excess_min, c.slip_excess_max)))

    def episodes_until(self, end_ns: int) -> list[SlipEpisode]:
        """Every episode that starts before ``end_ns`` and was not returned before."""
        out = []
        while self._next is not None and self._next.start_ns < end_ns:
            out.append(self._next)
            self._next = self._draw(self._next.end_ns)
        return out


def encoder_gain(step_mid_ns: NDArray[np.int64], episodes: list[SlipEpisode]) -> NDArray[np.float64]:
    """Per physics step ``(N, 2)``: encoder rotation / ground rotation of each wheel (1 unless slipping)."""
    gain = np.ones((step_mid_ns.shape[0], 2))
    for ep in episodes:
        gain[ep.contains(step_mid_ns), ep.wheel] += ep.excess
    return gain


def quantise(angle_rad: NDArray[np.float64], ticks_per_rev: int) -> NDArray[np.float64]:
    """What an incremental encoder reports: whole ticks below the true angle, as radians."""
    tick = 2.0 * math.pi / ticks_per_rev
    return np.floor(angle_rad / tick) * tick


class NominalOdometry:
    """The robot's own odometry: integrates encoder increments with the nominal values.

    Poses are in the odom frame, which is the robot's start pose; every odometry period is one
    exact arc of the (quantised) encoder increments. Stateful across chunks.
    """

    def __init__(self, config: SimConfig) -> None:
        self._config = config
        self._pose = (0.0, 0.0, 0.0)
        self._last_positions: NDArray[np.float64] | None = None

    def update(self, positions_rad: NDArray[np.float64], period_s: float,
               ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        """Quantised encoder positions ``(K, 2)`` at consecutive odometry times.

        Returns poses ``(K, 3)`` (yaw wrapped to [-π, π)), twists ``(K, 2)`` = (v, ω) and wheel
        velocities ``(K, 2)`` [rad/s], each from the increment since the previous reading (zero
        for the very first one).
        """
        c = self._config
        previous = positions_rad[:1] if self._last_positions is None else self._last_positions[None]
        increments = np.diff(np.vstack([previous, positions_rad]), axis=0)
        ds, dth = arc_of_wheels(increments[:, LEFT], increments[:, RIGHT],
                                radius_left_m=c.nominal_wheel_radius_m,
                                radius_right_m=c.nominal_wheel_radius_m,
                                wheel_base_m=c.nominal_wheel_base_m)
        poses = integrate_arcs(self._pose, ds, dth)[1:]
        self._pose = tuple(poses[-1])
        self._last_positions = positions_rad[-1].copy()
        poses = poses.copy()
        poses[:, 2] = (poses[:, 2] + math.pi) % (2.0 * math.pi) - math.pi
        return poses, np.column_stack([ds, dth]) / period_s, increments / period_s

"""A teleop-like driver that mixes every motion the calibration needs and never hits a wall.

It holds a random command for 1–3 s: straight forwards or backwards, a turn in place either
way, an arc of one of several curvatures (left or right, forwards or backwards), or a brief
stop. The twist it sends ramps towards the command under acceleration limits (a velocity
smoother), so the wheel speeds change smoothly.

Before taking a command, and every :data:`CHECK_PERIOD_S` while holding it, the driver
predicts the *true* path of its footprint circle (follow the command for ``lookahead_s``, then
brake to a stop) and measures that path's clearance to every wall; a command whose path comes
closer than ``robot_radius_m + safety_margin_m`` is dropped for another. A turn in place never
moves the footprint, so there is always a way out.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

import numpy as np
from numpy.typing import NDArray

from odom_laser_calib.sim import world as world_mod
from odom_laser_calib.sim.config import SimConfig
from odom_laser_calib.sim.robot import command_to_true_twist_matrix, step_pose

#: How often a held command is re-checked for clearance [s].
CHECK_PERIOD_S = 0.1
#: Time step of the path prediction [s].
PREDICTION_STEP_S = 0.05
#: Random commands tried before falling back to the safest of stop / turn in place.
MAX_CANDIDATES = 40
#: Curvatures of the arcs [1/m] (turning radii 3, 1.5, 0.8, 0.5 m), jittered by ±15 %.
ARC_CURVATURES_PER_M = (1.0 / 3.0, 1.0 / 1.5, 1.0 / 0.8, 2.0)
#: Probability that a straight line or an arc is driven backwards.
REVERSE_PROBABILITY = 0.3


class Motion(str, Enum):
    STOP = 'stop'
    STRAIGHT = 'straight'
    SPIN = 'spin'
    ARC = 'arc'


#: The moving commands and how often each is chosen.
MOVING_MOTIONS = (Motion.STRAIGHT, Motion.SPIN, Motion.ARC)
MOVING_WEIGHTS = (0.3, 0.2, 0.5)


@dataclass(frozen=True)
class Command:
    """A twist to hold: linear [m/s] (negative = backwards), angular [rad/s] (positive = left)."""

    motion: Motion
    linear_m_s: float
    angular_rad_s: float
    duration_s: float


@dataclass(frozen=True)
class CommandRecord:
    """A command and when the driver took it (simulated time [ns])."""

    start_ns: int
    command: Command


class TeleopDriver:
    """Chooses commands and produces the smoothed twist command, one physics step at a time."""

    def __init__(self, world: NDArray[np.float64], config: SimConfig,
                 rng: np.random.Generator) -> None:
        self._world = world
        self._config = config
        self._rng = rng
        self._to_true = command_to_true_twist_matrix(config)
        self._required_clearance_m = config.robot_radius_m + config.safety_margin_m
        self._linear = 0.0
        self._angular = 0.0
        self._command = Command(Motion.STOP, 0.0, 0.0, rng.uniform(config.stop_min_s, config.stop_max_s))
        self._command_end_ns: int | None = None
        self._next_check_ns = 0
        self.log: list[CommandRecord] = []

    @property
    def twist(self) -> tuple[float, float]:
        """The current (smoothed) twist command (v [m/s], ω [rad/s])."""
        return self._linear, self._angular

    def step(self, t_ns: int, pose: tuple[float, float, float], dt_s: float) -> tuple[float, float]:
        """Advance by one step of ``dt_s`` from the true ``pose`` at ``t_ns``; returns the twist to apply."""
        if self._command_end_ns is None:  # the very first step: begin with the initial stop
            self._take(t_ns, self._command)
        elif t_ns >= self._command_end_ns:
            self._take(t_ns, self._choose(pose))
        elif t_ns >= self._next_check_ns:
            self._next_check_ns = t_ns + int(CHECK_PERIOD_S * 1e9)
            if self._command.motion is not Motion.STOP and not self._is_safe(pose, self._command):
                self._take(t_ns, self._choose(pose))
        self._linear, self._angular = self._ramp(self._linear, self._angular, self._command, dt_s)
        return self._linear, self._angular

    # --- choosing ---
    def _take(self, t_ns: int, command: Command) -> None:
        self._command = command
        self._command_end_ns = t_ns + int(command.duration_s * 1e9)
        self._next_check_ns = t_ns + int(CHECK_PERIOD_S * 1e9)
        self.log.append(CommandRecord(t_ns, command))

    def _choose(self, pose: tuple[float, float, float]) -> Command:
        for _ in range(MAX_CANDIDATES):
            candidate = self._random_command()
            if candidate.motion is Motion.STOP or self._is_safe(pose, candidate):
                return candidate
        # Boxed in: brake and turn in place (or stop), whichever keeps the most clearance.
        c = self._config
        duration = self._rng.uniform(c.command_min_s, c.command_max_s)
        fallbacks = [Command(Motion.SPIN, 0.0, sign * 0.7 * c.max_angular_speed_rad_s, duration)
                     for sign in (1.0, -1.0)] + [Command(Motion.STOP, 0.0, 0.0, duration)]
        return max(fallbacks, key=lambda cmd: self._path_clearance_m(pose, cmd))

    def _random_command(self) -> Command:
        c, rng = self._config, self._rng
        if rng.random() < c.stop_probability:
            return Command(Motion.STOP, 0.0, 0.0, rng.uniform(c.stop_min_s, c.stop_max_s))
        duration = rng.uniform(c.command_min_s, c.command_max_s)
        motion = MOVING_MOTIONS[rng.choice(len(MOVING_MOTIONS), p=MOVING_WEIGHTS)]
        direction = -1.0 if rng.random() < REVERSE_PROBABILITY else 1.0
        turn = 1.0 if rng.random() < 0.5 else -1.0
        speed = rng.uniform(0.4, 1.0) * c.max_linear_speed_m_s
        if motion is Motion.STRAIGHT:
            return Command(motion, direction * speed, 0.0, duration)
        if motion is Motion.SPIN:
            return Command(motion, 0.0, turn * rng.uniform(0.4, 1.0) * c.max_angular_speed_rad_s, duration)
        curvature = ARC_CURVATURES_PER_M[rng.integers(len(ARC_CURVATURES_PER_M))] * rng.uniform(0.85, 1.15)
        speed = min(speed, c.max_angular_speed_rad_s / curvature)
        return Command(motion, direction * speed, turn * curvature * speed, duration)

    # --- predicting ---
    def _ramp(self, linear: float, angular: float, command: Command, dt_s: float) -> tuple[float, float]:
        """Move (v, ω) towards the command on a straight line in (v, ω), within both limits."""
        dv, dw = command.linear_m_s - linear, command.angular_rad_s - angular
        scale = 1.0
        if abs(dv) > 0.0:
            scale = min(scale, self._config.linear_accel_m_s2 * dt_s / abs(dv))
        if abs(dw) > 0.0:
            scale = min(scale, self._config.angular_accel_rad_s2 * dt_s / abs(dw))
        return linear + scale * dv, angular + scale * dw

    def predicted_path(self, pose: tuple[float, float, float], command: Command) -> NDArray[np.float64]:
        """Positions ``(P, 2)`` of the footprint centre: follow ``command`` for the look-ahead, then brake."""
        c, m = self._config, self._to_true
        x, y, th = pose
        v, w = self._linear, self._angular
        stop = Command(Motion.STOP, 0.0, 0.0, 0.0)
        brake_s = max(abs(command.linear_m_s) / c.linear_accel_m_s2,
                      abs(command.angular_rad_s) / c.angular_accel_rad_s2)
        n_follow = math.ceil(c.lookahead_s / PREDICTION_STEP_S)
        n_total = n_follow + math.ceil(brake_s / PREDICTION_STEP_S) + 1
        points = [(x, y)]
        for k in range(n_total):
            v, w = self._ramp(v, w, command if k < n_follow else stop, PREDICTION_STEP_S)
            v_true = m[0, 0] * v + m[0, 1] * w
            w_true = m[1, 0] * v + m[1, 1] * w
            x, y, th = step_pose(x, y, th, v_true * PREDICTION_STEP_S, w_true * PREDICTION_STEP_S)
            points.append((x, y))
        return np.asarray(points)

    def _path_clearance_m(self, pose: tuple[float, float, float], command: Command) -> float:
        return float(world_mod.clearance(self._world, self.predicted_path(pose, command)).min())

    def _is_safe(self, pose: tuple[float, float, float], command: Command) -> bool:
        return self._path_clearance_m(pose, command) >= self._required_clearance_m

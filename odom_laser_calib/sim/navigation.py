"""A navigation-like driver: random waypoints in free space, reached on gentle curves.

It drives as a navigation stack does between goals, not as a calibration needs. It picks a
random goal (a waypoint) with clearance from every wall; a global planner (Dijkstra on a grid
of the free space, with a cost that keeps to the middle of passages, as a costmap's inflation
does: :mod:`odom_laser_calib.sim.roadmap`) gives the path, smoothed; a
pure-pursuit controller follows it (carrot :data:`PURSUIT_LOOKAHEAD_M` ahead along the path) at
a cruise speed of :data:`CRUISE_SPEED_FRACTION` × ``max_linear_speed_m_s``, its curvature limited
to 1 / :data:`MIN_TURN_RADIUS_M`, slowing down to a brief stop (``stop_min_s``–``stop_max_s``)
at the goal. Goals whose path leaves ahead are preferred; the driver turns in place only
towards a path that leaves behind it, and never drives backwards. The twist ramps under the
acceleration limits as the teleop driver's does.

Before taking a goal the driver simulates the whole leg (controller, acceleration limits and
the true kinematics of the start values, :func:`~odom_laser_calib.sim.robot.command_to_true_twist_matrix`)
and takes it only if the footprint keeps ``robot_radius_m + safety_margin_m`` from every wall
and reaches the goal in time. While driving it re-checks, every
:data:`~odom_laser_calib.sim.driver.CHECK_PERIOD_S`, the path of the next ``lookahead_s``
followed by braking (as the teleop driver does): if that comes too close, it takes another
goal or, boxed in, brakes and turns in place, which does not move the footprint.
"""
from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from odom_laser_calib.sim import world as world_mod
from odom_laser_calib.sim.config import SimConfig
from odom_laser_calib.sim.driver import CHECK_PERIOD_S, PREDICTION_STEP_S, Command, CommandRecord, Motion
from odom_laser_calib.sim.roadmap import (
    PLAN_MARGIN_M,
    Roadmap,
    smooth_path,
)
from odom_laser_calib.sim.robot import command_to_true_twist_matrix, step_pose

#: How often the controller updates its twist command [s] (the twist ramps every step).
CONTROL_PERIOD_S = 0.05
#: Cruise speed of a leg, drawn in this range as a fraction of max_linear_speed_m_s.
CRUISE_SPEED_FRACTION = (0.6, 1.0)
#: Smallest turning radius of the controller [m]: |curvature| ≤ 1 / this.
MIN_TURN_RADIUS_M = 1.0
#: Distance of the pure-pursuit carrot ahead of the robot's nearest point on the path [m].
PURSUIT_LOOKAHEAD_M = 1.0
#: A goal is reached within this distance of it [m].
GOAL_TOLERANCE_M = 0.25
#: Deceleration towards a goal, as a fraction of linear_accel_m_s2 (a gentle stop).
APPROACH_DECEL_FRACTION = 0.5
#: Goals are this far from the robot in a straight line [m] ...
GOAL_DISTANCE_M = (1.5, 8.0)
#: ... and this much farther from every wall than the driver's required clearance [m].
GOAL_EXTRA_CLEARANCE_M = 0.2
#: Goals drawn per planning (their paths planned), of which those with RUNOUT_M of free
#: space beyond them along the path's last direction (checked at RUNOUT_STEPS points) are
#: tried first; of the safe legs ahead, the first one that arrives facing the way to at least
#: FREE_SHARE_AHEAD of the possible next goals is taken, or else, of the first
#: MAX_SHARE_CHECKS, the one with the largest share.
GOAL_SAMPLES = 60
RUNOUT_M = 1.0
RUNOUT_STEPS = 5
FREE_SHARE_AHEAD = 0.4
MAX_SHARE_CHECKS = 10
#: Goals tried per planning: at most MAX_LEGS_AHEAD whose path leaves ahead (|bearing| ≤
#: AHEAD_BEARING_RAD at PURSUIT_LOOKAHEAD_M along it), then, standing still, MAX_LEGS_BEHIND
#: after a turn in place.
MAX_LEGS_AHEAD = 16
MAX_LEGS_BEHIND = 6
AHEAD_BEARING_RAD = 0.5 * math.pi
#: A leg that takes longer than this factor × its path length / cruise speed (+ the extra)
#: is abandoned [s].
LEG_TIME_FACTOR = 1.5
LEG_TIME_EXTRA_S = 5.0
#: Turn-in-place rate, as a fraction of max_angular_speed_rad_s ...
SPIN_SPEED_FRACTION = 1.0
#: ... until the path's carrot is within this bearing [rad]; the controller turns the rest
#: (where that is not safe, until it is within SPIN_DONE_MIN_RAD).
SPIN_DONE_RAD = 0.8
SPIN_DONE_MIN_RAD = 0.15
#: Below these speeds the robot stands still (a path behind may be taken) [m/s, rad/s].
STANDSTILL_M_S = 0.02
STANDSTILL_RAD_S = 0.05
#: How long the driver brakes when no goal ahead is safe while moving [s].
BRAKE_S = 0.5
#: Path points searched ahead of the last nearest one, for the next nearest.
_NEAREST_WINDOW = 20


@dataclass(frozen=True)
class GoalCommand(Command):
    """A command on the way to a goal: drive to it (ARC), turn towards its path in place
    (SPIN), or stop at it (STOP, ``reached``)."""

    #: The goal (x, y) in the world [m].
    goal_xy_m: tuple[float, float] = (0.0, 0.0)
    #: True for the stop at a goal reached.
    reached: bool = False


@dataclass(frozen=True)
class Leg:
    """The planned path to one goal and the speed to drive it."""

    #: Path points (x, y) [m] from the robot to the goal, spaced about GRID_RESOLUTION_M.
    path_xy_m: tuple[tuple[float, float], ...]
    #: Arc length [m] of the path at each point (0 at the first).
    arc_m: tuple[float, ...]
    cruise_m_s: float

    @property
    def goal_xy_m(self) -> tuple[float, float]:
        return self.path_xy_m[-1]

    @property
    def length_m(self) -> float:
        return self.arc_m[-1]

    def point_at(self, arc_m: float) -> tuple[float, float]:
        """The path point at an arc length (clamped to the path), linearly interpolated."""
        i = bisect.bisect_left(self.arc_m, arc_m)
        if i <= 0:
            return self.path_xy_m[0]
        if i >= len(self.arc_m):
            return self.path_xy_m[-1]
        (x0, y0), (x1, y1) = self.path_xy_m[i - 1], self.path_xy_m[i]
        f = (arc_m - self.arc_m[i - 1]) / max(self.arc_m[i] - self.arc_m[i - 1], 1e-12)
        return x0 + f * (x1 - x0), y0 + f * (y1 - y0)


def ramp(linear: float, angular: float, target: tuple[float, float], dt_s: float,
         config: SimConfig) -> tuple[float, float]:
    """Move (v, ω) towards ``target`` on a straight line in (v, ω), within both acceleration
    limits (as TeleopDriver's velocity smoother)."""
    dv, dw = target[0] - linear, target[1] - angular
    scale = 1.0
    if abs(dv) > 0.0:
        scale = min(scale, config.linear_accel_m_s2 * dt_s / abs(dv))
    if abs(dw) > 0.0:
        scale = min(scale, config.angular_accel_rad_s2 * dt_s / abs(dw))
    return linear + scale * dv, angular + scale * dw


def bearing_rad(pose: tuple[float, float, float], xy_m: tuple[float, float]) -> float:
    """Direction of a point seen from a pose, relative to its heading, in [-π, π)."""
    a = math.atan2(xy_m[1] - pose[1], xy_m[0] - pose[0]) - pose[2]
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class NavigationDriver:
    """Picks goals and produces the smoothed twist command, one physics step at a time; the
    interface of :class:`~odom_laser_calib.sim.driver.TeleopDriver`."""

    def __init__(self, world: NDArray[np.float64], config: SimConfig,
                 rng: np.random.Generator) -> None:
        self._world = world
        self._config = config
        self._rng = rng
        self._to_true = command_to_true_twist_matrix(config)
        self._required_clearance_m = config.robot_radius_m + config.safety_margin_m
        self._roadmap = Roadmap(world, self._required_clearance_m + PLAN_MARGIN_M)
        self._max_curvature_per_m = 1.0 / MIN_TURN_RADIUS_M
        self._spin_rad_s = SPIN_SPEED_FRACTION * config.max_angular_speed_rad_s
        self._spin_done_rad = SPIN_DONE_RAD
        self._linear = 0.0
        self._angular = 0.0
        self._target = (0.0, 0.0)
        self._motion = Motion.STOP
        self._leg: Leg | None = None
        self._progress = 0  # index of the path point nearest the robot
        self._phase_end_ns = 0
        self._next_control_ns: int | None = None
        self._next_check_ns = 0
        self.log: list[CommandRecord] = []

    @property
    def twist(self) -> tuple[float, float]:
        """The current (smoothed) twist command (v [m/s], ω [rad/s])."""
        return self._linear, self._angular

    def step(self, t_ns: int, pose: tuple[float, float, float], dt_s: float) -> tuple[float, float]:
        """Advance by one step of ``dt_s`` from the true ``pose`` at ``t_ns``; returns the twist to apply."""
        if self._next_control_ns is None:  # the very first step: begin with a stop
            c = self._config
            self._stop(t_ns, Command(Motion.STOP, 0.0, 0.0, self._rng.uniform(c.stop_min_s, c.stop_max_s)))
            self._next_control_ns = t_ns
        if t_ns >= self._next_control_ns:
            self._next_control_ns = t_ns + int(CONTROL_PERIOD_S * 1e9)
            self._decide(t_ns, pose)
        self._linear, self._angular = ramp(self._linear, self._angular, self._target, dt_s, self._config)
        return self._linear, self._angular

    # --- the phases: stop, turn in place, drive ---
    def _decide(self, t_ns: int, pose: tuple[float, float, float]) -> None:
        if self._motion is Motion.STOP:
            if t_ns >= self._phase_end_ns:
                self._plan(t_ns, pose)
        elif self._motion is Motion.SPIN:
            if self._leg is not None and abs(bearing_rad(pose, self._leg.point_at(PURSUIT_LOOKAHEAD_M))) \
                    < self._spin_done_rad:
                self._drive(t_ns, pose, self._leg)
            elif t_ns >= self._phase_end_ns:
                self._plan(t_ns, pose)
        else:
            leg = self._leg
            assert leg is not None
            if math.dist(pose[:2], leg.goal_xy_m) < GOAL_TOLERANCE_M:
                c = self._config
                self._stop(t_ns, GoalCommand(Motion.STOP, 0.0, 0.0, self._rng.uniform(c.stop_min_s, c.stop_max_s),
                                             goal_xy_m=leg.goal_xy_m, reached=True))
                return
            if t_ns >= self._phase_end_ns:
                self._plan(t_ns, pose)  # the leg took too long: another goal
                return
            if t_ns >= self._next_check_ns:
                self._next_check_ns = t_ns + int(CHECK_PERIOD_S * 1e9)
                if self._clearance_m(self.predicted_path(pose)) < self._required_clearance_m:
                    self._plan(t_ns, pose)
                    return
            self._target, self._progress = self.control(pose, leg, self._progress)

    def _take(self, t_ns: int, command: Command, target: tuple[float, float]) -> None:
        self._motion = command.motion
        self._phase_end_ns = t_ns + int(command.duration_s * 1e9)
        self._target = target
        self.log.append(CommandRecord(t_ns, command))

    def _stop(self, t_ns: int, command: Command) -> None:
        self._leg = None
        self._take(t_ns, command, (0.0, 0.0))

    def _drive(self, t_ns: int, pose: tuple[float, float, float], leg: Leg) -> None:
        self._leg = leg
        self._next_check_ns = t_ns + int(CHECK_PERIOD_S * 1e9)
        target, self._progress = self.control(pose, leg, 0)
        self._take(t_ns, GoalCommand(Motion.ARC, leg.cruise_m_s, 0.0, self._time_limit_s(leg),
                                     goal_xy_m=leg.goal_xy_m), target)

    def _spin(self, t_ns: int, leg: Leg | None, sign: float, duration_s: float, *,
              done_rad: float = SPIN_DONE_RAD) -> None:
        self._leg = leg
        self._spin_done_rad = max(done_rad, SPIN_DONE_MIN_RAD)
        w = sign * self._spin_rad_s
        command = Command(Motion.SPIN, 0.0, w, duration_s) if leg is None else \
            GoalCommand(Motion.SPIN, 0.0, w, duration_s, goal_xy_m=leg.goal_xy_m)
        self._take(t_ns, command, (0.0, w))

    # --- choosing a goal ---
    def _plan(self, t_ns: int, pose: tuple[float, float, float]) -> None:
        """Take the first safe goal whose path leaves ahead, else (standing still) one
        behind after a turn in place, else brake or turn in place for a while."""
        c = self._config
        cruise = self._rng.uniform(*CRUISE_SPEED_FRACTION) * c.max_linear_speed_m_s
        ahead, behind = self._candidate_legs(pose, cruise)
        safe = (leg for leg in ahead[:MAX_LEGS_AHEAD]
                if self._leg_is_safe(pose, (self._linear, self._angular), leg))
        best: tuple[float, Leg] | None = None
        for _, leg in zip(range(MAX_SHARE_CHECKS), safe):
            share = self._share_ahead_after(leg)
            if best is None or share > best[0]:
                best = (share, leg)
            if share >= FREE_SHARE_AHEAD:
                break
        if best is not None:
            self._drive(t_ns, pose, best[1])
            return
        if abs(self._linear) >= STANDSTILL_M_S or abs(self._angular) >= STANDSTILL_RAD_S:
            self._stop(t_ns, Command(Motion.STOP, 0.0, 0.0, BRAKE_S))
            return
        for leg in behind[:MAX_LEGS_BEHIND]:
            turn = bearing_rad(pose, leg.point_at(PURSUIT_LOOKAHEAD_M))
            sign = math.copysign(1.0, turn)
            spun = (pose[0], pose[1], pose[2] + turn - sign * SPIN_DONE_RAD)  # then drive on
            if self._leg_is_safe(spun, (0.0, sign * self._spin_rad_s), leg):
                self._spin(t_ns, leg, sign, 2.0 * abs(turn) / self._spin_rad_s + 2.0)
                return
            if self._leg_is_safe((pose[0], pose[1], pose[2] + turn), (0.0, 0.0), leg):
                self._spin(t_ns, leg, sign, 2.0 * abs(turn) / self._spin_rad_s + 2.0, done_rad=0.0)
                return
        sign = 1.0 if self._rng.random() < 0.5 else -1.0  # boxed in: turn, then try again
        self._spin(t_ns, None, sign, self._rng.uniform(c.command_min_s, c.command_max_s))

    def _share_ahead_after(self, leg: Leg) -> float:
        """Share of the possible next goals whose planned path leaves ahead of the heading
        at the end of ``leg`` (its last direction)."""
        roadmap = self._roadmap
        goal = np.asarray(leg.goal_xy_m)
        final = goal - np.asarray(leg.point_at(leg.length_m - PURSUIT_LOOKAHEAD_M))
        cost, predecessors = roadmap.shortest_paths(roadmap.nearest_node(leg.goal_xy_m))
        eligible = np.flatnonzero(np.isfinite(cost) & (cost > PURSUIT_LOOKAHEAD_M)
                                  & (roadmap.clearance_m >= self._required_clearance_m + GOAL_EXTRA_CLEARANCE_M))
        if eligible.size == 0:
            return 0.0
        first = eligible.copy()  # walk each path back to its first node beyond the carrot
        while True:
            parent = predecessors[first]
            back = (parent >= 0) & (cost[np.maximum(parent, 0)] > PURSUIT_LOOKAHEAD_M)
            if not back.any():
                break
            first[back] = parent[back]
        return float(np.mean((roadmap.xy_m[first] - goal) @ final > 0.0))

    def _candidate_legs(self, pose: tuple[float, float, float], cruise_m_s: float,
                        ) -> tuple[list[Leg], list[Leg]]:
        """Legs to random goals (free, at a goal's distance and clearance, reachable), split
        into those whose path leaves ahead and those that leave behind, in random order but
        those with room to drive on beyond the goal (:data:`RUNOUT_M`) first, so that the
        next goal is seldom behind."""
        roadmap = self._roadmap
        cost, predecessors = roadmap.shortest_paths(roadmap.nearest_node(pose[:2]))
        distance = np.hypot(roadmap.xy_m[:, 0] - pose[0], roadmap.xy_m[:, 1] - pose[1])
        eligible = np.flatnonzero(np.isfinite(cost) & (distance >= GOAL_DISTANCE_M[0])
                                  & (distance <= GOAL_DISTANCE_M[1])
                                  & (roadmap.clearance_m >= self._required_clearance_m + GOAL_EXTRA_CLEARANCE_M))
        n = min(eligible.size, GOAL_SAMPLES)
        ahead: list[tuple[bool, Leg]] = []
        behind: list[tuple[bool, Leg]] = []
        runout = np.arange(1, RUNOUT_STEPS + 1) * (RUNOUT_M / RUNOUT_STEPS)
        for goal in self._rng.choice(eligible, size=n, replace=False) if n else ():
            points = smooth_path(np.vstack([[pose[:2]], roadmap.path(predecessors, int(goal))]))
            arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(points, axis=0).T))])
            leg = Leg(tuple(map(tuple, points.tolist())), tuple(arc.tolist()), cruise_m_s)
            final = points[-1] - np.asarray(leg.point_at(leg.length_m - PURSUIT_LOOKAHEAD_M))
            final /= max(float(np.hypot(*final)), 1e-9)
            room = self._clearance_m(points[-1] + runout[:, None] * final) >= \
                self._required_clearance_m + PLAN_MARGIN_M
            leaves_ahead = abs(bearing_rad(pose, leg.point_at(PURSUIT_LOOKAHEAD_M))) <= AHEAD_BEARING_RAD
            (ahead if leaves_ahead else behind).append((room, leg))
        return ([leg for room, leg in sorted(ahead, key=lambda r: not r[0])],
                [leg for room, leg in sorted(behind, key=lambda r: not r[0])])

    # --- the controller and its predictions ---
    def control(self, pose: tuple[float, float, float], leg: Leg, progress: int,
                ) -> tuple[tuple[float, float], int]:
        """Pure pursuit: the twist command (v, ω) towards the carrot on the leg's path,
        curvature-limited, slowing down to stop at the goal; and the index of the path point
        nearest the robot (searched from ``progress`` on)."""
        c = self._config
        x, y, th = pose
        path, nearest = leg.path_xy_m, progress
        best = (path[nearest][0] - x) ** 2 + (path[nearest][1] - y) ** 2
        for k in range(progress + 1, min(progress + _NEAREST_WINDOW, len(path))):
            d2 = (path[k][0] - x) ** 2 + (path[k][1] - y) ** 2
            if d2 > best:
                break  # walk on while the path comes nearer
            nearest, best = k, d2
        cx, cy = leg.point_at(leg.arc_m[nearest] + PURSUIT_LOOKAHEAD_M)
        cos_th, sin_th = math.cos(th), math.sin(th)
        dx, dy = cx - x, cy - y
        ahead, left = cos_th * dx + sin_th * dy, -sin_th * dx + cos_th * dy
        distance2 = ahead * ahead + left * left
        if ahead < 0.0:  # the carrot is behind: turn towards it as tightly as allowed
            curvature = math.copysign(self._max_curvature_per_m, left)
        else:
            curvature = 2.0 * left / distance2 if distance2 > 1e-12 else 0.0
        curvature = min(max(curvature, -self._max_curvature_per_m), self._max_curvature_per_m)
        to_goal_m = max(math.dist((x, y), leg.goal_xy_m), leg.length_m - leg.arc_m[nearest])
        speed = min(leg.cruise_m_s, math.sqrt(2.0 * APPROACH_DECEL_FRACTION * c.linear_accel_m_s2
                                              * max(to_goal_m - 0.5 * GOAL_TOLERANCE_M, 0.0)))
        if curvature != 0.0:
            speed = min(speed, c.max_angular_speed_rad_s / abs(curvature))
        return (speed, curvature * speed), nearest

    def _rollout(self, pose: tuple[float, float, float], twist: tuple[float, float], leg: Leg,
                 progress: int, follow_s: float) -> tuple[NDArray[np.float64], bool]:
        """Positions ``(P, 2)`` of the footprint centre: follow the leg for ``follow_s`` (or
        until the goal is reached), then brake to a stop; and whether the goal was reached."""
        c, m = self._config, self._to_true
        x, y, th = pose
        v, w = twist
        points = [(x, y)]
        reached = False
        for k in range(math.ceil(follow_s / PREDICTION_STEP_S)):
            if math.dist((x, y), leg.goal_xy_m) < GOAL_TOLERANCE_M:
                reached = True
                break
            target, progress = self.control((x, y, th), leg, progress)
            v, w = ramp(v, w, target, PREDICTION_STEP_S, c)
            x, y, th = step_pose(x, y, th, (m[0, 0] * v + m[0, 1] * w) * PREDICTION_STEP_S,
                                 (m[1, 0] * v + m[1, 1] * w) * PREDICTION_STEP_S)
            points.append((x, y))
        brake_s = max(abs(v) / c.linear_accel_m_s2, abs(w) / c.angular_accel_rad_s2)
        for _ in range(math.ceil(brake_s / PREDICTION_STEP_S) + 1):
            v, w = ramp(v, w, (0.0, 0.0), PREDICTION_STEP_S, c)
            x, y, th = step_pose(x, y, th, (m[0, 0] * v + m[0, 1] * w) * PREDICTION_STEP_S,
                                 (m[1, 0] * v + m[1, 1] * w) * PREDICTION_STEP_S)
            points.append((x, y))
        return np.asarray(points), reached

    def predicted_path(self, pose: tuple[float, float, float]) -> NDArray[np.float64]:
        """Positions ``(P, 2)`` of the footprint centre: follow the current leg for the
        look-ahead, then brake (just brake without a leg)."""
        leg = self._leg if self._leg is not None else Leg((pose[:2], pose[:2]), (0.0, 0.0), 0.0)
        return self._rollout(pose, (self._linear, self._angular), leg, self._progress,
                             self._config.lookahead_s if self._leg is not None else 0.0)[0]

    def _leg_is_safe(self, pose: tuple[float, float, float], twist: tuple[float, float], leg: Leg) -> bool:
        """Whether the whole simulated leg reaches the goal in time, keeping half the planning
        margin more than the required clearance (the check while driving needs none), or
        where the robot stands closer, not coming closer than it is."""
        points, reached = self._rollout(pose, twist, leg, 0, self._time_limit_s(leg))
        if not reached:
            return False
        clearance = world_mod.clearance(self._world, points)
        needed = max(min(self._required_clearance_m + 0.5 * PLAN_MARGIN_M, float(clearance[0])),
                     self._required_clearance_m)
        return float(clearance.min()) >= needed

    def _time_limit_s(self, leg: Leg) -> float:
        return LEG_TIME_FACTOR * leg.length_m / leg.cruise_m_s + LEG_TIME_EXTRA_S

    def _clearance_m(self, points_xy_m: NDArray[np.float64]) -> float:
        return float(world_mod.clearance(self._world, points_xy_m).min())

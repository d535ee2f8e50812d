"""The simulated drive as a time-ordered stream of odometry, joint-state and scan events.

:class:`Simulator` advances the world chunk by chunk: the driver and the true kinematics run
step by step (``physics_substeps`` per odometry period, wheel speeds constant within a step);
then, vectorised over the chunk, the encoders (with slip and quantisation), the robot's own
nominal odometry and the laser sweeps. :func:`iter_events` streams an arbitrarily long drive in
bounded memory; :func:`generate` collects a drive with its ground truth for tests.

Order: events are sorted by the time they become *available*: odometry and joint states at
their stamp, a scan when its last beam has fired (``stamp + (n − 1) · time_increment``), as a
driver publishes it. Each kind's stamps increase. Each laser (the main one, then
SimConfig.extra_lasers) sweeps with its own timing and its own noise generator (child 2 + i of
the seed's SeedSequence, so adding a laser changes no other event); at equal availability,
scans come in laser order.

A true parameter that changes during the drive (SimConfig.change_parameter) takes effect in
the physics at each physics step's start time (the wheels) and in the scans at each beam's
firing time (the laser pose); the drivers predict their paths with the start values.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Iterator, Mapping, Sequence, Union

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odom_laser_calib.matching.scan import LaserScanData
from odom_laser_calib.sim import laser
from odom_laser_calib.sim import world as world_mod
from odom_laser_calib.sim.config import LASER_PARAMETERS, MAIN_SCAN_TOPIC, SimConfig
from odom_laser_calib.sim.driver import CommandRecord, TeleopDriver
from odom_laser_calib.sim.navigation import NavigationDriver
from odom_laser_calib.sim.robot import (
    NominalOdometry,
    SlipEpisode,
    SlipProcess,
    advance_along_arcs,
    encoder_gain,
    quantise,
    step_pose,
    wheel_speeds_for_twist,
)

#: Default first stamp: 2023-11-14 22:13:20 UTC [ns].
DEFAULT_START_NS = 1_700_000_000_000_000_000
#: Simulated time per chunk [s] (at least two scan periods are used when they are longer).
CHUNK_S = 1.0


@dataclass(frozen=True, slots=True)
class OdomEvent:
    """``nav_msgs/Odometry``: base pose in the odom frame and twist, both from the nominal model."""

    stamp_ns: int
    #: (x [m], y [m], yaw [rad] in [-π, π)) of the base in the odom frame.
    pose: tuple[float, float, float]
    #: (v [m/s], ω [rad/s]) in the base frame, over the last odometry period.
    twist: tuple[float, float]
    #: The header stamp minus the true time of the reading (SimConfig.odom_stamp_offset_s).
    stamp_offset_ns: int = 0

    @property
    def available_ns(self) -> int:
        """The true time of the reading, when a driver publishes it [ns]."""
        return self.stamp_ns - self.stamp_offset_ns


@dataclass(frozen=True, slots=True)
class JointEvent:
    """``sensor_msgs/JointState`` of the two wheels (left, right), from the same encoder readings."""

    stamp_ns: int
    #: Cumulative quantised encoder angles [rad].
    positions_rad: tuple[float, float]
    #: Encoder increments over the last odometry period / period [rad/s].
    velocities_rad_s: tuple[float, float]
    #: The header stamp minus the true time of the reading (SimConfig.odom_stamp_offset_s).
    stamp_offset_ns: int = 0

    @property
    def available_ns(self) -> int:
        """The true time of the reading, when a driver publishes it [ns]."""
        return self.stamp_ns - self.stamp_offset_ns


@dataclass(frozen=True, slots=True)
class ScanEvent:
    """``sensor_msgs/LaserScan``: one sweep, stamped with the time of its first beam (plus
    ``stamp_offset_ns``, SimConfig.scan_stamp_offset_s, as a driver that stamps late does),
    on its laser's ``topic`` (its frame is ``scan.frame_id``)."""

    stamp_ns: int
    scan: LaserScanData
    #: The header stamp minus the true time of the first beam.
    stamp_offset_ns: int = 0
    #: The laser's topic in bags: MAIN_SCAN_TOPIC or its SimLaser.topic.
    topic: str = MAIN_SCAN_TOPIC

    @property
    def available_ns(self) -> int:
        """True time of the last beam, when a driver can publish the sweep [ns]."""
        return self.stamp_ns - self.stamp_offset_ns + \
            int(round((self.scan.n_beams - 1) * self.scan.time_increment_s * 1e9))


Event = Union[OdomEvent, JointEvent, ScanEvent]
_KIND_ORDER = {OdomEvent: 0, JointEvent: 1, ScanEvent: 2}


@dataclass(frozen=True)
class Trajectory:
    """The true motion of the base in the world frame, at every physics-step boundary.

    Between boundaries the wheel speeds were constant, so :meth:`pose_at` is exact.
    """

    #: Boundary times [ns], shape (M,), uniformly spaced.
    times_ns: NDArray[np.int64]
    #: True base pose (x, y, yaw) in the world at each boundary, shape (M, 3); yaw unwrapped.
    poses: NDArray[np.float64]
    #: Arc length [m] and turn [rad] of each step, shape (M − 1, 2).
    steps: NDArray[np.float64]

    @property
    def twists(self) -> NDArray[np.float64]:
        """True (v [m/s], ω [rad/s]) of each step, shape (M − 1, 2)."""
        return self.steps / (float(self.times_ns[1] - self.times_ns[0]) * 1e-9)

    def pose_at(self, t_ns: ArrayLike) -> NDArray[np.float64]:
        """True base pose in the world at any times within the trajectory, shape (..., 3)."""
        t = np.asarray(t_ns, dtype=np.int64)
        step_ns = int(self.times_ns[1] - self.times_ns[0])
        if t.size and (t.min() < self.times_ns[0] or t.max() > self.times_ns[-1]):
            raise ValueError(f'times outside the trajectory [{self.times_ns[0]}, {self.times_ns[-1]}] ns')
        rel = t - self.times_ns[0]
        idx = np.minimum(rel // step_ns, self.steps.shape[0] - 1)
        frac = (rel - idx * step_ns) / step_ns
        return advance_along_arcs(self.poses[idx], frac * self.steps[idx, 0], frac * self.steps[idx, 1])

    def in_start_frame(self) -> NDArray[np.float64]:
        """The poses relative to the start pose (the odom frame of a perfect odometry), (M, 3);
        yaw unwrapped."""
        x0, y0, th0 = self.poses[0]
        c, s = math.cos(th0), math.sin(th0)
        dx, dy = self.poses[:, 0] - x0, self.poses[:, 1] - y0
        return np.column_stack([c * dx + s * dy, -s * dx + c * dy, self.poses[:, 2] - th0])


def laser_poses(base_poses: NDArray[np.float64], config: SimConfig, *,
                since_start_ns: ArrayLike | None = None) -> NDArray[np.float64]:
    """World poses of the laser ``base ⊕ ℓ`` for base poses ``(..., 3)``: with the true
    laser pose ℓ at the start of the drive, or at ``since_start_ns`` (times since the start
    [ns], the shape of ``base_poses[..., 0]``) when given and the laser pose changes."""
    if since_start_ns is None or config.change_parameter not in LASER_PARAMETERS:
        lx, ly, lth = config.laser_pose
    else:
        lx, ly, lth = np.moveaxis(config.laser_pose_at_ns(since_start_ns), -1, 0)
    c, s = np.cos(base_poses[..., 2]), np.sin(base_poses[..., 2])
    return np.stack([base_poses[..., 0] + c * lx - s * ly, base_poses[..., 1] + s * lx + c * ly,
                     base_poses[..., 2] + lth], axis=-1)


@dataclass(frozen=True)
class Chunk:
    """What one :meth:`Simulator.advance` produced."""

    events: list[Event]
    trajectory: Trajectory
    slip_episodes: list[SlipEpisode]
    commands: list[CommandRecord]


class Simulator:
    """The simulated robot in its world; :meth:`advance` runs it forward chunk by chunk."""

    def __init__(self, config: SimConfig = SimConfig(), *, world: NDArray[np.float64] | None = None,
                 start_ns: int = DEFAULT_START_NS) -> None:
        if isinstance(start_ns, bool) or not isinstance(start_ns, (int, np.integer)) or start_ns < 0:
            raise ValueError(f'start_ns must be a non-negative integer [ns], got {start_ns!r}')
        self.config = config
        self.world = world_mod.default_world() if world is None else _check_world(world)
        start_clearance = float(world_mod.clearance(self.world, [config.start_pose[:2]])[0])
        if start_clearance < config.robot_radius_m + config.safety_margin_m:
            raise ValueError(f'the start pose {config.start_pose} is {start_clearance:.3f} m from a wall; '
                             f'the driver needs robot_radius_m + safety_margin_m = '
                             f'{config.robot_radius_m + config.safety_margin_m:.3f} m')
        self.start_ns = int(start_ns)
        # Laser i draws its noise from child 2 + i: the others' streams do not depend on it.
        driver_rng, slip_rng, *laser_rngs = (np.random.default_rng(s) for s in
                                             np.random.SeedSequence(config.seed).spawn(
                                                 2 + config.lasers))
        driver_class = NavigationDriver if config.driver == 'navigation' else TeleopDriver
        self._driver = driver_class(self.world, config, driver_rng)
        self._slips = SlipProcess(config, slip_rng, self.start_ns)
        self._odometry = NominalOdometry(config)
        self._step_ns = config.physics_step_ns
        self._time_ns = self.start_ns
        self._pose = config.start_pose
        self._encoder_rad = np.zeros(2)
        self._active_slips: list[SlipEpisode] = []
        self._history: Trajectory | None = None  # the previous chunk, for sweeps that straddle
        topics = [truth['topic'] for truth in config.laser_truths().values()]
        self._lasers = [_Laser(config.laser_config(i), rng, topic)
                        for i, (rng, topic) in enumerate(zip(laser_rngs, topics))]
        chunk_ns = max(CHUNK_S * 1e9, *(2.0 * las.config.scan_period_ns for las in self._lasers))
        self.chunk_ns = int(math.ceil(chunk_ns / config.odom_period_ns)) * config.odom_period_ns

    @property
    def time_ns(self) -> int:
        """Simulated time reached so far [ns]."""
        return self._time_ns

    def advance(self, until_ns: int) -> Chunk:
        """Run the physics to ``until_ns``, rounded up to a whole physics step, and return the
        events that became available since the previous call (for the first call, from the
        start, including the first odometry sample)."""
        begin_ns = self._time_ns
        n_steps = max(0, math.ceil((until_ns - begin_ns) / self._step_ns))
        self.config.check_change_until((begin_ns + n_steps * self._step_ns - self.start_ns) * 1e-9)
        trajectory, wheel_rad = self._run_physics(n_steps)
        new_slips = self._slips.episodes_until(self._time_ns)
        self._active_slips = [ep for ep in self._active_slips if ep.end_ns > begin_ns] + new_slips
        events: list[Event] = self._odometry_events(trajectory.times_ns, wheel_rad,
                                                    first=begin_ns == self.start_ns)
        events += self._scan_events(trajectory)
        events.sort(key=lambda e: (e.available_ns, _KIND_ORDER[type(e)]))
        commands = list(self._driver.log)
        self._driver.log.clear()
        return Chunk(events=events, trajectory=trajectory, slip_episodes=new_slips, commands=commands)

    # --- physics: driver, true kinematics ---
    def _run_physics(self, n_steps: int) -> tuple[Trajectory, NDArray[np.float64]]:
        c = self.config
        dt_s = self._step_ns * 1e-9
        times = self._time_ns + self._step_ns * np.arange(n_steps + 1, dtype=np.int64)
        poses = np.empty((n_steps + 1, 3))
        steps = np.empty((n_steps, 2))
        wheel_rad = np.empty((n_steps, 2))  # ground rotation of each wheel per step
        # The true wheel geometry at each step's start (the same floats all along without a change).
        geometry = c.wheel_geometry_at_ns(times[:-1] - self.start_ns).tolist()
        x, y, th = self._pose
        poses[0] = self._pose
        for i in range(n_steps):
            v, w = self._driver.step(int(times[i]), (x, y, th), dt_s)
            left, right = wheel_speeds_for_twist(v, w, radius_m=c.nominal_wheel_radius_m,
                                                 wheel_base_m=c.nominal_wheel_base_m)
            dl, dr = left * dt_s, right * dt_s
            radius_left_m, radius_right_m, wheel_base_m = geometry[i]
            ds = 0.5 * (radius_left_m * dl + radius_right_m * dr)
            dth = (radius_right_m * dr - radius_left_m * dl) / wheel_base_m
            x, y, th = step_pose(x, y, th, ds, dth)
            poses[i + 1] = (x, y, th)
            steps[i] = (ds, dth)
            wheel_rad[i] = (dl, dr)
        self._pose = (x, y, th)
        self._time_ns = int(times[-1])
        return Trajectory(times_ns=times, poses=poses, steps=steps), wheel_rad

    # --- encoders and the robot's own odometry ---
    def _odometry_events(self, times_ns: NDArray[np.int64], wheel_rad: NDArray[np.float64], *,
                         first: bool) -> list[Event]:
        c = self.config
        gain = encoder_gain(times_ns[:-1] + self._step_ns // 2, self._active_slips)
        encoder = self._encoder_rad + np.vstack([np.zeros((1, 2)), np.cumsum(wheel_rad * gain, axis=0)])
        self._encoder_rad = encoder[-1].copy()
        on_odom_tick = (times_ns - self.start_ns) % c.odom_period_ns == 0
        on_odom_tick[0] = first  # the chunk's first boundary was the previous chunk's last
        stamps = times_ns[on_odom_tick]
        if stamps.size == 0:
            return []
        positions = quantise(encoder[on_odom_tick], c.encoder_ticks_per_rev)
        poses, twists, velocities = self._odometry.update(positions, c.odom_period_ns * 1e-9)
        events: list[Event] = []
        for t, p, tw, q, qd in zip(stamps.tolist(), poses.tolist(), twists.tolist(),
                                   positions.tolist(), velocities.tolist()):
            events.append(OdomEvent(t + c.odom_stamp_offset_ns, tuple(p), tuple(tw),
                                    c.odom_stamp_offset_ns))
            events.append(JointEvent(t + c.odom_stamp_offset_ns, tuple(q), tuple(qd),
                                     c.odom_stamp_offset_ns))
        return events

    # --- the lasers ---
    def _scan_events(self, trajectory: Trajectory) -> list[Event]:
        span = trajectory if self._history is None else \
            join_trajectories([self._history, trajectory])
        self._history = trajectory
        return [event for las in self._lasers
                for event in las.scan_events(span, self.world, self.start_ns)]


class _Laser:
    """One laser of the Simulator: its config (:meth:`SimConfig.laser_config`), its own noise
    generator, and the sweeps emitted so far."""

    def __init__(self, config: SimConfig, rng: np.random.Generator, topic: str) -> None:
        self.config, self._rng, self._topic = config, rng, topic
        self._next_scan = 0
        self._beam_angles = laser.beam_angles_rad(config)
        self._beam_offsets_ns = laser.beam_offsets_ns(config)

    def scan_events(self, span: Trajectory, world: NDArray[np.float64],
                    start_ns: int) -> list[ScanEvent]:
        """The sweeps whose last beam has fired within ``span`` (which covers their first)."""
        c = self.config
        first_stamp = start_ns + int(round(c.scan_start_offset_s * 1e9))
        last_offset = int(self._beam_offsets_ns[-1])
        limit = int(span.times_ns[-1])
        stamps = []
        while True:
            stamp = first_stamp + self._next_scan * c.scan_period_ns
            if stamp + last_offset > limit:
                break
            stamps.append(stamp)
            self._next_scan += 1
        if not stamps:
            return []
        beam_times = np.asarray(stamps, dtype=np.int64)[:, None] + self._beam_offsets_ns[None, :]
        beam_times = beam_times.reshape(-1)
        poses = laser_poses(span.pose_at(beam_times), c, since_start_ns=beam_times - start_ns)
        angles = np.tile(self._beam_angles, len(stamps))
        ranges = laser.true_ranges_m(world, poses, angles).reshape(len(stamps), -1)
        off = c.scan_stamp_offset_ns
        return [ScanEvent(stamp + off, laser.make_scan(stamp + off,
                                                       laser.corrupt(r, c, self._rng), c), off,
                          self._topic)
                for stamp, r in zip(stamps, ranges)]


def _check_world(world: ArrayLike) -> NDArray[np.float64]:
    w = np.asarray(world, dtype=float)
    if w.ndim != 2 or w.shape[1] != 4 or w.shape[0] == 0 or not np.isfinite(w).all():
        raise ValueError(f'a world is a finite array of wall segments (S, 4), got shape {w.shape}')
    return w


def join_trajectories(pieces: Sequence[Trajectory]) -> Trajectory:
    """Concatenate consecutive trajectories (each starts where the one before ends) in one
    copy: chunk by chunk, a 20-minute drive would copy its history once per chunk."""
    for a, b in zip(pieces, pieces[1:]):
        if a.times_ns[-1] != b.times_ns[0]:
            raise ValueError('trajectories are not consecutive')
    first = pieces[0]
    return Trajectory(times_ns=np.concatenate([first.times_ns] + [p.times_ns[1:] for p in pieces[1:]]),
                      poses=np.vstack([first.poses] + [p.poses[1:] for p in pieces[1:]]),
                      steps=np.vstack([p.steps for p in pieces]))


def _end_ns(duration_s: float, start_ns: int) -> int:
    if isinstance(duration_s, bool) or not isinstance(duration_s, (int, float)) \
            or not math.isfinite(duration_s) or duration_s <= 0.0:
        raise ValueError(f'duration_s must be a positive finite number of seconds, got {duration_s!r}')
    return int(start_ns) + int(round(duration_s * 1e9))


def iter_chunks(duration_s: float, config: SimConfig = SimConfig(), *,
                start_ns: int = DEFAULT_START_NS,
                world: NDArray[np.float64] | None = None) -> Iterator[Chunk]:
    """The drive chunk by chunk (about :data:`CHUNK_S` each), events with ``available_ns`` ≤ the end.

    The arguments are checked at once (ValueError), the drive is simulated lazily."""
    end_ns = _end_ns(duration_s, start_ns)
    config.check_change_until(duration_s)
    return _chunks(Simulator(config, world=world, start_ns=start_ns), end_ns)


def _chunks(sim: Simulator, end_ns: int) -> Iterator[Chunk]:
    while sim.time_ns < end_ns:
        chunk = sim.advance(min(sim.time_ns + sim.chunk_ns, end_ns))
        if sim.time_ns > end_ns:  # the last physics step ends after the requested end
            chunk.events[:] = [e for e in chunk.events if e.available_ns <= end_ns]
        yield chunk


def iter_events(duration_s: float, config: SimConfig = SimConfig(), *,
                start_ns: int = DEFAULT_START_NS,
                world: NDArray[np.float64] | None = None) -> Iterator[Event]:
    """The same events as :func:`generate`, produced lazily in bounded memory (any duration);
    the arguments are checked at once (ValueError)."""
    chunks = iter_chunks(duration_s, config, start_ns=start_ns, world=world)
    return (event for chunk in chunks for event in chunk.events)


@dataclass(frozen=True)
class SimStream:
    """A whole simulated drive: its events in order and the ground truth behind them."""

    events: tuple[Event, ...]
    #: The true values of the six calibrated parameters (wheel_radius_left, wheel_radius_right,
    #: wheel_base [m], laser_x, laser_y [m], laser_yaw [rad]) at the start (:meth:`truth_at`
    #: for later ones, when SimConfig.change_parameter changes one).
    truth: Mapping[str, float]
    #: The values the robot's odometry uses (wheel_radius, wheel_base [m]).
    nominal: Mapping[str, float]
    trajectory: Trajectory
    slip_episodes: tuple[SlipEpisode, ...]
    commands: tuple[CommandRecord, ...]
    config: SimConfig
    world: NDArray[np.float64] = field(repr=False)
    start_ns: int = 0
    end_ns: int = 0

    def __iter__(self) -> Iterator[Event]:
        return iter(self.events)

    def __len__(self) -> int:
        return len(self.events)

    def of_type(self, kind: type) -> list:
        """The events of one kind (OdomEvent, JointEvent or ScanEvent), in order."""
        return [e for e in self.events if isinstance(e, kind)]

    def truth_at(self, t_ns: int) -> dict[str, float]:
        """The six true values at a stamp ``t_ns`` [ns] (``truth`` holds those at the start)."""
        return self.config.truth_at_ns(int(t_ns) - self.start_ns)

    def laser_pose_at(self, t_ns: ArrayLike, *, laser_index: int = 0) -> NDArray[np.float64]:
        """True world pose (x, y, yaw) of a laser (0 the main one, i
        ``config.extra_lasers[i - 1]``) at times within the drive, shape (..., 3)."""
        t = np.asarray(t_ns, dtype=np.int64)
        return laser_poses(self.trajectory.pose_at(t), self.config.laser_config(laser_index),
                           since_start_ns=t - self.start_ns)

    def slipping(self, t_ns: ArrayLike) -> NDArray[np.bool_]:
        """Whether a wheel slips at each time."""
        t = np.asarray(t_ns, dtype=np.int64)
        out = np.zeros(t.shape, dtype=bool)
        for ep in self.slip_episodes:
            out |= ep.contains(t)
        return out


def generate(duration_s: float, config: SimConfig = SimConfig(), *,
             start_ns: int = DEFAULT_START_NS,
             world: NDArray[np.float64] | None = None) -> SimStream:
    """Simulate ``duration_s`` of driving (``config.driver``); deterministic for ``config.seed``.

    ``world`` defaults to :func:`world.default_world`. Everything is kept in memory; for long
    drives use :func:`iter_events`, which yields the same events.
    """
    events: list[Event] = []
    trajectories: list[Trajectory] = []
    slips: list[SlipEpisode] = []
    commands: list[CommandRecord] = []
    sim_world = world_mod.default_world() if world is None else world
    for chunk in iter_chunks(duration_s, config, start_ns=start_ns, world=sim_world):
        events += chunk.events
        trajectories.append(chunk.trajectory)
        slips += chunk.slip_episodes
        commands += chunk.commands
    trajectory = join_trajectories(trajectories)
    return SimStream(events=tuple(events), truth=MappingProxyType(config.truth()),
                     nominal=MappingProxyType(config.nominal()), trajectory=trajectory,
                     slip_episodes=tuple(slips), commands=tuple(commands), config=config,
                     world=np.asarray(sim_world, dtype=float), start_ns=int(start_ns),
                     end_ns=_end_ns(duration_s, start_ns))

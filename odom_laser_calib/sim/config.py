"""SimConfig: every setting of the simulated robot, its sensors and its driver, with defaults.

Each field carries its :class:`~odom_laser_calib.parameters.ParamSpec` (description, unit,
inclusive valid range) in its metadata, collected in :data:`SIM_PARAMETERS`; the dataclass
validates itself with them as the calibration node's parameters are validated, and the ROS
node (``sim.node``) declares its parameters from them, so the numbers live in one place.
The defaults model a small indoor robot whose odometry uses round nominal values while the
true ones differ by a few percent, with a cheap 360° laser (10 Hz, 360 beams, 12 m);
:data:`LIDAR_270_40HZ` is a 1081-beam 270° 40 Hz scanner.

One true parameter may change during the drive (``change_parameter``): by ``change_step`` at
``change_at_s`` and then by ``change_rate_per_s`` per second (a ramp), as a tyre wears or a
laser mount is knocked; :meth:`SimConfig.truth_at` gives the six true values at any time.

More lasers may ride on the robot (``extra_lasers``, :class:`SimLaser`: pose, rate, beams,
field of view and timing of their own; noise, dropouts, range limits and sweep timing of the
main laser); :func:`with_lasers` adds the presets :data:`REAR_LASER` and :data:`TOP_LASER`.
The main laser stays what the other fields describe, on :data:`MAIN_SCAN_TOPIC`; the
``change_parameter`` moves the main laser only. ``extra_lasers`` is no ROS parameter (the sim
node's ``lasers`` picks a preset).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, fields, replace
from typing import Any, ClassVar, Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

from odom_laser_calib.parameters import ParamSpec


def _param(default: Any, description: str, *, lo: float | None = None,
           hi: float | None = None, choices: tuple[str, ...] = ()) -> Any:
    """A field whose metadata ``'spec'`` is its :class:`ParamSpec` (named after the class is
    made, in :data:`SIM_PARAMETERS`); a trailing ``[unit]`` of ``description`` is its unit."""
    unit = ''
    if description.endswith(']') and ' [' in description:
        description, _, unit = description[:-1].rpartition(' [')
    return field(default=default, metadata={'spec': ParamSpec('', default, description, unit,
                                                              lo, hi, choices)})


#: The drivers: random calibration manoeuvres (sim.driver) or waypoints (sim.navigation).
DRIVERS = ('teleop', 'navigation')
#: Each calibrated parameter (keyed as in :meth:`SimConfig.truth`) → the SimConfig field of
#: its true value at the start of the drive.
TRUTH_FIELDS: Mapping[str, str] = {
    'wheel_radius_left': 'true_wheel_radius_left_m', 'wheel_radius_right': 'true_wheel_radius_right_m',
    'wheel_base': 'true_wheel_base_m', 'laser_x': 'laser_x_m', 'laser_y': 'laser_y_m',
    'laser_yaw': 'laser_yaw_rad'}
#: The parameters of the wheels (the physics) and of the laser pose (the scans).
WHEEL_PARAMETERS = ('wheel_radius_left', 'wheel_radius_right', 'wheel_base')
LASER_PARAMETERS = ('laser_x', 'laser_y', 'laser_yaw')
#: The main laser's topic (in bags; the sim node publishes the relative ``scan``).
MAIN_SCAN_TOPIC = '/scan'


@dataclass(frozen=True, kw_only=True)
class SimLaser:
    """One more laser on the simulated robot: its true pose, sweeps and names. Range noise,
    invalid beams, range limits and ``sweep_time_fraction`` are the main laser's."""

    frame_id: str
    #: Its topic in bags (the sim node publishes it relative, without the leading '/').
    topic: str
    x_m: float
    y_m: float
    yaw_rad: float
    rate_hz: float
    beams: int
    fov_rad: float
    #: Delay of its first sweep after the first odometry message [s].
    start_offset_s: float = 0.0
    #: Added to each of its scan header stamps [s].
    stamp_offset_s: float = 0.0

    #: The SimConfig field each field stands for (validated as that field).
    FIELDS: ClassVar[Mapping[str, str]] = {
        'frame_id': 'laser_frame_id', 'x_m': 'laser_x_m', 'y_m': 'laser_y_m',
        'yaw_rad': 'laser_yaw_rad', 'rate_hz': 'scan_rate_hz', 'beams': 'scan_beams',
        'fov_rad': 'scan_fov_rad', 'start_offset_s': 'scan_start_offset_s',
        'stamp_offset_s': 'scan_stamp_offset_s'}

    def __post_init__(self) -> None:
        if not self.topic.startswith('/') or len(self.topic) < 2:
            raise ValueError(f'SimLaser.topic must be an absolute topic name, got {self.topic!r}')


#: Fields that bound an interval from below and above.
_MIN_MAX_PAIRS = (('slip_duration_min_s', 'slip_duration_max_s'), ('slip_excess_min', 'slip_excess_max'),
                  ('command_min_s', 'command_max_s'), ('stop_min_s', 'stop_max_s'))


@dataclass(frozen=True, kw_only=True)
class SimConfig:
    """Ground truth, nominal values, sensors, driver and names of one simulated robot."""

    # --- the true robot (what the calibration should find) ---
    true_wheel_radius_left_m: float = _param(0.0485, 'True left wheel radius [m]', lo=0.005, hi=1.0)
    true_wheel_radius_right_m: float = _param(0.0510, 'True right wheel radius [m]', lo=0.005, hi=1.0)
    true_wheel_base_m: float = _param(0.331, 'True distance between the wheels [m]', lo=0.05, hi=3.0)
    laser_x_m: float = _param(0.12, 'True laser position on the robot, forward [m]', lo=-2.0, hi=2.0)
    laser_y_m: float = _param(-0.04, 'True laser position on the robot, left [m]', lo=-2.0, hi=2.0)
    laser_yaw_rad: float = _param(math.radians(3.0), 'True laser yaw on the robot [rad]',
                                  lo=-math.pi, hi=math.pi)
    # --- what the robot's own odometry believes ---
    nominal_wheel_radius_m: float = _param(0.05, 'Nominal wheel radius used by the odometry [m]',
                                           lo=0.005, hi=1.0)
    nominal_wheel_base_m: float = _param(0.30, 'Nominal wheel base used by the odometry [m]',
                                         lo=0.05, hi=3.0)
    # --- encoders and odometry ---
    encoder_ticks_per_rev: int = _param(4096, 'Encoder ticks per wheel revolution', lo=1, hi=10_000_000)
    odom_rate_hz: float = _param(50.0, 'Rate of odometry and joint states [Hz]', lo=1.0, hi=1000.0)
    physics_substeps: int = _param(4, 'Physics steps per odometry period (wheel speeds are '
                                      'constant within a step)', lo=1, hi=100)
    # --- wheel slip ---
    slip_episodes_per_minute: float = _param(2.0, 'Mean rate of wheel-slip episodes [1/min]',
                                             lo=0.0, hi=600.0)
    slip_duration_min_s: float = _param(0.3, 'Shortest slip episode [s]', lo=0.0, hi=60.0)
    slip_duration_max_s: float = _param(1.0, 'Longest slip episode [s]', lo=0.0, hi=60.0)
    slip_excess_min: float = _param(0.15, 'Least extra encoder rotation of the slipping wheel, '
                                          'as a fraction of the ground motion', lo=0.0, hi=10.0)
    slip_excess_max: float = _param(0.40, 'Most extra encoder rotation of the slipping wheel',
                                    lo=0.0, hi=10.0)
    # --- laser ---
    scan_rate_hz: float = _param(10.0, 'Laser sweeps per second [Hz]', lo=0.5, hi=200.0)
    scan_beams: int = _param(360, 'Beams per sweep', lo=2, hi=100_000)
    scan_fov_rad: float = _param(2.0 * math.pi, 'Field of view of a sweep, centred forward [rad]',
                                 lo=0.01, hi=2.0 * math.pi)
    scan_start_offset_s: float = _param(0.0037, 'Delay of the first sweep after the first '
                                                'odometry message [s]', lo=0.0, hi=10.0)
    sweep_time_fraction: float = _param(1.0, 'Time between beams as a fraction of the spinning '
                                             'mirror value, angle_increment / (2 pi scan_rate): '
                                             '0 = every beam at the stamp (no sweep)', lo=0.0, hi=1.0)
    range_min_m: float = _param(0.05, 'Shortest valid range [m]', lo=0.0, hi=10.0)
    range_max_m: float = _param(12.0, 'Longest valid range; farther walls give +inf [m]',
                                lo=0.1, hi=1000.0)
    range_noise_std_m: float = _param(0.01, 'Gaussian range noise, 1 sigma [m]', lo=0.0, hi=1.0)
    invalid_beam_fraction: float = _param(0.03, 'Fraction of beams replaced by NaN, +inf or 0',
                                          lo=0.0, hi=1.0)
    # --- stamps (a driver's timing errors) ---
    scan_stamp_offset_s: float = _param(0.0, 'Added to each scan header stamp: its first beam\'s '
                                             'true time plus this (+0.03: stamped on receipt) [s]',
                                        lo=-1.0, hi=1.0)
    odom_stamp_offset_s: float = _param(0.0, 'Added to each odometry and joint-state header '
                                             'stamp [s]', lo=-1.0, hi=1.0)
    # --- the teleop driver ---
    max_linear_speed_m_s: float = _param(0.5, 'Fastest forward or backward speed [m/s]', lo=0.01, hi=5.0)
    max_angular_speed_rad_s: float = _param(1.2, 'Fastest turn rate [rad/s]', lo=0.01, hi=10.0)
    linear_accel_m_s2: float = _param(0.6, 'Acceleration limit [m/s^2]', lo=0.01, hi=20.0)
    angular_accel_rad_s2: float = _param(2.0, 'Angular acceleration limit [rad/s^2]', lo=0.01, hi=50.0)
    command_min_s: float = _param(1.0, 'Shortest time a motion command is held [s]', lo=0.05, hi=60.0)
    command_max_s: float = _param(3.0, 'Longest time a motion command is held [s]', lo=0.05, hi=60.0)
    stop_probability: float = _param(0.12, 'Probability that the next command is a stop',
                                     lo=0.0, hi=1.0)
    stop_min_s: float = _param(0.5, 'Shortest stop [s]', lo=0.05, hi=60.0)
    stop_max_s: float = _param(1.5, 'Longest stop [s]', lo=0.05, hi=60.0)
    robot_radius_m: float = _param(0.25, 'Radius of the circular footprint [m]', lo=0.01, hi=3.0)
    safety_margin_m: float = _param(0.15, 'Extra clearance the driver keeps from walls [m]',
                                    lo=0.0, hi=3.0)
    lookahead_s: float = _param(1.5, 'How far ahead the driver checks a command before braking [s]',
                                lo=0.1, hi=20.0)
    start_x_m: float = _param(0.5, 'True start position in the world, x [m]', lo=-1e6, hi=1e6)
    start_y_m: float = _param(-0.5, 'True start position in the world, y [m]', lo=-1e6, hi=1e6)
    start_yaw_rad: float = _param(0.3, 'True start heading in the world [rad]', lo=-math.pi, hi=math.pi)
    driver: str = _param('teleop', 'How the robot is driven: teleop (random calibration '
                                   'manoeuvres) or navigation (waypoints, gentle curves, few '
                                   'turns in place)', choices=DRIVERS)
    # --- a true parameter that changes during the drive ---
    change_parameter: str = _param('', "The true parameter that changes during the drive "
                                       "('' = none), named as in the calibration results",
                                   choices=('',) + tuple(TRUTH_FIELDS))
    change_at_s: float = _param(0.0, 'When it changes, after the start of the drive [s]',
                                lo=0.0, hi=1.0e7)
    change_step: float = _param(0.0, 'Added to its true value at change_at_s, in its unit '
                                     '[m or rad]', lo=-1.0, hi=1.0)
    change_rate_per_s: float = _param(0.0, 'Added to its true value per second after '
                                           'change_at_s, a ramp [m/s or rad/s]', lo=-1.0, hi=1.0)
    seed: int = _param(0, 'Seed of every random choice (driver, slip, noise)', lo=0, hi=2**63 - 1)
    # --- names ---
    odom_frame_id: str = _param('odom', 'Frame of the odometry poses')
    base_frame_id: str = _param('base_link', 'Frame of the robot body')
    laser_frame_id: str = _param('laser', 'Frame of the laser scans')
    left_wheel_joint: str = _param('left_wheel_joint', 'Joint name of the left wheel')
    right_wheel_joint: str = _param('right_wheel_joint', 'Joint name of the right wheel')
    # --- more lasers (no parameter: the sim node's ``lasers`` picks a preset) ---
    extra_lasers: tuple[SimLaser, ...] = ()

    def __post_init__(self) -> None:
        for spec in SIM_PARAMETERS:
            value = getattr(self, spec.name)
            if isinstance(value, float) and not math.isfinite(value):
                raise ValueError(f'SimConfig.{spec.name} must be finite, got {value!r}')
            try:
                checked = spec.check(value)
            except ValueError as exc:
                raise ValueError(f'SimConfig: {exc} ({spec.description})') from exc
            if isinstance(checked, str) and not checked and '' not in spec.choices:
                raise ValueError(f'SimConfig.{spec.name} must be a non-empty string')
            object.__setattr__(self, spec.name, checked)  # an int given for a float: that float
        for short, long_ in _MIN_MAX_PAIRS:
            if getattr(self, short) > getattr(self, long_):
                raise ValueError(f'SimConfig.{short} = {getattr(self, short)} exceeds '
                                 f'SimConfig.{long_} = {getattr(self, long_)}')
        if self.range_min_m >= self.range_max_m:
            raise ValueError(f'SimConfig.range_min_m = {self.range_min_m} must be below '
                             f'range_max_m = {self.range_max_m}')
        if self.scan_fov_rad < 2.0 * math.pi and self.scan_beams < 2:
            raise ValueError('a partial field of view needs at least 2 beams')
        self._check_change()
        self._check_lasers()

    def _check_lasers(self) -> None:
        """Extra lasers are SimLasers, valid as the main laser's fields (:meth:`laser_config`),
        with frames and topics of their own."""
        object.__setattr__(self, 'extra_lasers', tuple(self.extra_lasers))
        frames, topics = [self.laser_frame_id], [MAIN_SCAN_TOPIC]
        for i, extra in enumerate(self.extra_lasers, start=1):
            if not isinstance(extra, SimLaser):
                raise ValueError(f'SimConfig.extra_lasers[{i - 1}] must be a SimLaser, '
                                 f'got {extra!r}')
            try:
                self.laser_config(i)
            except ValueError as exc:
                raise ValueError(f'SimConfig.extra_lasers[{i - 1}] ({extra.frame_id!r}): '
                                 f'{exc}') from exc
            for name, seen, value in (('frame_id', frames, extra.frame_id),
                                      ('topic', topics, extra.topic)):
                if value in seen:
                    raise ValueError(f'SimConfig.extra_lasers[{i - 1}].{name} {value!r} is '
                                     f'another laser\'s already')
                seen.append(value)

    @property
    def lasers(self) -> int:
        """How many lasers the robot carries (the main one and ``extra_lasers``)."""
        return 1 + len(self.extra_lasers)

    def laser_config(self, index: int) -> 'SimConfig':
        """Laser ``index`` (0 the main one, i the extra ``extra_lasers[i - 1]``) as the main
        laser of a config: this one for 0, else a copy with the extra's pose, sweeps, frame
        and timing, no extra lasers and no change (the change moves the main laser only)."""
        if index == 0:
            return self
        extra = self.extra_lasers[index - 1]
        return replace(self, extra_lasers=(), change_parameter='', change_at_s=0.0,
                       change_step=0.0, change_rate_per_s=0.0,
                       **{field_: getattr(extra, name) for name, field_ in SimLaser.FIELDS.items()})

    def laser_truths(self) -> dict[str, dict[str, Any]]:
        """Every laser's true pose on the robot at the start, main first: frame id →
        {topic, laser_x [m], laser_y [m], laser_yaw [rad]}."""
        out = {}
        for i in range(self.lasers):
            c = self.laser_config(i)
            out[c.laser_frame_id] = {
                'topic': MAIN_SCAN_TOPIC if i == 0 else self.extra_lasers[i - 1].topic,
                'laser_x': c.laser_x_m, 'laser_y': c.laser_y_m, 'laser_yaw': c.laser_yaw_rad}
        return out

    def _check_change(self) -> None:
        """A change names its parameter and is not zero; without one, no step or rate; the
        value just after the step lies in the parameter's valid range."""
        step, rate = self.change_step, self.change_rate_per_s
        if not self.change_parameter:
            if step != 0.0 or rate != 0.0:
                raise ValueError(f'SimConfig.change_step = {step!r} and change_rate_per_s = '
                                 f'{rate!r} need a change_parameter (one of '
                                 f'{", ".join(TRUTH_FIELDS)})')
            return
        if step == 0.0 and rate == 0.0:
            raise ValueError(f'SimConfig.change_parameter = {self.change_parameter!r} needs a '
                             f'non-zero change_step or change_rate_per_s')
        self.check_change_until(self.change_at_s)

    def check_change_until(self, duration_s: float) -> None:
        """Raise ValueError if the changing parameter leaves its field's valid range within
        ``duration_s`` of the start (a ramp is linear: its ends are the extremes)."""
        if not self.change_parameter:
            return
        name = TRUTH_FIELDS[self.change_parameter]
        spec = next(s for s in SIM_PARAMETERS if s.name == name)
        for t_s in (self.change_at_s, max(self.change_at_s, float(duration_s))):
            value = self.truth_at(t_s)[self.change_parameter]
            if not spec.min_value <= value <= spec.max_value:
                raise ValueError(
                    f'SimConfig: {self.change_parameter} changes from {getattr(self, name)!r} to '
                    f'{value!r} {spec.unit} at {t_s:g} s (change_step {self.change_step!r}, '
                    f'change_rate_per_s {self.change_rate_per_s!r}), outside the valid range '
                    f'[{spec.min_value:g}, {spec.max_value:g}] {spec.unit} of {name}')

    # --- derived quantities ---
    @property
    def odom_period_ns(self) -> int:
        """Odometry period [ns], a whole number of physics steps (within 1 ns per step of 1/rate)."""
        return self.physics_step_ns * self.physics_substeps

    @property
    def physics_step_ns(self) -> int:
        return int(round(1e9 / (self.odom_rate_hz * self.physics_substeps)))

    @property
    def scan_stamp_offset_ns(self) -> int:
        return int(round(self.scan_stamp_offset_s * 1e9))

    @property
    def odom_stamp_offset_ns(self) -> int:
        return int(round(self.odom_stamp_offset_s * 1e9))

    @property
    def scan_period_ns(self) -> int:
        return int(round(1e9 / self.scan_rate_hz))

    @property
    def full_circle(self) -> bool:
        """True when the beams cover 360° (then the last beam is one increment before the first)."""
        return self.scan_fov_rad >= 2.0 * math.pi - 1e-9

    @property
    def angle_min_rad(self) -> float:
        return -math.pi if self.full_circle else -self.scan_fov_rad / 2.0

    @property
    def angle_increment_rad(self) -> float:
        return self.scan_fov_rad / (self.scan_beams if self.full_circle else self.scan_beams - 1)

    @property
    def time_increment_s(self) -> float:
        """Time between beams [s]: a spinning mirror sweeps 2π per scan period whatever the FOV
        (times ``sweep_time_fraction``, 1 by default)."""
        return self.sweep_time_fraction * self.angle_increment_rad / (2.0 * math.pi) / self.scan_rate_hz

    @property
    def laser_pose(self) -> tuple[float, float, float]:
        """True laser pose (x, y, yaw) on the robot [m, m, rad]."""
        return (self.laser_x_m, self.laser_y_m, self.laser_yaw_rad)

    @property
    def start_pose(self) -> tuple[float, float, float]:
        return (self.start_x_m, self.start_y_m, self.start_yaw_rad)

    def truth(self) -> dict[str, float]:
        """The six calibrated parameters' true values, keyed as in the solver's results."""
        return {'wheel_radius_left': self.true_wheel_radius_left_m,
                'wheel_radius_right': self.true_wheel_radius_right_m,
                'wheel_base': self.true_wheel_base_m, 'laser_x': self.laser_x_m,
                'laser_y': self.laser_y_m, 'laser_yaw': self.laser_yaw_rad}

    @property
    def change_at_ns(self) -> int:
        """When the change happens, after the start of the drive [ns]."""
        return int(round(self.change_at_s * 1e9))

    def value_at_ns(self, parameter: str, since_start_ns: ArrayLike) -> NDArray[np.float64]:
        """True value of one calibrated parameter (a :meth:`truth` key) at times since the
        start of the drive [ns], the shape of ``since_start_ns``: its start value, plus from
        ``change_at_s`` on (inclusive) the step and the ramp if it is the one that changes."""
        if parameter not in TRUTH_FIELDS:
            raise ValueError(f'unknown parameter {parameter!r}; expected one of '
                             f'{", ".join(TRUTH_FIELDS)}')
        t = np.asarray(since_start_ns, dtype=np.int64)
        start = float(getattr(self, TRUTH_FIELDS[parameter]))
        if parameter != self.change_parameter:
            return np.full(t.shape, start)
        elapsed_ns = t - self.change_at_ns
        changed = (start + self.change_step) + self.change_rate_per_s * (np.maximum(elapsed_ns, 0) * 1e-9)
        return np.where(elapsed_ns >= 0, changed, start)

    def truth_at_ns(self, since_start_ns: int) -> dict[str, float]:
        """:meth:`truth_at` with the time in integer nanoseconds since the start."""
        return {name: float(self.value_at_ns(name, since_start_ns)) for name in TRUTH_FIELDS}

    def truth_at(self, t_s_since_start: float) -> dict[str, float]:
        """The six true values at a time since the start of the drive [s] (:meth:`truth` is
        the values at the start)."""
        return self.truth_at_ns(int(round(t_s_since_start * 1e9)))

    def wheel_geometry_at_ns(self, since_start_ns: ArrayLike) -> NDArray[np.float64]:
        """True (r_L, r_R, b) [m] at times since the start [ns], shape (..., 3)."""
        return np.stack([self.value_at_ns(n, since_start_ns) for n in WHEEL_PARAMETERS], axis=-1)

    def laser_pose_at_ns(self, since_start_ns: ArrayLike) -> NDArray[np.float64]:
        """True laser pose (x, y, yaw) on the robot [m, m, rad] at times since the start [ns],
        shape (..., 3)."""
        return np.stack([self.value_at_ns(n, since_start_ns) for n in LASER_PARAMETERS], axis=-1)

    def nominal(self) -> dict[str, float]:
        return {'wheel_radius': self.nominal_wheel_radius_m, 'wheel_base': self.nominal_wheel_base_m}

    def replace(self, **changes: Any) -> 'SimConfig':
        """A copy with some fields changed (validated)."""
        return replace(self, **changes)


#: Every SimConfig field as a parameter (the simulator node declares them under these names).
SIM_PARAMETERS: tuple[ParamSpec, ...] = tuple(
    dataclasses.replace(f.metadata['spec'], name=f.name, field=f.name) for f in fields(SimConfig)
    if 'spec' in f.metadata)


#: Diagonals of the covariances the simulated robot's Odometry messages carry, for (x, y, z,
#: roll, pitch, yaw) and (vx, vy, vz, wx, wy, wz): planar, the unused axes "unknown".
POSE_COVARIANCE_DIAG = (1e-3, 1e-3, 1e6, 1e6, 1e6, 1e-2)
TWIST_COVARIANCE_DIAG = (1e-3, 1e6, 1e6, 1e6, 1e6, 1e-2)

#: A 270° scanner with 1081 beams (0.25°) at 40 Hz and 30 m range, e.g. a Hokuyo UTM-30LX.
LIDAR_270_40HZ: Mapping[str, Any] = {'scan_rate_hz': 40.0, 'scan_beams': 1081,
                                     'scan_fov_rad': math.radians(270.0), 'range_max_m': 30.0}

#: A rear 270° scanner at 15 Hz (811 beams, 1/3°), e.g. a SICK TiM571, facing backwards.
REAR_LASER = SimLaser(frame_id='laser_rear', topic='/scan_rear', x_m=-0.20, y_m=0.05,
                      yaw_rad=math.pi - 0.03, rate_hz=15.0, beams=811,
                      fov_rad=math.radians(270.0), start_offset_s=0.0213)
#: A 360° scanner at 12 Hz (720 beams, 0.5°), mounted on top, turned by -0.5 rad.
TOP_LASER = SimLaser(frame_id='laser_top', topic='/scan_top', x_m=0.02, y_m=0.0, yaw_rad=-0.5,
                     rate_hz=12.0, beams=720, fov_rad=2.0 * math.pi, start_offset_s=0.0411)
#: The extra lasers of :func:`with_lasers`, in order.
PRESET_LASERS: tuple[SimLaser, ...] = (REAR_LASER, TOP_LASER)


def with_lasers(config: SimConfig, n: int) -> SimConfig:
    """``config`` with ``n`` lasers (1 to 1 + len(PRESET_LASERS)): its main laser, then
    :data:`REAR_LASER` (n ≥ 2) and :data:`TOP_LASER` (n = 3) as ``extra_lasers``."""
    if isinstance(n, bool) or not isinstance(n, int) or not 1 <= n <= 1 + len(PRESET_LASERS):
        raise ValueError(f'the simulated robot carries 1 to {1 + len(PRESET_LASERS)} lasers, '
                         f'got {n!r}')
    return config.replace(extra_lasers=PRESET_LASERS[:n - 1])

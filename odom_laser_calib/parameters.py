"""The node's ROS parameters: name, where its default lives, description, unit and range.

Pure data (no rclpy): the node declares every entry with a descriptor built from it, the
README documents every entry, and a test checks that the two agree. Defaults come from the
dataclasses in :mod:`config`, the one place they live. :class:`ParamSpec` is also the type
of the simulator's parameters; :func:`check_values` is the one check of given values (names,
types, choices, ranges) that ``build_configs``, the params-file reader and the simulator use.
"""
from __future__ import annotations

import dataclasses
import difflib
import math
import numbers
from dataclasses import dataclass
from typing import Any, Iterable, Mapping

from odom_laser_calib.config import (
    BAG_UPDATE_MIN_GROWTH,
    ConvergenceConfig,
    EstimatorConfig,
    IcpConfig,
    InputConfig,
    MONITOR_KEYFRAMES,
    KeyframeConfig,
    MonitorConfig,
    NodeConfig,
    OdometryConfig,
    PlausibilityConfig,
    ScanConfig,
    TimeOffsetConfig,
)

#: The calibration node's default name (``ros2 run … --ros-args -r __node:=other`` renames it).
NODE_NAME = 'odom_laser_calib'

#: Where the unknown-name message sends a user for the valid names.
HELP_HINT = 'calibration_node --help lists them all'

#: Section name → the dataclass holding that section's defaults.
SECTIONS: dict[str, type] = {'odometry': OdometryConfig, 'keyframes': KeyframeConfig,
                             'estimator': EstimatorConfig, 'icp': IcpConfig,
                             'scan': ScanConfig, 'input': InputConfig,
                             'time_offset': TimeOffsetConfig,
                             'plausibility': PlausibilityConfig, 'node': NodeConfig,
                             'convergence': ConvergenceConfig}
#: The drift monitor's own section (:data:`MONITOR_PARAMETERS`; not in build_configs).
MONITOR_SECTION = 'monitor'
#: The monitor node's default name.
MONITOR_NODE_NAME = 'odom_laser_calib_monitor'


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: the one description of it that the node's declarations, the params-file
    reader, :func:`build_configs`, the simulator and the README all use.

    The default's type is the parameter's (bool, int, float or str); ``min_value`` and
    ``max_value`` bound a number (inclusive, in ``unit``), ``choices`` a string; ``mutable``
    parameters may change while the node runs. ``section``/``field`` name the config
    dataclass attribute it sets (the simulator's: '' and the SimConfig field).
    """

    name: str
    default: Any
    description: str
    unit: str = ''
    min_value: float | None = None
    max_value: float | None = None
    choices: tuple[str, ...] = ()
    mutable: bool = False
    section: str = ''
    field: str = ''

    def check(self, value: Any) -> Any:
        """``value`` as this parameter's type (an int for a float becomes that float); raises
        ValueError naming the parameter when its type, choice or range is wrong."""
        return check_value(self, value)


def check_value(spec: ParamSpec, value: Any, *, ranges: bool = True) -> Any:
    """See :meth:`ParamSpec.check` (``ranges`` False: the type and choices only, for rclpy
    to check the range with the descriptor). bool is not an int; NaN is no number."""
    where = f'parameter {spec.name}'
    if isinstance(spec.default, bool):
        if not isinstance(value, bool):
            raise ValueError(f'{where} must be true or false, got {value!r}')
        return value
    if isinstance(spec.default, str):
        if not isinstance(value, str):
            raise ValueError(f'{where} must be a string, got {value!r}')
        if spec.choices and value not in spec.choices:
            raise ValueError(f'{where} is {value!r}; expected one of {", ".join(spec.choices)}')
        return value
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        kind = 'an integer' if isinstance(spec.default, int) else 'a number'
        raise ValueError(f'{where} must be {kind}, got {value!r}')
    if isinstance(spec.default, int):
        if not isinstance(value, numbers.Integral):
            raise ValueError(f'{where} must be an integer, got {value!r}')
        value = int(value)
    else:
        value = float(value)
        if math.isnan(value):
            raise ValueError(f'{where} must not be NaN')
    lo, hi = spec.min_value, spec.max_value
    if ranges and ((lo is not None and value < lo) or (hi is not None and value > hi)):
        unit = f' {spec.unit}' if spec.unit else ''
        raise ValueError(f'{where} = {value!r} is outside [{lo:g}, {hi:g}]{unit}')
    return value


def check_values(values: Mapping[str, Any], specs: Iterable[ParamSpec], *,
                 node: str = NODE_NAME, hint: str = HELP_HINT,
                 ranges: bool = True) -> dict[str, Any]:
    """``values`` by name, each checked by its spec (:func:`check_value`). Raises ValueError
    with :func:`unknown_parameters_message` for names no spec has, then for the first bad
    value."""
    by_name = {s.name: s for s in specs}
    message = unknown_parameters_message(set(values) - set(by_name), by_name, node=node,
                                         hint=hint)
    if message:
        raise ValueError(message)
    return {name: check_value(by_name[name], value, ranges=ranges)
            for name, value in values.items()}


#: The parameters that may change while the node runs, with every convergence.* (all others
#: are read-only).
_MUTABLE = frozenset({'output.directory', 'output.save_implausible'})


def _p(name: str, section: str, field: str, description: str, unit: str = '',
       lo: float | None = None, hi: float | None = None,
       choices: tuple[str, ...] = ()) -> ParamSpec:
    """A node parameter whose default is that of ``SECTIONS[section]().field`` (config.py)."""
    defaults = MonitorConfig() if section == MONITOR_SECTION else SECTIONS[section]()
    return ParamSpec(name, getattr(defaults, field), description, unit, lo, hi,
                     choices, mutable=name in _MUTABLE or section == 'convergence',
                     section=section, field=field)


PARAMETERS: tuple[ParamSpec, ...] = (
    _p('odometry.source', 'odometry', 'source',
       "where wheel rotations come from: 'odom' or 'joint_states'", choices=('odom', 'joint_states')),
    _p('odometry.nominal_wheel_radius', 'odometry', 'nominal_wheel_radius_m',
       'wheel radius the robot odometry uses', 'm', 0.001, 10.0),
    _p('odometry.nominal_wheel_base', 'odometry', 'nominal_wheel_base_m',
       'wheel base the robot odometry uses', 'm', 0.01, 20.0),
    _p('odometry.left_wheel_joint', 'odometry', 'left_wheel_joint',
       'JointState name of the left wheel joint (source joint_states)'),
    _p('odometry.right_wheel_joint', 'odometry', 'right_wheel_joint',
       'JointState name of the right wheel joint (source joint_states)'),
    _p('odometry.reliability', 'node', 'odometry_reliability',
       "QoS reliability of the odometry subscription: 'auto' (reliable; best effort once a "
       "best-effort publisher appears), 'reliable' or 'best_effort'",
       choices=('auto', 'reliable', 'best_effort')),
    _p('odometry.max_gap', 'odometry', 'max_gap_s',
       'odometry messages farther apart are a gap; intervals spanning it are dropped', 's',
       0.001, 10.0),
    _p('odometry.max_gap_periods', 'odometry', 'max_gap_periods',
       'and farther apart than this many of the stream median periods (a steady slow stream '
       'is not all gaps)', 'periods', 1.0, 100.0),
    _p('odometry.max_period', 'odometry', 'max_period_s',
       'odometry whose median period is longer is refused (scans dropped, counted and '
       'warned about): its wheel speeds cannot be interpolated', 's', 0.01, 10.0),
    _p('odometry.max_wheel_speed', 'odometry', 'max_wheel_speed_mps',
       'an odometry message whose wheels would have moved faster since the last one (over at '
       'least 0.1 s) is a glitch: dropped and counted (odometry_jump); '
       'input.time_jump_messages in a row restart the odometry there (odometry_restart)',
       'm/s', 0.1, 1000.0),
    _p('odometry.max_wait', 'odometry', 'max_wait_s',
       'a scan waits this long (data time) for odometry covering its sweep', 's', 0.0, 60.0),
    _p('odometry.buffer', 'odometry', 'buffer_s', 'odometry kept in memory', 's', 1.0, 600.0),
    _p('odometry.merge_tolerance', 'odometry', 'merge_tolerance_rad',
       'odometry intervals of nearly equal wheel-speed ratio merge into one sub-step', 'rad',
       0.0, 0.5),
    _p('keyframes.min_translation', 'keyframes', 'min_translation_m',
       'travel since the last keyframe that makes a new one', 'm', 0.01, 5.0),
    _p('keyframes.min_rotation', 'keyframes', 'min_rotation_rad',
       'rotation since the last keyframe that makes a new one', 'rad', 0.01, 3.0),
    _p('keyframes.max_interval', 'keyframes', 'max_interval_s',
       'a keyframe at the latest after this time, if the robot moved', 's', 0.05, 60.0),
    _p('keyframes.stationary_wheel_rotation', 'keyframes', 'stationary_wheel_rad',
       'below this wheel rotation within max_interval the robot is stationary', 'rad', 0.0, 10.0),
    _p('estimator.update_period', 'node', 'update_period_s',
       're-estimate after this much data time', 's', 0.1, 3600.0),
    _p('estimator.update_min_growth', 'node', 'update_min_growth',
       'and once the samples grew by this fraction since the last estimate (the bag command: '
       f'at least {BAG_UPDATE_MIN_GROWTH:g})', '', 0.0, 1.0),
    _p('estimator.max_samples', 'node', 'max_samples',
       'motion samples kept (oldest dropped first)', 'samples', 10, 1000000),
    _p('estimator.outlier_iterations', 'estimator', 'outlier_iterations',
       'outlier rejection rounds', 'rounds', 0, 20),
    _p('estimator.outlier_fraction', 'estimator', 'outlier_fraction',
       'fraction of the inliers dropped per round, by largest chi2', '', 0.0, 0.49),
    _p('estimator.min_samples', 'estimator', 'min_samples',
       'fewest samples for an estimate', 'samples', 3, 100000),
    _p('estimator.use_scan_covariance', 'node', 'use_scan_covariance',
       'use PL-ICP covariances instead of estimating the noise from residuals'),
    _p('estimator.refine_on_save', 'node', 'refine_on_save',
       'maximum-likelihood refinement for the estimate ~/save writes'),
    _p('estimator.matching_floor.translation', 'estimator', 'matching_floor_translation_m',
       "prior 1 sigma of a scan-matching bias that every sample's laser motion shares, along "
       'its x and y: its effect on the estimate is added to the covariance (a common bias does '
       'not average out; 0: none)', 'm', 0.0, 0.01),
    _p('estimator.matching_floor.rotation', 'estimator', 'matching_floor_rotation_rad',
       '... of its rotation', 'rad', 0.0, 0.01),
    _p('estimator.matching_floor.translation_fraction', 'estimator',
       'matching_floor_translation_fraction',
       "... in proportion to each sample's translation, a scale and a turn of it, each", '',
       0.0, 0.1),
    _p('estimator.matching_floor.rotation_fraction', 'estimator',
       'matching_floor_rotation_fraction',
       "... in proportion to each sample's rotation", '', 0.0, 0.1),
    _p('estimator.matching_floor.translation_per_rotation', 'estimator',
       'matching_floor_translation_per_rotation_m_rad',
       "... of its x and y in proportion to each sample's rotation", 'm/rad', 0.0, 0.01),
    _p('icp.max_correspondence_dist', 'icp', 'max_correspondence_dist_m',
       'largest point-to-line distance of a correspondence', 'm', 0.001, 5.0),
    _p('icp.max_iterations', 'icp', 'max_iterations', 'PL-ICP iterations before giving up',
       'iterations', 1, 1000),
    _p('icp.range_noise_std', 'icp', 'range_noise_std_m',
       "the laser's range noise (1 sigma): line fits with more residual are bent (corners)",
       'm', 0.0001, 1.0),
    _p('scan.deskew', 'node', 'deskew', 'motion-compensate scans with odometry over the sweep'),
    _p('scan.upside_down', 'node', 'upside_down',
       'the laser is mounted upside down (roll pi, beams sweep clockwise seen from above): '
       'scans are mirrored, the outputs add roll pi'),
    _p('scan.min_range', 'scan', 'min_range_m',
       'readings below max(range_min, this) are dropped', 'm', 0.0, 1000.0),
    _p('scan.max_range', 'scan', 'max_range_m',
       'readings above min(range_max, this) are dropped', 'm', 0.0, float('inf')),
    _p('input.time_jump_messages', 'input', 'time_jump_messages',
       'consecutive messages stamped before the last one (a bag looping), or far after it '
       '(max(10 s, 100 periods): a clock step), that make a time jump; fewer are rejected on '
       'their own', 'messages', 1, 1000),
    _p('input.max_sweep', 'input', 'max_sweep_s',
       'scans whose beams span more time than this are rejected (wrong timing fields)', 's',
       0.0, 10.0),
    _p('input.max_scan_lead', 'input', 'max_scan_lead_s',
       'scans stamped more than this after the newest odometry are rejected (another clock)',
       's', 0.0, 3600.0),
    _p('input.max_beams', 'input', 'max_beams', 'scans with more beams are rejected', 'beams',
       2, 10000000),
    _p('input.min_angle_increment', 'input', 'min_angle_increment_rad',
       'scans with a finer angle increment are rejected (broken geometry)', 'rad', 0.0, 0.1),
    _p('input.quaternion_norm_tolerance', 'input', 'quaternion_norm_tolerance',
       'odometry quaternions whose norm differs from 1 by more are rejected', '', 0.0, 1.0),
    _p('time_offset.estimate', 'time_offset', 'estimate',
       'estimate the laser-odometry time offset (laser stamp minus capture time) with the '
       'six parameters'),
    _p('time_offset.initial', 'time_offset', 'initial_s',
       'time offset assumed until estimated (or for good with estimation off)', 's', -1.0, 1.0),
    _p('time_offset.max', 'time_offset', 'max_s',
       'the time offset is searched within +/- this; odometry is kept this long around each '
       'keyframe; an estimate at its end is refused', 's', 0.0, 1.0),
    _p('time_offset.max_std_inflation', 'time_offset', 'max_std_inflation',
       'the time offset is determined once estimating it inflates no parameter sigma by more '
       'than this fraction over a known offset', '', 0.0, 10.0),
    _p('time_offset.drift_blocks', 'time_offset', 'drift_blocks',
       'the final estimate checks the time offset on this many consecutive blocks of the '
       'drive (below 2: never)', 'blocks', 0, 100),
    _p('time_offset.drift_probability', 'time_offset', 'drift_probability',
       'the blocks say the time offset drifts when their chi2 is beyond this quantile', '',
       0.5, 0.999999),
    _p('input.timeout', 'node', 'input_timeout_s',
       'a needed input silent this long (wall time) is reported missing, with its topic, '
       'publishers and what to set', 's', 0.5, 3600.0),
    _p('base_frame', 'node', 'base_frame', 'robot base frame; Odometry child_frame_id'),
    _p('laser_frame', 'node', 'laser_frame', "expected LaserScan frame_id ('' accepts any)"),
    _p('executor', 'node', 'executor',
       "rclpy executor of ros2 run: 'events' (EventsExecutor, far less CPU per message) or "
       "'single' (SingleThreadedExecutor)", choices=('events', 'single')),
    _p('worker.queue_size', 'node', 'queue_size',
       'keyframes waiting for the ICP worker; more are dropped and counted', 'keyframes', 1, 10000),
    _p('output.directory', 'node', 'output_directory',
       "~/save writes into this directory; '' is $ROS_HOME/odom_laser_calib/<namespace>/<node "
       "name> ($ROS_HOME defaults to ~/.ros)"),
    _p('output.save_implausible', 'node', 'save_implausible',
       '~/save writes a result that fails the plausibility gate (the diagnostics say why)'),
    _p('convergence.target_std.wheel_radius', 'convergence', 'wheel_radius_std_m',
       'converged once the 1 sigma of each wheel radius is below this', 'm', 1e-7, 1.0),
    _p('convergence.target_std.wheel_base', 'convergence', 'wheel_base_std_m',
       'converged once the 1 sigma of the wheel base is below this', 'm', 1e-7, 1.0),
    _p('convergence.target_std.laser_position', 'convergence', 'laser_position_std_m',
       'converged once the 1 sigma of the laser x and of its y are below this', 'm', 1e-7, 1.0),
    _p('convergence.target_std.laser_yaw', 'convergence', 'laser_yaw_std_rad',
       'converged once the 1 sigma of the laser yaw is below this', 'rad', 1e-7, 1.0),
    _p('convergence.min_samples', 'convergence', 'min_samples',
       'and once the estimate uses at least this many samples', 'samples', 10, 1000000),
    _p('convergence.auto_save', 'convergence', 'auto_save',
       'call ~/save by itself once the estimate has converged (and is plausible)'),
    _p('paths.frame', 'node', 'paths_frame',
       "frame of the ~/paths/* messages; '' is the odometry frame (the Odometry header.frame_id, "
       "'odom' with joint states)"),
    _p('tf.publish_calibrated', 'node', 'publish_calibrated_tf',
       'publish a static transform base_frame -> <laser_frame>_calibrated with the estimate '
       '(needs tf2_msgs)'),
    _p('initial.laser_x', 'node', 'initial_laser_x_m',
       'laser x guess for ICP predictions until the first estimate', 'm', -100.0, 100.0),
    _p('initial.laser_y', 'node', 'initial_laser_y_m',
       'laser y guess for ICP predictions until the first estimate', 'm', -100.0, 100.0),
    _p('initial.laser_yaw', 'node', 'initial_laser_yaw_rad',
       'laser yaw guess for ICP predictions until the first estimate', 'rad', -3.1416, 3.1416),
)

#: The drift monitor's parameters (``monitor_node``), besides :data:`MONITOR_INPUT_PARAMETERS`.
MONITOR_PARAMETERS: tuple[ParamSpec, ...] = (
    _p('monitor.reference', MONITOR_SECTION, 'reference',
       'the calibration.yaml (or its directory) to compare with: a ~/save or bag result'),
    _p('monitor.block', MONITOR_SECTION, 'block_s', 'data time of driving per test block',
       's', 5.0, 3600.0),
    _p('monitor.min_block_samples', MONITOR_SECTION, 'min_block_samples',
       'a block closes only with at least this many samples', 'samples', 3, 100000),
    _p('monitor.window', MONITOR_SECTION, 'window_s',
       'the drift estimate covers this much driving, or the time since a change', 's',
       60.0, 604800.0),
    _p('monitor.history_blocks', MONITOR_SECTION, 'history_blocks',
       'test blocks kept in memory (change time, accepted estimate)', 'blocks', 10, 1000000),
    _p('monitor.false_alarms_per_hour', MONITOR_SECTION, 'false_alarms_per_hour',
       'design rate of false alarms, all parameters together', '1/h', 1e-6, 10.0),
    _p('monitor.detect.wheel_radius', MONITOR_SECTION, 'detect_radius_fraction',
       'change of a wheel radius the test is tuned to, relative to the reference', '',
       1e-4, 0.5),
    _p('monitor.detect.wheel_base', MONITOR_SECTION, 'detect_base_fraction',
       'change of the wheel base the test is tuned to, relative to the reference', '',
       1e-4, 0.5),
    _p('monitor.detect.laser_position', MONITOR_SECTION, 'detect_position_m',
       'change of the laser x or y the test is tuned to', 'm', 1e-4, 1.0),
    _p('monitor.detect.laser_yaw', MONITOR_SECTION, 'detect_yaw_rad',
       'change of the laser yaw the test is tuned to', 'rad', 1e-5, 1.0),
    _p('monitor.error_factor', MONITOR_SECTION, 'error_factor',
       'a change this many times its design size is an ERROR (below: WARN)', '', 1.0, 1000.0),
    _p('monitor.outlier_quantile', MONITOR_SECTION, 'outlier_quantile',
       'samples beyond this chi2 (3 dof) quantile at their block\'s own fit are left out '
       '(wheel slip, bad matches)', '', 0.9, 0.999999),
    _p('monitor.max_outlier_fraction', MONITOR_SECTION, 'max_outlier_fraction',
       'more outliers than this over the window: the reference does not fit (ERROR)', '',
       0.05, 1.0),
    _p('monitor.output_directory', MONITOR_SECTION, 'output_directory',
       "where ~/accept writes the new calibration set (a new <save id>/ directory); '' is "
       "the reference's directory"),
)
#: Sections and names of :data:`PARAMETERS` the calibration alone uses (solver, gate,
#: convergence, saving, the time-offset estimate, the initial guess, paths and tf).
_CALIBRATION_ONLY_SECTIONS = frozenset({'estimator', 'plausibility', 'time_offset',
                                        'convergence'})
_CALIBRATION_ONLY_PREFIXES = ('estimator.', 'output.', 'convergence.', 'time_offset.',
                              'initial.', 'paths.', 'tf.')
#: The inputs' parameters the monitor node declares, as the calibration node has them.
def _monitor_input(spec: ParamSpec) -> ParamSpec:
    """``spec`` as the monitor node declares it: ``keyframes.*`` default to
    :data:`~odom_laser_calib.config.MONITOR_KEYFRAMES`."""
    if spec.section != 'keyframes':
        return spec
    return dataclasses.replace(spec, default=getattr(MONITOR_KEYFRAMES, spec.field))


MONITOR_INPUT_PARAMETERS: tuple[ParamSpec, ...] = tuple(
    _monitor_input(p) for p in PARAMETERS if p.section not in _CALIBRATION_ONLY_SECTIONS
    and not p.name.startswith(_CALIBRATION_ONLY_PREFIXES))


#: The calibration node's own parameters: a params file shared by both nodes may hold them;
#: the monitor (node and command) accepts and ignores them.
CALIBRATION_ONLY_PARAMETERS: tuple[ParamSpec, ...] = tuple(
    p for p in PARAMETERS if p.name not in {m.name for m in MONITOR_INPUT_PARAMETERS})


def build_monitor_configs(values: Mapping[str, Any]) -> tuple[dict[str, Any], MonitorConfig]:
    """The pipeline's configs and the :class:`MonitorConfig` for the monitor node's
    parameter values (by ROS name). Raises ValueError as :func:`build_configs` does."""
    specs = MONITOR_INPUT_PARAMETERS + MONITOR_PARAMETERS
    checked = check_values(values, specs, node=MONITOR_NODE_NAME,
                           hint='monitor_node --help lists them all')
    inputs = {s.name: s.default for s in MONITOR_INPUT_PARAMETERS if s.section == 'keyframes'}
    inputs.update({k: v for k, v in checked.items()
                   if not k.startswith(MONITOR_SECTION + '.')})
    monitor = {spec.field: checked[spec.name] for spec in MONITOR_PARAMETERS
               if spec.name in checked}
    return build_configs(inputs), dataclasses.replace(MonitorConfig(), **monitor)


#: Read-only parameters the node updates with every estimate.
RESULT_PARAMETERS: tuple[tuple[str, str], ...] = (
    ('calibration.wheel_radius_left', 'estimated left wheel radius [m]'),
    ('calibration.wheel_radius_right', 'estimated right wheel radius [m]'),
    ('calibration.wheel_base', 'estimated wheel base [m]'),
    ('calibration.laser_x', 'estimated laser x in base_frame [m]'),
    ('calibration.laser_y', 'estimated laser y in base_frame [m]'),
    ('calibration.laser_yaw', 'estimated laser yaw in base_frame [rad]'),
    ('calibration.covariance', 'covariance of the six, row-major 6x6 [SI units]'),
    ('calibration.time_offset', 'estimated time offset, laser stamp minus capture time on the '
                                'odometry clock [s]'),
    ('calibration.time_offset_std', '1 sigma of calibration.time_offset [s]'),
    ('calibration.samples', 'motion samples used by the estimate'),
)


#: Parameters every ROS 2 node has (declared by rclpy itself).
STANDARD_PARAMETERS = frozenset({'use_sim_time', 'start_type_description_service'})


def closest_names(name: str, known: Iterable[str], *, n: int = 2) -> list[str]:
    """The ``n`` known names closest to a misspelt ``name`` (best first; may be empty)."""
    known = list(known)
    close = difflib.get_close_matches(name, known, n=n, cutoff=0.6)
    if not close:  # a right last part under a wrong section: 'odom.nominal_wheel_base'
        tail = name.rpartition('.')[2]
        close = [k for k in known if k.rpartition('.')[2] == tail][:n]
    return close


def unknown_parameters_message(unknown: Iterable[str], known: Iterable[str], *,
                               node: str = NODE_NAME,
                               hint: str = HELP_HINT) -> str:
    """One sentence naming each unknown parameter with the closest valid names ('' if none)."""
    known = sorted(set(known))
    parts = []
    for name in sorted(set(unknown)):
        close = closest_names(name, known)
        parts.append(f'{name} (did you mean {", ".join(close)}?)' if close else name)
    if not parts:
        return ''
    return (f'unknown parameter{"s" if len(parts) > 1 else ""} of {node}: {"; ".join(parts)}. '
            f'{hint}')


def build_configs(values: Mapping[str, Any]) -> dict[str, Any]:
    """The config dataclasses with the given parameter values (by ROS name) applied.

    Raises ValueError as the node refuses them: an unknown name (naming the closest valid
    ones), a wrong type (an int is taken for a float), a choice or range violated."""
    checked = check_values(values, PARAMETERS)
    changes: dict[str, dict[str, Any]] = {s: {} for s in SECTIONS}
    for spec in PARAMETERS:
        if spec.name in checked:
            changes[spec.section][spec.field] = checked[spec.name]
    return {s: dataclasses.replace(cls(), **changes[s]) for s, cls in SECTIONS.items()}

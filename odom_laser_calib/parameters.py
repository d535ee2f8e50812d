"""The nodes' ROS parameters, collected from the config dataclasses (:mod:`config`), where
each is written once: name, default, description, unit and range.

Pure data (no rclpy): the node declares every entry with a descriptor built from it, and
``scripts/gen_param_docs.py`` writes the params files and doc/parameters.md from it (a test
checks that the committed ones are what it writes). :class:`ParamSpec` is also the type
of the simulator's parameters; :func:`check_values` is the one check of given values (names,
types, choices, ranges) that ``build_configs``, the params-file reader and the simulator use.
"""
from __future__ import annotations

import array
import dataclasses
import difflib
import math
import numbers
from dataclasses import dataclass
from typing import Any, Iterable, Mapping

from odom_laser_calib.config import (
    MONITOR_KEYFRAMES,
    ConvergenceConfig,
    CrossCheckConfig,
    EstimatorConfig,
    IcpConfig,
    InitialConfig,
    InputConfig,
    KeyframeConfig,
    MonitorConfig,
    NodeConfig,
    OdometryConfig,
    OutputConfig,
    PathsConfig,
    PlausibilityConfig,
    ScanConfig,
    TfConfig,
    TimeOffsetConfig,
    WorkerConfig,
)

#: The calibration node's default name (``ros2 run … --ros-args -r __node:=other`` renames it).
NODE_NAME = 'odom_laser_calib'

#: Where the unknown-name message sends a user for the valid names.
HELP_HINT = 'calibration_node --help lists them all'

#: Section name → the dataclass holding that section's defaults: a parameter's ROS prefix
#: (before its first dot; 'node' for the names without one) is its section.
SECTIONS: dict[str, type] = {
    'odometry': OdometryConfig, 'keyframes': KeyframeConfig, 'estimator': EstimatorConfig,
    'icp': IcpConfig, 'scan': ScanConfig, 'input': InputConfig,
    'time_offset': TimeOffsetConfig, 'plausibility': PlausibilityConfig, 'node': NodeConfig,
    'worker': WorkerConfig, 'output': OutputConfig, 'convergence': ConvergenceConfig,
    'paths': PathsConfig, 'tf': TfConfig, 'initial': InitialConfig,
    'cross_check': CrossCheckConfig}
#: The drift monitor's own section (:data:`MONITOR_PARAMETERS`; not in build_configs).
MONITOR_SECTION = 'monitor'
#: The monitor node's default name.
MONITOR_NODE_NAME = 'odom_laser_calib_monitor'


@dataclass(frozen=True)
class ParamSpec:
    """One parameter, as the node's declarations, the params-file reader,
    :func:`build_configs`, the simulator and the docs use it.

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
    if isinstance(spec.default, tuple):  # a list of the type of its default's elements
        if not isinstance(value, (list, tuple, array.array)):  # rclpy: array.array('d')
            raise ValueError(f'{where} must be a list, got {value!r}')
        element = dataclasses.replace(spec, name=f'{spec.name}[]', default=spec.default[0])
        items = tuple(check_value(element, v, ranges=ranges) for v in value)
        if isinstance(spec.default[0], str) and not items:
            raise ValueError(f'{where} must not be empty')
        return items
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


def section_parameters(section: str, defaults: Any) -> tuple[ParamSpec, ...]:
    """The parameters of one config dataclass (its fields made with
    :func:`~odom_laser_calib.config.param`), their defaults those of ``defaults``."""
    return tuple(ParamSpec(**f.metadata['param'], default=getattr(defaults, f.name),
                           section=section, field=f.name)
                 for f in dataclasses.fields(defaults) if 'param' in f.metadata)


#: The calibration node's parameters, section by section.
PARAMETERS: tuple[ParamSpec, ...] = tuple(
    spec for section, cls in SECTIONS.items() for spec in section_parameters(section, cls()))
#: The drift monitor's own parameters (``monitor_node``), besides
#: :data:`MONITOR_INPUT_PARAMETERS`.
MONITOR_PARAMETERS = section_parameters(MONITOR_SECTION, MonitorConfig())
#: The sections of the inputs and their pipeline as far as the samples, which the monitor
#: node declares as the calibration node does (a new section joins only when listed here).
MONITOR_INPUT_SECTIONS = ('odometry', 'keyframes', 'icp', 'scan', 'input', 'node', 'worker')


#: The inputs' parameters the monitor node declares; its ``keyframes.*`` default to
#: :data:`~odom_laser_calib.config.MONITOR_KEYFRAMES`.
MONITOR_INPUT_PARAMETERS: tuple[ParamSpec, ...] = tuple(
    spec for section in MONITOR_INPUT_SECTIONS for spec in section_parameters(
        section, MONITOR_KEYFRAMES if section == 'keyframes' else SECTIONS[section]()))
#: The calibration node's own parameters: a params file shared by both nodes may hold them;
#: the monitor (node and command) accepts and ignores them.
CALIBRATION_ONLY_PARAMETERS: tuple[ParamSpec, ...] = tuple(
    p for p in PARAMETERS if p.section not in MONITOR_INPUT_SECTIONS)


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

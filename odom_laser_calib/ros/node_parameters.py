"""A node's parameters: declared with descriptors from a list of
:class:`~odom_laser_calib.parameters.ParamSpec` (the calibration node's
:data:`~odom_laser_calib.parameters.PARAMETERS` by default, the monitor node's its own), the
read-only results beside them, the checks at start-up (choices, unknown names, the output
directory) and of every later set."""
from __future__ import annotations

import math
import os
import threading
import traceback
from typing import Any, Collection, Sequence

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from odom_laser_calib.errors import CalibrationError
from odom_laser_calib.io.outputs import check_output_directory
from odom_laser_calib.parameters import (
    HELP_HINT,
    PARAMETERS,
    RESULT_PARAMETERS,
    STANDARD_PARAMETERS,
    ParamSpec,
    check_values,
    unknown_parameters_message,
)
from odom_laser_calib.ros.util import descriptor, node_output_directory

#: The result parameters, by name: declared writable so that the node updates them through
#: the public set_parameters; a set from outside is refused (:class:`NodeParameters`).
RESULT_NAMES = tuple(name for name, _ in RESULT_PARAMETERS)
RESULT_CONSTRAINTS = ('read-only: a result the node sets with every estimate (NaN, or 0 '
                      'samples, before the first one and after ~/reset); a set from outside '
                      'is refused')
#: A value longer than this is shortened in messages [characters].
SHOWN_VALUE_CHARS = 120


def parameter_descriptor(spec: ParamSpec) -> ParameterDescriptor:
    unit = f' [{spec.unit}]' if spec.unit else ''
    choices = f" (one of {', '.join(spec.choices)})" if spec.choices else ''
    return descriptor(spec.name, spec.description + unit + choices, default=spec.default,
                      lo=spec.min_value, hi=spec.max_value,
                      read_only=not spec.mutable)


def _result_descriptor(name: str, description: str) -> ParameterDescriptor:
    return ParameterDescriptor(name=name, description=f'{description} (read-only result, set '
                               'by the node)', additional_constraints=RESULT_CONSTRAINTS)


def shown(value: str) -> str:
    """``repr(value)``, its middle cut out when it is long."""
    if len(value) <= SHOWN_VALUE_CHARS:
        return repr(value)
    half = SHOWN_VALUE_CHARS // 2
    return f'{value[:half]!r}…{value[-half:]!r} ({len(value)} characters)'


def result_default(name: str) -> Any:
    """A result parameter's value before the first estimate."""
    return 0 if name.endswith('samples') else \
        [0.0] * 36 if name.endswith('covariance') else math.nan


class NodeParameters:
    """Declares ``node``'s parameters (made with
    ``automatically_declare_parameters_from_overrides``) and guards their sets: ``values``
    are the declared inputs by name, ``given_results`` the results given as inputs (ignored,
    to be warned about), ``given_ignored`` the given names of ``ignored``. Raises ValueError
    for a bad choice, an unknown name or an output directory ~/save could not use.

    ``specs``: the inputs (the calibration node's :data:`PARAMETERS` by default); ``results``:
    the read-only results (name, description) the node sets itself; ``ignored``: names
    another of the package's nodes reads, accepted and left undeclared (a params file shared
    by both); ``hint``: where the unknown-name message sends the user."""

    def __init__(self, node: Node, specs: Sequence[ParamSpec] = PARAMETERS, *,
                 results: Sequence[tuple[str, str]] = RESULT_PARAMETERS,
                 ignored: Collection[str] = (), hint: str = HELP_HINT) -> None:
        self._node, self._specs, self._hint = node, tuple(specs), hint
        self._result_names = tuple(name for name, _ in results)
        self._ignored = frozenset(ignored) - {s.name for s in self._specs}
        given = self._given_values()
        self._check_unknown_names(set(given))
        self.given_ignored = sorted(n for n in given if n in self._ignored)
        # the given values checked as build_configs and the params-file reader check them
        # (the names, the types, the choices; rclpy checks the ranges with the descriptors)
        checked = check_values({n: v for n, v in given.items() if n not in self._result_names
                                and n not in self._ignored},
                               self._specs, node=node.get_fully_qualified_name(), hint=hint,
                               ranges=False)
        self.values = {s.name: node.declare_parameter(
            s.name, checked.get(s.name, s.default), parameter_descriptor(s),
            ignore_override=True).value for s in self._specs}
        # Results are never inputs: a params file of `ros2 param dump` must not show an old
        # estimate as if it were this run's.
        self.given_results = [n for n in self._result_names if n in given]
        for name, description in results:
            node.declare_parameter(name, result_default(name),
                                   _result_descriptor(name, description), ignore_override=True)
        self._own_update = threading.local()  # .active: this thread sets the results
        if 'output.directory' in self.values:
            self.check_output_directory(str(self.values['output.directory']))
        node.add_on_set_parameters_callback(self._on_set_parameters)

    def _given_values(self) -> dict[str, Any]:
        """The values given at start-up (params files, -p, parameter_overrides) by name.
        rclpy (7.1) has no public accessor for them; they are the declared parameters (less
        rclpy's own), undeclared here to be declared with their descriptors."""
        names = set(self._node.list_parameters([], 0).names) - STANDARD_PARAMETERS
        given = {n: self._node.get_parameter(n).value for n in names}
        for name in names:
            self._node.undeclare_parameter(name)
        return given

    def _check_unknown_names(self, given: set[str]) -> None:
        """A misspelt name must not start the node on a default: raise ValueError naming the
        closest valid ones."""
        known = {s.name for s in self._specs} | set(self._result_names)
        message = unknown_parameters_message(given - known - self._ignored, known,
                                             node=self._node.get_fully_qualified_name(),
                                             hint=self._hint)
        if message:
            raise ValueError(message)

    def output_directory(self, value: str | None = None) -> str:
        """Where ~/save writes: ``output.directory`` (or ``value``), '' being the node's own
        directory under $ROS_HOME."""
        text = str(self._node.get_parameter('output.directory').value) if value is None \
            else value
        return text or str(node_output_directory(self._node.get_fully_qualified_name(),
                                                 os.environ))

    def check_output_directory(self, value: str) -> None:
        """ValueError saying why ~/save could not write into ``value``."""
        try:
            check_output_directory(self.output_directory(value))
        except CalibrationError as exc:  # OutputPathError: the reason, with the path
            raise ValueError(f'output.directory {shown(value)}: {exc}') from exc
        except OSError as exc:
            raise ValueError(f'output.directory {shown(value)}: cannot write there: '
                             f'{exc.strerror or exc}') from exc

    def set_results(self, params: list[Parameter]) -> None:
        """The node's own update of its result parameters: the public set_parameters, with
        this thread marked as the node's own (everyone else is refused)."""
        self._own_update.active = True
        try:
            result = self._node.set_parameters_atomically(params)
        finally:
            self._own_update.active = False
        if not result.successful:
            self._node.get_logger().error(f'cannot update the calibration.* parameters: '
                                          f'{result.reason}', throttle_duration_sec=5.0)

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Refuse a set of a result from outside, and an output.directory that ~/save could
        not use, with the reason. Never raises: an exception here would end the node."""
        try:
            return self._check_set(params)
        except Exception as exc:  # noqa: BLE001 - a refusal, never a dead node
            self._node.get_logger().error(f'checking {", ".join(p.name for p in params)} '
                                          f'failed: {exc!r}\n{traceback.format_exc()}')
            return SetParametersResult(successful=False, reason=(
                f'not set: checking it failed ({type(exc).__name__}: {exc}); the log has '
                'the details'))

    def _check_set(self, params: list[Parameter]) -> SetParametersResult:
        results = [p.name for p in params if p.name in self._result_names]
        if results and not getattr(self._own_update, 'active', False):
            return SetParametersResult(successful=False, reason=(
                f'{", ".join(results)}: read-only, a result the node sets with every '
                'estimate (its inputs are the other parameters)'))
        for param in params:
            if param.name == 'output.directory':
                try:
                    self.check_output_directory(str(param.value))
                except ValueError as exc:
                    return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)

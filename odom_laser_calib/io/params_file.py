"""ROS 2 params files of the calibration node, read without ROS (for ``bag``).

The format is the one ``ros2 run … --params-file`` takes: node name (or ``/**``) →
``ros__parameters`` → names, flat and dotted or nested. Values are checked against the
node's parameter table (:mod:`odom_laser_calib.parameters`): type, range, choices.
"""
from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Mapping

import yaml

from odom_laser_calib.errors import CalibrationError
from odom_laser_calib.parameters import (
    NODE_NAME,
    PARAMETERS,
    RESULT_PARAMETERS,
    STANDARD_PARAMETERS,
    ParamSpec,
)


class ParamsFileError(CalibrationError):
    """The params file is unreadable or sets unknown or invalid parameters."""


def _flatten(tree: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    """ROS 2 params files may nest: ``{odometry: {source: odom}}`` is ``odometry.source``."""
    out: dict[str, Any] = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, dict):
            out.update(_flatten(value, name + '.'))
        else:
            out[name] = value
    return out


def _node_matches(key: str) -> bool:
    """``odom_laser_calib``, ``/odom_laser_calib``, ``/ns/odom_laser_calib``, ``/**``, ``**``."""
    key = str(key)
    return key in ('/**', '**') or key.rstrip('/').split('/')[-1] == NODE_NAME


def _check_value(spec: ParamSpec, value: Any) -> Any:
    default = spec.default
    where = f'parameter {spec.name}'
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ParamsFileError(f'{where} must be true or false, got {value!r}')
        return value
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ParamsFileError(f'{where} must be a string, got {value!r}')
        if spec.choices and value not in spec.choices:
            raise ParamsFileError(f'{where} is {value!r}; expected one of '
                                  f'{", ".join(spec.choices)}')
        return value
    if isinstance(default, int):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ParamsFileError(f'{where} must be an integer, got {value!r}')
    elif isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParamsFileError(f'{where} must be a number, got {value!r}')
    else:
        value = float(value)
        if math.isnan(value):
            raise ParamsFileError(f'{where} must not be NaN')
    lo, hi = spec.min_value, spec.max_value
    if (lo is not None and value < lo) or (hi is not None and value > hi):
        unit = f' {spec.unit}' if spec.unit else ''
        raise ParamsFileError(f'{where} = {value!r} is outside [{lo:g}, {hi:g}]{unit}')
    return value


def parse_params(document: Any, *, source: str = 'params file') -> dict[str, Any]:
    """Parameter values by ROS name from a params file's content (``odom_laser_calib:`` or
    ``/**:`` → ``ros__parameters:`` → names, flat and dotted or nested). Sections of other
    nodes are ignored; ``/**`` applies first and the node's own section overrides it. Raises
    ParamsFileError naming unknown parameters, bad types and values out of range."""
    if not isinstance(document, dict):
        raise ParamsFileError(f'{source}: expected a mapping of node names to '
                              f'ros__parameters, got {type(document).__name__}')
    sections = sorted((k for k in document if _node_matches(k)),
                      key=lambda k: str(k) not in ('/**', '**'))
    if not sections:
        raise ParamsFileError(f'{source} has no section for node {NODE_NAME} (nor /**); it has '
                              f'{", ".join(map(str, document)) or "nothing"}')
    values: dict[str, Any] = {}
    for key in sections:
        body = document[key]
        params = body.get('ros__parameters') if isinstance(body, dict) else None
        if not isinstance(params, dict):
            raise ParamsFileError(f'{source}: section {key!r} has no ros__parameters mapping')
        values.update(_flatten(params))
    specs = {s.name: s for s in PARAMETERS}
    results = {name for name, _ in RESULT_PARAMETERS}
    unknown = sorted(n for n in values if n not in specs and n not in STANDARD_PARAMETERS)
    if unknown:
        read_only = [n for n in unknown if n in results]
        note = (f' ({", ".join(read_only)} are results the node sets, not inputs)'
                if read_only else '')
        raise ParamsFileError(f'{source} sets unknown parameters of {NODE_NAME}: '
                              f'{", ".join(unknown)}{note}')
    return {n: _check_value(specs[n], v) for n, v in values.items() if n in specs}


def load_params_file(path: str | os.PathLike[str]) -> dict[str, Any]:
    """:func:`parse_params` of a YAML params file (e.g. ``config/calibration.yaml``)."""
    p = Path(path)
    try:
        document = yaml.safe_load(p.read_text())
    except OSError as exc:
        raise ParamsFileError(f'cannot read params file {p}: {exc.strerror or exc}') from exc
    except yaml.YAMLError as exc:
        raise ParamsFileError(f'params file {p} is not valid YAML: {exc}') from exc
    return parse_params(document, source=f'params file {p}')

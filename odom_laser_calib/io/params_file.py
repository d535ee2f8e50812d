"""ROS 2 params files of the calibration node, read without ROS (for ``bag``).

The format is the one ``ros2 run … --params-file`` takes: node name (or ``/**``) →
``ros__parameters`` → names, flat and dotted or nested. Values are checked against the
node's parameter table (:mod:`odom_laser_calib.parameters`) as the node and ``build_configs``
check them: names (an unknown one with the closest valid names), type, range, choices.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Mapping, Sequence

import yaml

from odom_laser_calib.errors import CalibrationError
from odom_laser_calib.parameters import (
    HELP_HINT,
    NODE_NAME,
    PARAMETERS,
    RESULT_PARAMETERS,
    STANDARD_PARAMETERS,
    ParamSpec,
    check_values,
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


def _node_matches(key: str, node: str = NODE_NAME) -> bool:
    """``odom_laser_calib``, ``/odom_laser_calib``, ``/ns/odom_laser_calib``, ``/**``, ``**``."""
    key = str(key)
    return key in ('/**', '**') or key.rstrip('/').split('/')[-1] == node


def parse_params(document: Any, *, source: str = 'params file', node: str = NODE_NAME,
                 specs: Sequence[ParamSpec] = PARAMETERS,
                 hint: str = HELP_HINT) -> dict[str, Any]:
    """Parameter values by ROS name from a params file's content (``odom_laser_calib:`` or
    ``/**:`` → ``ros__parameters:`` → names, flat and dotted or nested). Sections of other
    nodes are ignored; ``/**`` applies first and the node's own section overrides it. Raises
    ParamsFileError naming unknown parameters, bad types and values out of range. ``node``,
    ``specs``, ``hint``: another node's file (the monitor's)."""
    if not isinstance(document, dict):
        raise ParamsFileError(f'{source}: expected a mapping of node names to '
                              f'ros__parameters, got {type(document).__name__}')
    sections = sorted((k for k in document if _node_matches(k, node)),
                      key=lambda k: str(k) not in ('/**', '**'))
    if not sections:
        raise ParamsFileError(f'{source} has no section for node {node} (nor /**); it has '
                              f'{", ".join(map(str, document)) or "nothing"}')
    values: dict[str, Any] = {}
    for key in sections:
        body = document[key]
        params = body.get('ros__parameters') if isinstance(body, dict) else None
        if not isinstance(params, dict):
            raise ParamsFileError(f'{source}: section {key!r} has no ros__parameters mapping')
        values.update(_flatten(params))
    results = sorted(n for n in values if n in {name for name, _ in RESULT_PARAMETERS})
    if results:
        raise ParamsFileError(f'{source} sets {", ".join(results)}: results the node sets, '
                              'not inputs (a params file of ros2 param dump?)')
    try:
        return check_values({n: v for n, v in values.items() if n not in STANDARD_PARAMETERS},
                            specs, node=node, hint=hint)
    except ValueError as exc:  # the node's message: unknown names with the closest valid ones
        raise ParamsFileError(f'{source}: {exc}') from exc


def load_params_file(path: str | os.PathLike[str], **node: Any) -> dict[str, Any]:
    """:func:`parse_params` of a YAML params file (e.g. ``config/calibration.yaml``);
    ``node``: its ``node``, ``specs`` and ``hint``."""
    p = Path(path)
    try:
        document = yaml.safe_load(p.read_text())
    except OSError as exc:
        raise ParamsFileError(f'cannot read params file {p}: {exc.strerror or exc}') from exc
    except yaml.YAMLError as exc:
        raise ParamsFileError(f'params file {p} is not valid YAML: {exc}') from exc
    return parse_params(document, source=f'params file {p}', **node)

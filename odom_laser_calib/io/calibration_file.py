"""``calibration.yaml``: the result with its covariance, in SI units, for people and tools."""
from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
import yaml

from odom_laser_calib.core.likelihood import PARAM_NAMES

if TYPE_CHECKING:
    from odom_laser_calib.core.estimator import CalibrationResult


class _YamlDumper(yaml.SafeDumper):
    """Block style, except lists of numbers on one line (matrix rows)."""


def _represent_list(dumper: yaml.SafeDumper, data: list) -> yaml.Node:
    flow = all(isinstance(v, (int, float)) for v in data)
    return dumper.represent_sequence('tag:yaml.org,2002:seq', data, flow_style=flow)


_YamlDumper.add_representer(list, _represent_list)


def calibration_document(result: 'CalibrationResult', *, nominal_wheel_radius_m: float,
                         nominal_wheel_base_m: float, base_frame: str, laser_frame: str,
                         samples_rejected: int, upside_down: bool = False) -> dict[str, Any]:
    """The content of ``calibration.yaml``: SI units, radians; covariance in PARAM_NAMES
    order; a ``diff_drive_controller`` block (nominal values with multipliers, as
    ros2_control's diff_drive_controller takes them) and a ``static_transform`` block, with
    roll π for a laser mounted upside down (the six parameters are then those of the
    upright frame: yaw about the robot's z axis)."""
    est = result.estimate
    doc = parameter_document(est.params, est.covariance,
                             nominal_wheel_radius_m=nominal_wheel_radius_m,
                             nominal_wheel_base_m=nominal_wheel_base_m, base_frame=base_frame,
                             laser_frame=laser_frame, upside_down=upside_down,
                             samples_used=result.n_inliers,
                             samples_rejected=int(samples_rejected + result.n_samples
                                                  - result.n_inliers))
    if result.time_offset is not None:
        doc['time_offset'] = time_offset_block(result)
    doc['observability'] = result.observability.summary()
    doc['noise'] = result.noise.to_dict()
    if result.joint is not None:
        doc.update(lasers_document(result.joint, base_frame=base_frame,
                                   upside_down_frame=laser_frame if upside_down else None))
    return doc


def lasers_document(joint: Any, *, base_frame: str,
                    upside_down_frame: str | None) -> dict[str, Any]:
    """Several lasers (``core.joint.JointEstimate``): ``lasers`` maps each laser's frame to
    its topic, pose, σ, time offset and transform (or why it was left out),
    ``relative_poses`` gives each laser in the first one's frame with σ, and
    ``joint_covariance`` the full covariance of the wheels and every pose."""
    lasers: dict[str, Any] = {}
    for o in joint.lasers:
        entry: dict[str, Any] = {'topic': o.topic}
        if o.left_out:
            entry['left_out'] = o.left_out
        if o.frame in joint.used:
            est = joint.laser_estimate(o.frame)
            x, y, yaw = (float(v) for v in est.params[3:])
            std = [math.sqrt(max(float(v), 0.0)) for v in np.diag(est.covariance)[3:]]
            entry.update({'laser_x': x, 'laser_y': y, 'laser_yaw': yaw,
                          'std': dict(zip(('laser_x', 'laser_y', 'laser_yaw'), std))})
            entry['static_transform'] = static_transform(
                base_frame, o.frame, x, y, yaw,
                upside_down=o.upside_down or o.frame == upside_down_frame)
        if o.result is not None and o.result.time_offset is not None:
            t = o.result.time_offset
            entry['time_offset'] = {'value': float(t.value_s), 'std': float(t.std_s),
                                    'determined': bool(t.determined)}
        if o.result is not None:
            entry['samples_used'] = o.result.n_inliers
            entry['observability'] = o.result.observability.summary()
            entry['own_estimate'] = {n: float(v) for n, v in
                                     zip(PARAM_NAMES, o.result.estimate.params)}
        if o.disagreement_chi2 is not None:
            entry['wheels_chi2_against_others'] = float(o.disagreement_chi2)
        lasers[o.frame] = entry
    first = joint.used[0]
    relative = {}
    for other in joint.used[1:]:
        rel, cov = joint.relative_pose(first, other)
        std = np.sqrt(np.maximum(np.diag(cov), 0.0))
        relative[f'{other}_in_{first}'] = {
            'parent': first, 'child': other, 'x': float(rel[0]), 'y': float(rel[1]),
            'yaw': float(rel[2]), 'std': {'x': float(std[0]), 'y': float(std[1]),
                                          'yaw': float(std[2])}}
    return {'lasers': lasers, 'relative_poses': relative,
            'joint_covariance': {'names': list(joint.names),
                                 'matrix': [[float(v) for v in row]
                                            for row in joint.covariance]}}


def parameter_document(params: Any, covariance: Any, *, nominal_wheel_radius_m: float,
                       nominal_wheel_base_m: float, base_frame: str, laser_frame: str,
                       upside_down: bool, samples_used: int, samples_rejected: int
                       ) -> dict[str, Any]:
    """The six parameters with their covariance, σ, sample counts, frames, nominal values
    and the ``diff_drive_controller`` and ``static_transform`` blocks (see
    :func:`calibration_document`)."""
    p = {n: float(v) for n, v in zip(PARAM_NAMES, params)}
    cov = [[float(v) for v in row] for row in covariance]
    doc: dict[str, Any] = dict(p)
    doc['covariance'] = cov
    doc['std'] = {n: math.sqrt(max(cov[i][i], 0.0)) for i, n in enumerate(PARAM_NAMES)}
    doc['samples_used'] = int(samples_used)
    doc['samples_rejected'] = int(samples_rejected)
    doc['frames'] = {'base': base_frame, 'laser': laser_frame}
    doc['nominal'] = {'wheel_radius': float(nominal_wheel_radius_m),
                      'wheel_base': float(nominal_wheel_base_m)}
    doc['diff_drive_controller'] = {
        'wheel_separation': float(nominal_wheel_base_m),
        'wheel_radius': float(nominal_wheel_radius_m),
        'wheel_separation_multiplier': p['wheel_base'] / nominal_wheel_base_m,
        'left_wheel_radius_multiplier': p['wheel_radius_left'] / nominal_wheel_radius_m,
        'right_wheel_radius_multiplier': p['wheel_radius_right'] / nominal_wheel_radius_m,
    }
    doc['static_transform'] = static_transform(base_frame, laser_frame, p['laser_x'],
                                               p['laser_y'], p['laser_yaw'],
                                               upside_down=upside_down)
    return doc


def static_transform(base_frame: str, laser_frame: str, x: float, y: float, yaw: float, *,
                     upside_down: bool) -> dict[str, Any]:
    """The ``static_transform`` block: the pose [m, rad], roll π when upside down, and the
    ``static_transform_publisher`` command line."""
    roll = math.pi if upside_down else 0.0
    return {
        'parent': base_frame, 'child': laser_frame, 'x': x, 'y': y, 'z': 0.0, 'yaw': yaw,
        'pitch': 0.0, 'roll': roll,
        'note': 'z is not observable from planar motion: take it from your robot description',
        'static_transform_publisher': (
            f'ros2 run tf2_ros static_transform_publisher --x {x:.6f} --y {y:.6f} --z 0.0 '
            f'--yaw {yaw:.6f}' + (f' --roll {roll:.6f}' if upside_down else '')
            + f' --frame-id {base_frame} --child-frame-id {laser_frame}'),
    }


def time_offset_block(result: 'CalibrationResult') -> dict[str, Any]:
    """δ [s] (laser stamp minus capture time, on the odometry's clock), its σ, how it was
    found, and what to do with it."""
    t = result.time_offset
    block: dict[str, Any] = {'value': float(t.value_s), 'std': float(t.std_s),
                             'estimated': bool(t.estimated), 'determined': bool(t.determined)}
    if t.note:
        block['note'] = t.note
    if t.estimated:
        ms = t.value_s * 1e3
        late = 'after' if ms > 0 else 'before'
        block['what_to_do'] = (
            f'the laser stamps are {abs(ms):.1f} ms {late} the capture (against the odometry '
            f'clock): correct them where they are made, e.g. the laser driver\'s time-offset '
            f'parameter (urg_node time_offset, sick_scan time_offset, ...) set to '
            f'{-t.value_s:+.4f} s, or the odometry stamps by {t.value_s:+.4f} s; SLAM, '
            'localization and costmaps suffer from the same offset')
    return block


def calibration_yaml(document: dict[str, Any]) -> str:
    """The document as YAML text: block style, matrix rows on one line, keys in order."""
    return yaml.dump(document, Dumper=_YamlDumper, sort_keys=False)

"""Motion samples and results to and from files.

Sample files are JSON Lines. Two record forms are read:

- the reference implementation's (Censi et al.), one constant-speed interval per line:
  ``{"T": 0.79, "phi_l": 0.495, "phi_r": 0.484, "sm": [dx, dy, dθ]}`` with ``T`` [s], wheel
  angular *velocities* ``phi_l``, ``phi_r`` [rad/s] and the laser motion ``sm`` [m, m, rad];
- this package's own, which keeps the sub-steps, the covariance and the time stamp:
  ``{"start_ns": 1700000000000000000, "steps": [[dφ_L, dφ_R, dt], ...], "sm": [...],
  "sm_cov": [[...], [...], [...]]}`` with wheel *rotations* [rad] and sub-step durations [s]
  (``start_ns`` and ``sm_cov`` optional).

An optional first line ``{"format": "odom_laser_calib/samples", "version": 1, "meta": {...}}``
carries metadata (nominal values, frames, the ground truth of a simulation).
Writes are atomic: a temporary file in the same directory, then a rename.
"""
from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable

import numpy as np
import yaml

from .errors import CalibrationError, SampleFormatError
from .likelihood import PARAM_NAMES
from .samples import MotionSample, MotionSamples, validate_sample

if TYPE_CHECKING:
    from .estimator import CalibrationResult

FORMAT_NAME = 'odom_laser_calib/samples'
FORMAT_VERSION = 1


class OutputPathError(CalibrationError):
    """An output file or directory cannot be written."""


def read_samples(path: str | os.PathLike[str]) -> tuple[MotionSamples, dict[str, Any]]:
    """Read a JSON Lines sample file; returns the packed samples and the header's ``meta``."""
    p = Path(path)
    try:
        text = p.read_text(encoding='utf-8')
    except OSError as exc:
        raise SampleFormatError(f'{p}: cannot read sample file: {exc.strerror}') from exc
    meta: dict[str, Any] = {}
    items: list[MotionSample] = []
    for lineno, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError as exc:
            raise SampleFormatError(f'{p}, line {lineno}: not valid JSON: {exc.msg}') from exc
        if not isinstance(record, dict):
            raise SampleFormatError(f'{p}, line {lineno}: expected a JSON object per line')
        if 'format' in record:
            meta = _check_header(record, p, lineno)
            continue
        try:
            items.append(sample_from_record(record))
        except (KeyError, TypeError, ValueError, SampleFormatError) as exc:
            raise SampleFormatError(f'{p}, line {lineno}: {_describe(exc)}') from exc
    try:
        return MotionSamples.pack(items), meta
    except SampleFormatError as exc:
        raise SampleFormatError(f'{p}: {exc}') from exc


def _describe(exc: Exception) -> str:
    if isinstance(exc, KeyError):
        return f'missing field {exc.args[0]!r}'
    return str(exc)


def _check_header(record: dict[str, Any], path: Path, lineno: int) -> dict[str, Any]:
    if record.get('format') != FORMAT_NAME or record.get('version') != FORMAT_VERSION:
        raise SampleFormatError(
            f'{path}, line {lineno}: unknown header {record.get("format")!r} version '
            f'{record.get("version")!r} (expected {FORMAT_NAME!r} version {FORMAT_VERSION})')
    meta = record.get('meta', {})
    if not isinstance(meta, dict):
        raise SampleFormatError(f'{path}, line {lineno}: header "meta" must be an object')
    return meta


def sample_from_record(record: dict[str, Any]) -> MotionSample:
    """One sample from either record form (see the module docstring)."""
    sm = _vector(record['sm'], 'sm')
    cov = None if record.get('sm_cov') is None else _matrix(record['sm_cov'], 'sm_cov')
    if 'steps' in record:
        steps = np.asarray(record['steps'], dtype=float)
        if steps.ndim != 2 or steps.shape[1] != 3 or steps.shape[0] == 0:
            raise SampleFormatError('"steps" must be a non-empty list of [dphi_l, dphi_r, dt]')
        start = record.get('start_ns')
        sample = MotionSample(steps, sm, cov, None if start is None else int(start))
    else:
        duration = float(record['T'])
        if not duration > 0.0:
            raise SampleFormatError(f'"T" must be > 0 s, got {duration}')
        sample = MotionSample.constant_speed(duration_s=duration,
                                             left_rad_s=float(record['phi_l']),
                                             right_rad_s=float(record['phi_r']),
                                             laser_motion=sm, laser_covariance=cov)
    validate_sample(sample)
    return sample


def _vector(value: Any, name: str) -> np.ndarray:
    v = np.asarray(value, dtype=float)
    if v.shape != (3,):
        raise SampleFormatError(f'"{name}" must be [x, y, theta], got shape {v.shape}')
    return v


def _matrix(value: Any, name: str) -> np.ndarray:
    m = np.asarray(value, dtype=float)
    if m.shape != (3, 3):
        raise SampleFormatError(f'"{name}" must be a 3x3 list of lists, got shape {m.shape}')
    return m


def sample_to_record(sample: MotionSample) -> dict[str, Any]:
    record: dict[str, Any] = {}
    if sample.start_ns is not None:
        record['start_ns'] = int(sample.start_ns)
    record['steps'] = np.asarray(sample.wheel_steps, dtype=float).tolist()
    record['sm'] = np.asarray(sample.laser_motion, dtype=float).tolist()
    if sample.laser_covariance is not None:
        record['sm_cov'] = np.asarray(sample.laser_covariance, dtype=float).tolist()
    return record


def write_samples(path: str | os.PathLike[str], samples: Iterable[MotionSample], *,
                  meta: dict[str, Any] | None = None) -> Path:
    """Write samples in the package's own format, atomically. Raises OutputPathError."""
    lines = [json.dumps({'format': FORMAT_NAME, 'version': FORMAT_VERSION, 'meta': meta or {}})]
    lines += [json.dumps(sample_to_record(s)) for s in samples]
    return write_text_atomic(path, '\n'.join(lines) + '\n')


def _read_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


#: Read once at import: os.umask() is process-wide and not safe to toggle from threads.
_UMASK = _read_umask()


def write_text_atomic(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; see :func:`write_bytes_atomic`."""
    return write_bytes_atomic(path, text.encode('utf-8'))


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` via a temporary file and rename; parent dirs are created.
    Raises OutputPathError; a failed write leaves no temporary file and any old file intact."""
    p = Path(path).expanduser()
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f'.{p.name}.', suffix='.tmp')
    except OSError as exc:
        raise OutputPathError(f'cannot write into {p.parent}: {exc.strerror}') from exc
    try:
        with os.fdopen(fd, 'wb') as f:
            f.write(data)
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the usual file mode
        os.replace(tmp, p)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise OutputPathError(f'cannot write {p}: {exc.strerror}') from exc
    return p


CALIBRATION_FILE = 'calibration.yaml'


class _YamlDumper(yaml.SafeDumper):
    """Block style, except lists of numbers on one line (matrix rows)."""


def _represent_list(dumper: yaml.SafeDumper, data: list) -> yaml.Node:
    flow = all(isinstance(v, (int, float)) for v in data)
    return dumper.represent_sequence('tag:yaml.org,2002:seq', data, flow_style=flow)


_YamlDumper.add_representer(list, _represent_list)
SAMPLES_FILE = 'samples.jsonl'


def calibration_document(result: 'CalibrationResult', *, nominal_wheel_radius_m: float,
                         nominal_wheel_base_m: float, base_frame: str, laser_frame: str,
                         samples_rejected: int) -> dict[str, Any]:
    """The content of ``calibration.yaml``: SI units, radians; covariance in PARAM_NAMES
    order; a ``diff_drive_controller`` block (nominal values with multipliers, as
    ros2_control's diff_drive_controller takes them) and a ``static_transform`` block."""
    est = result.estimate
    p = {n: float(v) for n, v in zip(PARAM_NAMES, est.params)}
    doc: dict[str, Any] = dict(p)
    doc['covariance'] = [[float(v) for v in row] for row in est.covariance]
    doc['std'] = {n: float(s) for n, s in zip(PARAM_NAMES, est.std)}
    doc['samples_used'] = result.n_inliers
    doc['samples_rejected'] = int(samples_rejected + result.n_samples - result.n_inliers)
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
    x, y, yaw = p['laser_x'], p['laser_y'], p['laser_yaw']
    doc['static_transform'] = {
        'parent': base_frame, 'child': laser_frame, 'x': x, 'y': y, 'z': 0.0, 'yaw': yaw,
        'note': 'z is not observable from planar motion: take it from your robot description',
        'static_transform_publisher': (
            f'ros2 run tf2_ros static_transform_publisher --x {x:.6f} --y {y:.6f} --z 0.0 '
            f'--yaw {yaw:.6f} --frame-id {base_frame} --child-frame-id {laser_frame}'),
    }
    doc['observability'] = result.observability.summary()
    doc['noise'] = result.noise.to_dict()
    return doc


def write_calibration(directory: str | os.PathLike[str], document: dict[str, Any],
                      samples: Iterable[MotionSample], *, meta: dict[str, Any]) -> dict[str, Path]:
    """Write ``calibration.yaml`` and ``samples.jsonl`` into ``directory``, each atomically.
    Raises OutputPathError (nothing is lost: the caller keeps its samples)."""
    out = Path(directory).expanduser()
    sample_list = list(samples)
    paths = {'samples': write_samples(out / SAMPLES_FILE, sample_list, meta=meta),
             'calibration': write_text_atomic(out / CALIBRATION_FILE,
                                              yaml.dump(document, Dumper=_YamlDumper,
                                                                   sort_keys=False))}
    return paths

"""Motion sample files (JSON Lines): read and write.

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
Writes are atomic (:mod:`odom_laser_calib.io.atomic`).
"""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from odom_laser_calib.core.samples import MotionSample, MotionSamples, validate_sample
from odom_laser_calib.errors import SampleFormatError
from odom_laser_calib.io.atomic import write_text_atomic

FORMAT_NAME = 'odom_laser_calib/samples'
FORMAT_VERSION = 1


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

"""A saved ``calibration.yaml`` as the drift monitor's reference, and the calibration set
the monitor writes when its estimate is accepted (a new directory: the old set stays)."""
from __future__ import annotations

import errno
import math
import os
import re
import shutil
import time
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

from odom_laser_calib.core.drift import DriftState, Reference
from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.errors import CalibrationError
from odom_laser_calib.io.atomic import (
    OutputPathError,
    check_file_set_targets,
    expand_path,
    fsync_directory,
    new_save_id,
    os_error_text,
    write_text_atomic,
)
from odom_laser_calib.io.calibration_file import calibration_yaml, parameter_document

#: The file of a calibration set.
CALIBRATION_FILE = 'calibration.yaml'
#: A reference larger than this is refused before it is read: a calibration.yaml is a few kB,
#: and YAML of 100 MB takes a minute and half a GB to parse [bytes].
MAX_REFERENCE_BYTES = 1 << 20
#: The largest time offset a reference may hold [s]: far beyond any estimate's range
#: (``time_offset.max_s``), a value beyond it is a corrupt file.
MAX_TIME_OFFSET_S = 10.0
#: A laser yaw beyond π by more than this is refused (a saved yaw is wrapped) [rad].
YAW_TOLERANCE_RAD = 1e-9
#: Relative tolerance of the covariance's symmetry and of its negative eigenvalues [-].
COVARIANCE_RTOL = 1e-9
#: A save id's UTC time: ``20261218T150102Z-3f9a1c``.
_SAVE_TIME = re.compile(r'^(\d{4})(\d{2})(\d{2})T(\d{2})(\d{2})(\d{2})Z')


class ReferenceFileError(CalibrationError):
    """A reference calibration that cannot be read or used."""


#: What a user should give as the reference, for the messages.
_WHAT_TO_GIVE = "give a calibration.yaml that ~/save or 'odom-laser-calib bag' wrote"


def _yaml_problem(exc: yaml.YAMLError) -> str:
    """One line of a YAML error: what is wrong and where (PyYAML's text spans lines)."""
    mark = getattr(exc, 'problem_mark', None)
    problem = getattr(exc, 'problem', None) or ' '.join(str(exc).split())
    where = f' at line {mark.line + 1}, column {mark.column + 1}' if mark is not None else ''
    return f'{problem}{where}'


def made_from_save_id(save_id: str) -> str:
    """The UTC time a save id records, as ``2026-12-18 15:01 UTC`` ('' if it is none)."""
    m = _SAVE_TIME.match(save_id or '')
    if not m:
        return ''
    y, mo, d, h, mi, _ = m.groups()
    return f'{y}-{mo}-{d} {h}:{mi} UTC'


def _number(doc: Mapping[str, Any], key: str, path: Path, *, what: str = '') -> float:
    """``doc[key]`` as a finite float; ReferenceFileError naming ``what + key`` if not."""
    value = doc.get(key)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not math.isfinite(float(value)):
        raise ReferenceFileError(f'{path}: {what}{key} is {value!r}, not a finite number: is '
                                 "this an odom_laser_calib calibration.yaml?")
    return float(value)


def _covariance_problem(cov: np.ndarray) -> str:
    """'' for a covariance (symmetric, positive semi-definite, not zero), else what it is."""
    scale = float(np.max(np.abs(cov)))
    if scale == 0.0:
        return 'is all zeros'
    if np.any(np.diag(cov) < 0.0):
        return f'has a negative diagonal ({np.diag(cov).min():g})'
    if np.max(np.abs(cov - cov.T)) > COVARIANCE_RTOL * scale:
        return 'is not symmetric'
    lowest = float(np.linalg.eigvalsh(cov)[0])
    if lowest < -COVARIANCE_RTOL * scale:
        return f'is not positive semi-definite (eigenvalue {lowest:g})'
    return ''


def reference_from_document(doc: Any, path: Path) -> Reference:
    """The :class:`Reference` a calibration.yaml document holds. Raises ReferenceFileError
    naming the first missing or bad entry."""
    if not isinstance(doc, Mapping):
        raise ReferenceFileError(f'{path}: not a calibration.yaml (a mapping of the six '
                                 f'parameters {", ".join(PARAM_NAMES)})')
    params = np.array([_number(doc, n, path) for n in PARAM_NAMES])
    if params[0] <= 0.0 or params[1] <= 0.0 or params[2] <= 0.0:
        raise ReferenceFileError(f'{path}: wheel radii and base must be positive, got '
                                 f'{params[:3].tolist()}')
    try:
        cov = np.array(doc.get('covariance'), dtype=float)
    except (TypeError, ValueError) as exc:
        raise ReferenceFileError(f'{path}: covariance is not a 6x6 matrix of numbers') from exc
    if cov.shape != (6, 6) or not np.all(np.isfinite(cov)):
        raise ReferenceFileError(f'{path}: covariance is not a finite 6x6 matrix '
                                 f'(shape {cov.shape})')
    problem = _covariance_problem(cov)
    if problem:
        raise ReferenceFileError(f'{path}: covariance {problem}: is this the calibration.yaml '
                                 'that was saved?')
    if abs(params[5]) > math.pi + YAW_TOLERANCE_RAD:
        raise ReferenceFileError(f'{path}: laser_yaw is {float(params[5]):g} rad, outside '
                                 '[-pi, pi] (a saved yaw is wrapped)')
    std = doc.get('std')
    if isinstance(std, Mapping):
        for name in PARAM_NAMES:
            if name in std and not _number(std, name, path, what='std.') >= 0.0:
                raise ReferenceFileError(f'{path}: std.{name} is {std[name]!r}, not >= 0')
    noise = doc.get('noise') if isinstance(doc.get('noise'), Mapping) else {}
    try:
        noise_values = tuple(float(noise[k]) for k in ('std_x', 'std_y', 'std_theta'))
        noise_std = noise_values if all(math.isfinite(v) and v > 0.0 for v in noise_values) \
            else None
    except (KeyError, TypeError, ValueError):
        noise_std = None
    offset = doc.get('time_offset') if isinstance(doc.get('time_offset'), Mapping) else {}
    delta_s = _number(offset, 'value', path, what='time_offset.') if 'value' in offset else 0.0
    if abs(delta_s) > MAX_TIME_OFFSET_S:
        raise ReferenceFileError(f'{path}: time_offset.value is {delta_s:g} s, beyond '
                                 f'{MAX_TIME_OFFSET_S:g} s: not a time offset of a calibration')
    nominal = doc.get('nominal') if isinstance(doc.get('nominal'), Mapping) else {}
    for key in ('wheel_radius', 'wheel_base'):
        if not _number(nominal, key, path, what='nominal.') > 0.0:
            raise ReferenceFileError(f'{path}: nominal.{key} is {nominal[key]!r}, not positive '
                                     '(the odometry is read with it)')
    save_id = str(doc.get('save_id') or '')
    made = made_from_save_id(save_id)
    if not made:
        try:
            made = time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime(path.stat().st_mtime))
        except OSError:
            made = ''
    return Reference(params=params, covariance=0.5 * (cov + cov.T), noise_std=noise_std,
                     time_offset_s=delta_s, source=str(path), made=made, save_id=save_id)


def laser_documents(doc: Mapping[str, Any], path: Path) -> dict[str, dict[str, Any]]:
    """A calibration.yaml of several lasers (``lasers:``) as one document per calibrated
    laser, by topic: the wheels, that laser's pose, its block of ``joint_covariance``, its
    time offset and frame, as a one-laser file has them; ``{}`` for a one-laser file.
    Raises ReferenceFileError for a ``lasers:`` entry it cannot read."""
    lasers, joint = doc.get('lasers'), doc.get('joint_covariance')
    if not isinstance(lasers, Mapping):
        return {}
    try:
        names = list(joint['names'])
        cov = np.array(joint['matrix'], dtype=float)
        out = {}
        for frame, entry in lasers.items():
            if 'laser_x' not in entry:
                continue  # left out of the calibration
            index = [names.index(n) for n in PARAM_NAMES[:3]] + \
                [names.index(f'{frame}.{n}') for n in PARAM_NAMES[3:]]
            one = {k: v for k, v in doc.items()
                   if k not in ('lasers', 'relative_poses', 'joint_covariance')}
            one.update({n: entry[n] for n in PARAM_NAMES[3:]})
            one['covariance'] = cov[np.ix_(index, index)].tolist()
            one['frames'] = {**doc.get('frames', {}), 'laser': str(frame)}
            one['time_offset'] = entry.get('time_offset', {})
            one['static_transform'] = entry.get('static_transform', {})
            out[str(entry['topic'])] = one
        return out
    except (KeyError, TypeError, ValueError, IndexError) as exc:
        raise ReferenceFileError(f'{path}: its lasers: and joint_covariance: do not fit '
                                 f'together ({type(exc).__name__}: {exc})') from exc


def read_reference(path: str | os.PathLike[str]) -> tuple[Reference, dict[str, Any]]:
    """The reference in a calibration.yaml (a directory: its calibration.yaml) and the whole
    document (frames, nominal values). Raises ReferenceFileError."""
    p = expand_path(path)
    if p.is_dir():
        p = p / CALIBRATION_FILE
    try:
        size = p.stat().st_size
        if size > MAX_REFERENCE_BYTES:
            raise ReferenceFileError(f'{p} is {size / 1e6:.1f} MB, not a calibration.yaml '
                                     f'(a few kB; at most {MAX_REFERENCE_BYTES >> 20} MiB '
                                     f'is read): {_WHAT_TO_GIVE}')
        text = p.read_text(encoding='utf-8')
    except OSError as exc:  # os_error_text's advice is for writing: only what the OS said
        code = f' [{errno.errorcode[exc.errno]}]' if exc.errno in errno.errorcode else ''
        raise ReferenceFileError(f'cannot read the reference calibration {p}: '
                                 f'{exc.strerror or exc}{code} ({_WHAT_TO_GIVE})') from exc
    except UnicodeDecodeError as exc:
        raise ReferenceFileError(f'{p} is not a text file (not UTF-8 at byte {exc.start}): '
                                 f'{_WHAT_TO_GIVE}') from exc
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ReferenceFileError(f'{p} is not valid YAML: {_yaml_problem(exc)} '
                                 f'({_WHAT_TO_GIVE})') from exc
    return reference_from_document(doc, p), doc


def accepted_document(accepted: Reference, previous: Reference, state: DriftState,
                      previous_doc: Mapping[str, Any], *, save_id: str) -> dict[str, Any]:
    """calibration.yaml of an accepted drift estimate: the parameter blocks as a saved
    calibration has them, the frames and nominal values of the previous one, and a
    ``monitor`` block (what it came from, the drift of each parameter ± σ, z)."""
    frames = previous_doc.get('frames') or {}
    nominal = previous_doc.get('nominal') or {}
    transform = previous_doc.get('static_transform') or {}
    doc: dict[str, Any] = {'save_id': save_id}
    doc.update(parameter_document(
        accepted.params, accepted.covariance,
        nominal_wheel_radius_m=float(nominal.get('wheel_radius', accepted.params[0])),
        nominal_wheel_base_m=float(nominal.get('wheel_base', accepted.params[2])),
        base_frame=str(frames.get('base', 'base_link')),
        laser_frame=str(frames.get('laser', 'laser')),
        upside_down=abs(float(transform.get('roll', 0.0) or 0.0)) > 1.0,
        samples_used=state.samples - state.outliers, samples_rejected=state.outliers))
    if 'time_offset' in previous_doc:
        doc['time_offset'] = {'value': accepted.time_offset_s, 'estimated': False,
                              'note': 'kept from the previous calibration'}
    doc['noise'] = {'estimated': True, 'std_x': state.noise_std[0],
                    'std_y': state.noise_std[1], 'std_theta': state.noise_std[2]}
    doc['monitor'] = {
        'previous': {'file': previous.source, 'save_id': previous.save_id,
                     'made': previous.made},
        'window_s': state.window_s,
        'drift': {p.name: {'change': p.change, 'std': p.std, 'z': p.z,
                           'observable': p.observable,
                           'alarm': p.alarm is not None} for p in state.parameters},
        'note': 'parameters the driving did not determine keep the previous value and sigma',
    }
    return doc


def write_accepted(directory: str | os.PathLike[str], accepted: Reference, previous: Reference,
                   state: DriftState, previous_doc: Mapping[str, Any]) -> Path:
    """Write the accepted calibration as a new set ``<directory>/<save id>/calibration.yaml``;
    returns its path. The set is written into ``.<save id>.tmp/`` beside it and renamed at
    the end: a failed or killed write leaves no ``<save id>/`` (a kill, a hidden ``.tmp``).
    Nothing existing is changed. Raises OutputPathError."""
    save_id = new_save_id()
    out = check_file_set_targets(directory, ())
    staging, target = out / f'.{save_id}.tmp', out / save_id
    try:
        out.mkdir(parents=True, exist_ok=True)
        staging.mkdir()
        try:
            document = accepted_document(accepted, previous, state, previous_doc,
                                         save_id=save_id)
            write_text_atomic(staging / CALIBRATION_FILE, calibration_yaml(document))
            fsync_directory(staging)
            os.rename(staging, target)
        finally:
            shutil.rmtree(staging, ignore_errors=True)  # gone after the rename
        fsync_directory(out)
    except OSError as exc:
        raise OutputPathError(f'cannot write into {out}: {os_error_text(exc)}') from exc
    return target / CALIBRATION_FILE

"""Motion sample files: read and write.

A sample file is UTF-8 text holding a stream of JSON objects: one per line (JSON Lines, as
this package writes them), several on one line, or one spanning lines (the reference
implementation's published files concatenate them: ``…] }{ "T": …``). Two record forms are
read:

- the reference implementation's (Censi et al.), one constant-speed interval per record:
  ``{"T": 0.79, "phi_l": 0.495, "phi_r": 0.484, "sm": [dx, dy, dθ]}`` with ``T`` [s], wheel
  angular *velocities* ``phi_l``, ``phi_r`` [rad/s] and the laser motion ``sm`` [m, m, rad];
- this package's own, which keeps the sub-steps, the covariance and the time stamp:
  ``{"start_ns": 1700000000000000000, "steps": [[dφ_L, dφ_R, dt], ...], "sm": [...],
  "sm_cov": [[...], [...], [...]]}`` with wheel *rotations* [rad] and sub-step durations [s]
  (``start_ns`` and ``sm_cov`` optional), and ``"laser": "<frame_id>"``, the laser whose
  scans gave ``sm``, when the robot has several (``core.joint``).

An optional first object ``{"format": "odom_laser_calib/samples", "version": 1, "save_id":
"...", "meta": {...}}`` carries the id of the save it belongs to (optional) and metadata
(nominal values, frames, the ground truth of a simulation).

Numbers must be JSON numbers (``true`` or ``"0.5"`` are not); an integer longer than Python
converts (``sys.get_int_max_str_digits()``, 4300 digits by default) is read as an
:class:`OversizedInteger`, which no field takes for a number (a sample holding one is refused
with its field named, like any other value that is not a number). Duplicated records (a bag
replayed, a file appended twice) are not new information: a record with the ``start_ns`` of
an earlier one, or without a stamp and identical to an earlier one, is dropped, and
:func:`read_sample_file` says which. Errors name the file and the line (and column).
Writes are atomic (:mod:`odom_laser_calib.io.atomic`).
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import re
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator

import numpy as np
from numpy.typing import NDArray

from odom_laser_calib.config import EstimatorConfig, TimeOffsetConfig
from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.core.samples import (
    EdgeGrid,
    MotionSample,
    MotionSamples,
    validate_sample,
)
from odom_laser_calib.errors import SampleFormatError
from odom_laser_calib.io.atomic import write_text_atomic

FORMAT_NAME = 'odom_laser_calib/samples'
FORMAT_VERSION = 1
#: ``start_ns`` is a signed 64-bit integer [ns].
_INT64 = (-(2 ** 63), 2 ** 63 - 1)
#: JSON white space between objects.
_WHITESPACE = re.compile(r'[ \t\n\r]*')
#: Bytes of a file scanned for NUL to call it binary.
_BINARY_PROBE = 8192
#: The types json gives numbers (bool, a subclass of int, is not one).
_NUMERIC = (int, float)
#: How the expected shapes of arrays are named in messages.
_SHAPES = {(3,): '[x, y, theta]', (3, 3): 'a 3x3 list of lists',
           (None, 3): 'a list of [dphi_l, dphi_r, dt]', (None, 2): 'a list of [phi_l, phi_r]'}
#: Decimals of the edges' wheel angles written [rad] (their interpolation error is ~1e-4).
_EDGE_DECIMALS = 7
#: The most of a file's first line read for its header's save id [bytes].
_HEADER_MAX_BYTES = 1 << 20


@dataclass(frozen=True)
class OversizedInteger:
    """A JSON integer with more digits than Python converts to an int
    (``sys.get_int_max_str_digits()``): what the reader holds in its place, so that the field's
    check names it instead of a ``ValueError`` from the JSON decoder. Not a number."""

    digits: int

    def __repr__(self) -> str:
        return f'an integer of {self.digits} digits'


def _parse_int(literal: str) -> int | OversizedInteger:
    """``int(literal)`` for the JSON decoder, or an OversizedInteger beyond the digit limit."""
    try:
        return int(literal)
    except ValueError:  # the decoder passes only valid literals: this is the digit limit
        return OversizedInteger(len(literal.lstrip('-')))


@dataclass(frozen=True)
class Duplicate:
    """A dropped record: its ``line``, the ``first_line`` of the record it repeats, and
    whether the content is the same (False: same ``start_ns``, different values)."""

    line: int
    first_line: int
    same_content: bool


@dataclass(frozen=True)
class SampleFile:
    """What :func:`read_sample_file` read: the samples (duplicates dropped), the header's
    ``meta``, the line of each sample, the dropped duplicates and other notes."""

    path: Path
    samples: MotionSamples
    meta: dict[str, Any]
    lines: NDArray[np.int64]
    duplicates: tuple[Duplicate, ...] = ()
    notes: tuple[str, ...] = ()

    def duplicates_summary(self) -> str:
        """One sentence on the dropped duplicates ('' when there are none)."""
        if not self.duplicates:
            return ''
        n = len(self.duplicates)
        differing = sum(not d.same_content for d in self.duplicates)
        lines = format_line_ranges([d.line for d in self.duplicates])
        firsts = format_line_ranges(sorted({d.first_line for d in self.duplicates}))
        detail = (f'; {differing} of them with the same start_ns but other values'
                  if differing else '')
        return (f'dropped {n} duplicate sample{"s" * (n != 1)} (a replayed bag or a file '
                f'written twice is not new information): {lines} repeat {firsts}{detail}')


def format_line_ranges(lines: Iterable[int], *, max_ranges: int = 4) -> str:
    """``[3, 4, 5, 9]`` → ``'lines 3–5, 9'``; at most ``max_ranges`` ranges, then '…'."""
    ranges: list[list[int]] = []
    for n in lines:
        if ranges and n == ranges[-1][1] + 1:
            ranges[-1][1] = n
        else:
            ranges.append([n, n])
    text = ', '.join(f'{a}' if a == b else f'{a}–{b}' for a, b in ranges[:max_ranges])
    more = f', … ({len(ranges) - max_ranges} more ranges)' if len(ranges) > max_ranges else ''
    single = len(ranges) == 1 and ranges[0][0] == ranges[0][1]
    return f'{"line" if single else "lines"} {text}{more}'


def read_samples(path: str | os.PathLike[str]) -> tuple[MotionSamples, dict[str, Any]]:
    """Read a sample file; returns the packed samples and the header's ``meta``. Duplicated
    records are dropped (:func:`read_sample_file` says which). Raises SampleFormatError."""
    sample_file = read_sample_file(path)
    return sample_file.samples, sample_file.meta


def read_sample_file(path: str | os.PathLike[str], *,
                     drop_duplicates: bool = True) -> SampleFile:
    """Read a sample file (see the module docstring). Raises SampleFormatError naming the
    file and the line, also for a file without any sample."""
    p = Path(path)
    text = _read_text(p)
    meta: dict[str, Any] | None = None
    notes: list[str] = []
    items: list[MotionSample] = []
    lines: list[int] = []
    duplicates: list[Duplicate] = []
    seen: dict[Any, tuple[int, bytes]] = {}
    for lineno, record in iter_json_objects(text, p):
        if not isinstance(record, dict):
            raise SampleFormatError(f'{p}, line {lineno}: expected a JSON object, got '
                                    f'{_kind(record)}')
        if 'format' in record:
            header_meta = _check_header(record, p, lineno)
            if meta is None:
                meta = header_meta
            elif header_meta != meta:
                notes.append(f'line {lineno}: another header (files concatenated?); its meta '
                             'is ignored')
            continue
        try:
            sample = sample_from_record(record)
        except (KeyError, SampleFormatError) as exc:
            raise SampleFormatError(f'{p}, line {lineno}: {_describe(exc)}') from exc
        key, content = _identity(sample)
        if drop_duplicates and key in seen:
            first_line, first_content = seen[key]
            duplicates.append(Duplicate(lineno, first_line, content == first_content))
            continue
        seen[key] = (lineno, content)
        items.append(sample)
        lines.append(lineno)
    if not items:
        what = 'only a header' if meta is not None else 'no JSON object'
        raise SampleFormatError(f'{p}: no motion samples in the file ({what}); expected one '
                                'JSON object per keyframe interval')
    try:
        samples = MotionSamples.pack(items, validate=False)  # each one was validated
    except SampleFormatError as exc:
        raise SampleFormatError(f'{p}: {exc}') from exc
    return SampleFile(p, samples, meta or {}, np.array(lines, dtype=np.int64),
                      tuple(duplicates), tuple(notes))


def _read_text(p: Path) -> str:
    """The file as text; a binary or non-UTF-8 file is named with the position of the first
    byte that is not UTF-8."""
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise SampleFormatError(f'{p}: cannot read sample file: {exc.strerror}') from exc
    try:
        return data.decode('utf-8-sig')
    except UnicodeDecodeError as exc:
        offset = exc.start + (3 if data.startswith(b'\xef\xbb\xbf') else 0)
        line = data.count(b'\n', 0, offset) + 1
        column = offset - (data.rfind(b'\n', 0, offset) + 1) + 1
        where = f'{p}, line {line}, column {column} (byte {offset})'
        if b'\0' in data[:_BINARY_PROBE]:
            raise SampleFormatError(f'{where}: a binary file, not a JSON sample file') from exc
        raise SampleFormatError(
            f'{where}: not UTF-8 text (byte 0x{data[offset]:02x}); sample files are UTF-8 '
            'JSON (a Latin-1 file converts with iconv -f latin1 -t utf-8)') from exc


def iter_json_objects(text: str, path: str | os.PathLike[str] = '<text>'
                      ) -> Iterator[tuple[int, Any]]:
    """The JSON values of ``text`` in order, each with the line it starts on: one per line,
    several on a line or one over several lines, separated by white space or nothing.
    Raises SampleFormatError with the line and column of bad JSON."""
    decoder = json.JSONDecoder(parse_int=_parse_int)
    position = _Position(text)
    pos, end = 0, len(text)
    while True:
        pos = _WHITESPACE.match(text, pos).end()
        if pos >= end:
            return
        start_line, _ = position.at(pos)
        try:
            value, pos_next = decoder.raw_decode(text, pos)
        except json.JSONDecodeError as exc:
            line, column = position.at(exc.pos)
            where = 'end of file' if exc.pos >= end else f'line {line}, column {column}'
            started = f' (in the object that starts on line {start_line})' \
                if line != start_line or exc.pos >= end else ''
            raise SampleFormatError(f'{path}, {where}: not valid JSON: {exc.msg}{started}') \
                from exc
        except RecursionError as exc:
            raise SampleFormatError(f'{path}, line {start_line}: not valid JSON: nested too '
                                    'deeply (a sample is a flat object of short lists)') from exc
        yield start_line, value
        pos = pos_next


class _Position:
    """Line and column (1-based) of character offsets that only grow: O(length) in all."""

    def __init__(self, text: str) -> None:
        self._text = text
        self._pos = 0
        self._line = 1
        self._line_start = 0

    def at(self, pos: int) -> tuple[int, int]:
        if pos < self._pos:  # an error position before the last object's start: recount
            self._pos, self._line, self._line_start = 0, 1, 0
        newlines = self._text.count('\n', self._pos, pos)
        if newlines:
            self._line += newlines
            self._line_start = self._text.rfind('\n', self._pos, pos) + 1
        self._pos = pos
        return self._line, pos - self._line_start + 1


def _identity(sample: MotionSample) -> tuple[Any, bytes]:
    """Duplicate key (the stamp, or the content without one) and the content."""
    cov = b'' if sample.laser_covariance is None else np.asarray(sample.laser_covariance).tobytes()
    content = (np.asarray(sample.wheel_steps).tobytes() + np.asarray(sample.laser_motion).tobytes()
               + cov)
    return (('start_ns', sample.laser, sample.start_ns) if sample.start_ns is not None
            else content), content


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


def truth_from_meta(meta: dict[str, Any]) -> tuple[dict[str, float] | None, str]:
    """``meta['truth']`` as the six parameters [m, rad], or None and why it cannot be used
    ('' when the file has no truth at all)."""
    if 'truth' not in meta:
        return None, ''
    truth = meta['truth']
    if not isinstance(truth, dict):
        return None, f'meta.truth is {_kind(truth)}, not a mapping of the six parameters'
    missing = [n for n in PARAM_NAMES if n not in truth]
    if missing:
        return None, f'meta.truth lacks {", ".join(missing)}'
    out = {}
    for name in PARAM_NAMES:
        try:
            out[name] = _number(truth[name], f'meta.truth.{name}')
        except SampleFormatError as exc:
            return None, str(exc)
        if not math.isfinite(out[name]):
            return None, f'meta.truth.{name} is not finite ({out[name]})'
    return out, ''


#: The settings of the estimate that a sample file's ``meta.settings`` records: estimator
#: fields, and the time offset's (:func:`settings_meta`).
_ESTIMATOR_SETTINGS = ('refine', 'outlier_iterations', 'outlier_fraction',
                       'inlier_chi2_quantile', 'min_samples')


def settings_meta(estimator: EstimatorConfig, time_offset: TimeOffsetConfig) -> dict[str, Any]:
    """``meta.settings``: what ``solve`` needs to give the saved estimate again from the
    saved samples (the estimator's outlier and refinement settings, the time offset's)."""
    return {'estimator': {k: getattr(estimator, k) for k in _ESTIMATOR_SETTINGS},
            'time_offset': dataclasses.asdict(time_offset)}


def settings_from_meta(meta: dict[str, Any]) -> tuple[EstimatorConfig, TimeOffsetConfig, str]:
    """The settings ``meta.settings`` records (:func:`settings_meta`), the defaults for what
    it lacks; and what was unusable ('' when nothing)."""
    settings = meta.get('settings')
    configs = {'estimator': EstimatorConfig(), 'time_offset': TimeOffsetConfig()}
    if settings is None:
        return configs['estimator'], configs['time_offset'], ''
    if not isinstance(settings, dict):
        return (configs['estimator'], configs['time_offset'],
                f'meta.settings is {_kind(settings)}, not a mapping: default settings used')
    problems = []
    for section, default in list(configs.items()):
        values = settings.get(section, {})
        if not isinstance(values, dict):
            problems.append(f'meta.settings.{section}')
            continue
        given, bad = {}, []
        for key, value in values.items():
            want = type(getattr(default, key, None))
            if hasattr(default, key) and (type(value) is want or want is float
                                          and type(value) is int):
                given[key] = want(value)
            else:
                bad.append(f'meta.settings.{section}.{key}')
        problems += bad
        configs[section] = dataclasses.replace(default, **given)
    note = '' if not problems else f'{"; ".join(problems)} unusable: defaults used for them'
    return configs['estimator'], configs['time_offset'], note


def sample_from_record(record: dict[str, Any]) -> MotionSample:
    """One sample from either record form (see the module docstring). Raises
    SampleFormatError (or KeyError for a missing field)."""
    sm = _array(record['sm'], 'sm', (3,))
    cov = None if record.get('sm_cov') is None else _array(record['sm_cov'], 'sm_cov', (3, 3))
    if 'steps' in record:
        steps = _array(record['steps'], 'steps', (None, 3))
        if steps.shape[0] == 0:
            raise SampleFormatError('"steps" must be a non-empty list of [dphi_l, dphi_r, dt]')
        edges, grid = _edges(record.get('edges'))
        deskew, timing, period, offset = (
            None if record.get(k) is None else _number(record[k], k)
            for k in ('deskew_offset', 'odometry_timing', 'odometry_period', 'odometry_offset'))
        laser = record.get('laser', '')
        if not isinstance(laser, str):
            raise SampleFormatError(f'"laser" must be a frame id (a string), got {_kind(laser)}')
        sample = MotionSample(steps, sm, cov, _stamp(record.get('start_ns')), edges, grid,
                              deskew, timing, period, offset, laser)
    else:
        duration = _number(record['T'], 'T')
        if not duration > 0.0:
            raise SampleFormatError(f'"T" must be > 0 s, got {duration}')
        sample = MotionSample.constant_speed(duration_s=duration,
                                             left_rad_s=_number(record['phi_l'], 'phi_l'),
                                             right_rad_s=_number(record['phi_r'], 'phi_r'),
                                             laser_motion=sm, laser_covariance=cov)
    validate_sample(sample)
    return sample


def _edges(value: Any) -> tuple[NDArray[np.float64] | None, EdgeGrid | None]:
    """The optional ``"edges": {"dt": step [s], "start": [[φ_L, φ_R], ...], "end": [...]}``:
    the odometry around both ends of the interval, for the time offset."""
    if value is None:
        return None, None
    if not isinstance(value, dict):
        raise SampleFormatError(f'"edges" must be an object, got {_kind(value)}')
    step = _number(value.get('dt'), 'edges.dt')
    start = _array(value.get('start'), 'edges.start', (None, 2))
    end = _array(value.get('end'), 'edges.end', (None, 2))
    n = start.shape[0]
    if not (step > 0.0 and n >= 3 and n % 2 == 1 and end.shape[0] == n):
        raise SampleFormatError('"edges" needs dt > 0 and "start" and "end" of one odd length '
                                f'(>= 3), got dt {step}, {n} and {end.shape[0]} points')
    return np.stack([start, end]), EdgeGrid(step_s=step, n=n)


def _kind(value: Any) -> str:
    """How a JSON value is named in messages."""
    if value is None:
        return 'null'
    if isinstance(value, bool):
        return f'a boolean ({str(value).lower()})'
    if isinstance(value, str):
        return f'a string ({value[:20]!r})'
    if isinstance(value, list):
        return 'a list'
    if isinstance(value, dict):
        return 'an object'
    return f'{value!r}'


def _number(value: Any, name: str) -> float:
    """A JSON number as float; booleans, strings and null are not numbers."""
    if isinstance(value, OversizedInteger):
        raise SampleFormatError(f'"{name}" holds a number too large for a float ({value!r}, '
                                f'more than the {sys.get_int_max_str_digits()} Python reads)')
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SampleFormatError(f'"{name}" must be a number, got {_kind(value)}')
    try:
        return float(value)
    except OverflowError as exc:
        raise SampleFormatError(f'"{name}" is too large for a float') from exc


def _array(value: Any, name: str, shape: tuple[int | None, ...]) -> NDArray[np.float64]:
    """A list (of lists) of JSON numbers of ``shape`` (None: any length) as a float array."""
    rows = value if len(shape) == 2 else [value]
    if not (isinstance(value, list) and (shape[0] is None or len(value) == shape[0])
            and all(isinstance(r, list) and len(r) == shape[-1] for r in rows)):
        raise SampleFormatError(f'"{name}" must be {_SHAPES[shape]}, got {_size(value, shape)}')
    flat = [x for r in rows for x in r]
    if not all(type(x) in _NUMERIC for x in flat):  # JSON numbers are exactly int or float
        _number(next(x for x in flat if type(x) not in _NUMERIC), name)
    try:
        return np.array(value, dtype=float).reshape([len(value) if d is None else d
                                                     for d in shape])
    except OverflowError as exc:
        raise SampleFormatError(f'"{name}" holds a number too large for a float') from exc


def _size(value: Any, shape: tuple[int | None, ...]) -> str:
    """What a list of the wrong shape holds, for the message."""
    if not isinstance(value, list):
        return _kind(value)
    if len(shape) == 2 and (shape[0] is None or len(value) == shape[0]):
        bad = next(r for r in value if not (isinstance(r, list) and len(r) == shape[1]))
        return f'{len(bad)} elements' if isinstance(bad, list) else _kind(bad)
    return f'{len(value)} elements'


def _stamp(value: Any) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int) \
            or not _INT64[0] <= value <= _INT64[1]:
        raise SampleFormatError(f'"start_ns" must be an integer in the int64 range [ns], got '
                                f'{_kind(value) if not isinstance(value, int) else value}')
    return value


def sample_to_record(sample: MotionSample) -> dict[str, Any]:
    record: dict[str, Any] = {'laser': sample.laser} if sample.laser else {}
    if sample.start_ns is not None:
        record['start_ns'] = int(sample.start_ns)
    record['steps'] = np.asarray(sample.wheel_steps, dtype=float).tolist()
    record['sm'] = np.asarray(sample.laser_motion, dtype=float).tolist()
    if sample.laser_covariance is not None:
        record['sm_cov'] = np.asarray(sample.laser_covariance, dtype=float).tolist()
    if sample.edges is not None and sample.edge_grid is not None:
        edges = np.round(np.asarray(sample.edges, dtype=float), _EDGE_DECIMALS)
        record['edges'] = {'dt': sample.edge_grid.step_s, 'start': edges[0].tolist(),
                           'end': edges[1].tolist()}
    if sample.deskew_offset_s is not None:
        record['deskew_offset'] = float(sample.deskew_offset_s)
    if sample.timing_miss is not None:
        record['odometry_timing'] = float(f'{sample.timing_miss:.4g}')
    if sample.odometry_period_s is not None:
        record['odometry_period'] = float(f'{sample.odometry_period_s:.6g}')
    if sample.odometry_offset_s is not None:
        record['odometry_offset'] = float(f'{sample.odometry_offset_s:.6g}')
    return record


def write_samples(path: str | os.PathLike[str], samples: Iterable[MotionSample], *,
                  meta: dict[str, Any] | None = None, save_id: str | None = None) -> Path:
    """Write samples in the package's own format, atomically; ``save_id`` (the save the
    file belongs to) goes into the header. Raises OutputPathError."""
    header: dict[str, Any] = {'format': FORMAT_NAME, 'version': FORMAT_VERSION}
    if save_id is not None:
        header['save_id'] = save_id
    lines = [json.dumps({**header, 'meta': meta or {}})]
    lines += [json.dumps(sample_to_record(s)) for s in samples]
    return write_text_atomic(path, '\n'.join(lines) + '\n')


def header_save_id(path: str | os.PathLike[str]) -> str | None:
    """The ``save_id`` in the header (the first line) of a sample file this package wrote;
    None when it has none. Raises OSError when the file cannot be read."""
    with open(path, 'rb') as f:
        line = f.readline(_HEADER_MAX_BYTES)
    try:
        record = json.loads(line)
    except (ValueError, RecursionError):
        return None
    value = record.get('save_id') if isinstance(record, dict) and \
        record.get('format') == FORMAT_NAME else None
    return value if isinstance(value, str) else None

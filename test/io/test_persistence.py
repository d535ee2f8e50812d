"""Sample files: the reference format, the package's own, and their errors."""
from __future__ import annotations

import errno
import json
import os
import re

import numpy as np
import pytest
from sim_samples import TRUE_PARAMS, draw

from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.errors import SampleFormatError
from odom_laser_calib.io.atomic import OutputPathError
from odom_laser_calib.io.samples_file import (
    header_save_id,
    read_sample_file,
    read_samples,
    truth_from_meta,
    write_samples,
)

TRUTH = {n: float(v) for n, v in zip(PARAM_NAMES, TRUE_PARAMS)}


def test_reads_reference_format_as_one_constant_speed_step(tmp_path):
    path = tmp_path / 'ref.json'
    path.write_text('{"T": 0.79, "phi_l": 0.495, "phi_r": 0.484, "sm": [0.01, 0.002, -0.003]}\n'
                    '\n'
                    '{"T": 0.5, "phi_l": -1.0, "phi_r": 1.0, "sm": [0, 0, 0.1], "extra": 1}\n')
    samples, meta = read_samples(path)
    assert len(samples) == 2 and meta == {}
    assert np.allclose(samples.steps[0], [0.495 * 0.79, 0.484 * 0.79, 0.79])
    assert np.allclose(samples.laser_motion[1], [0, 0, 0.1])
    assert samples.laser_covariance is None


def test_own_format_round_trips_sub_steps_covariance_and_stamps(tmp_path):
    d = draw(np.random.default_rng(0), 30, with_covariance=True, max_sub_steps=4)
    path = write_samples(tmp_path / 'out' / 'samples.jsonl', d.samples.to_list(),
                         meta={'frames': {'base': 'base_link'}})
    samples, meta = read_samples(path)
    assert meta == {'frames': {'base': 'base_link'}}
    assert np.array_equal(samples.offsets, d.samples.offsets)
    assert np.array_equal(samples.steps, d.samples.steps)
    assert np.array_equal(samples.laser_covariance, d.samples.laser_covariance)
    assert np.array_equal(samples.start_ns, d.samples.start_ns)
    assert oct(path.stat().st_mode & 0o777) == oct(0o666 & ~_umask())
    assert not [p for p in path.parent.iterdir() if p.name.endswith('.tmp')]


def test_the_save_id_is_in_the_header_and_does_not_change_what_is_read(tmp_path):
    d = draw(np.random.default_rng(1), 5)
    with_id = write_samples(tmp_path / 'a.jsonl', d.samples.to_list(), meta={'source': 'x'},
                            save_id='20261218T150102Z-abc123')
    without = write_samples(tmp_path / 'b.jsonl', d.samples.to_list(), meta={'source': 'x'})
    assert json.loads(with_id.read_text().splitlines()[0])['save_id'] == \
        '20261218T150102Z-abc123'
    assert header_save_id(with_id) == '20261218T150102Z-abc123'
    assert header_save_id(without) is None
    a, b = read_sample_file(with_id), read_sample_file(without)
    assert a.meta == b.meta == {'source': 'x'} and not a.notes
    assert np.array_equal(a.samples.laser_motion, b.samples.laser_motion)
    reference = tmp_path / 'ref.json'
    reference.write_text('{"T": 0.79, "phi_l": 0.495, "phi_r": 0.484, "sm": [0, 0, 0], '
                         '"save_id": "not a header"}\n')
    assert header_save_id(reference) is None


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@pytest.mark.parametrize('line, message', [
    ('{"T": 1.0, "phi_l": 1.0, "sm": [0, 0, 0]}', "line 2: missing field 'phi_r'"),
    ('{"T": 1.0, "phi_l": 1, "phi_r": 1, "sm": [0, 0]}', 'line 2: "sm" must be'),
    ('{"T": 1.0, "phi_l": 1, "phi_r": 1, "sm": [0, 0, NaN]}', 'line 2: non-finite'),
    ('{"T": -1.0, "phi_l": 1, "phi_r": 1, "sm": [0, 0, 0]}', 'line 2: "T" must be > 0'),
    ('{"T": 1.0, "phi_l": 1, "phi_r": 1, "sm": [0, 0, 0',
     "end of file: not valid JSON: Expecting ',' delimiter (in the object that starts on line 2)"),
    ('{"T": 1.0, "phi_l": 1, "phi_r": 1, "sm": [0, 0, 0]} x',
     'line 2, column 53: not valid JSON: Expecting value'),
    ('[1, 2, 3]', 'line 2: expected a JSON object, got a list'),
    ('{"T": 1.0, "phi_l": true, "phi_r": 1, "sm": [0, 0, 0]}',
     'line 2: "phi_l" must be a number, got a boolean (true)'),
    ('{"T": 1.0, "phi_l": "0.5", "phi_r": 1, "sm": [0, 0, 0]}',
     'line 2: "phi_l" must be a number, got a string'),
    ('{"T": 1.0, "phi_l": 1, "phi_r": 1, "sm": [0, false, 0]}',
     'line 2: "sm" must be a number, got a boolean (false)'),
    ('{"steps": [[1, true, 0.1]], "sm": [0, 0, 0]}', 'line 2: "steps" must be a number'),
    ('{"steps": [[1, 1, 0.1], [1, 1]], "sm": [0, 0, 0]}',
     'line 2: "steps" must be a list of [dphi_l, dphi_r, dt], got 2 elements'),
    ('{"start_ns": 9223372036854775808, "steps": [[1, 1, 0.1]], "sm": [0, 0, 0]}',
     'line 2: "start_ns" must be an integer in the int64 range'),
    ('{"start_ns": 1.5e18, "steps": [[1, 1, 0.1]], "sm": [0, 0, 0]}',
     'line 2: "start_ns" must be an integer'),
    ('{"T": 1e999, "phi_l": 1, "phi_r": 1, "sm": [0, 0, 0]}', 'line 2: non-finite'),
    ('{"steps": [[1, 1, 0.1]], "sm": [0, 0, 0], "sm_cov": [[1, 0, 0], [0, -1, 0], [0, 0, 1]]}',
     'line 2: laser covariance is not symmetric positive definite'),
    ('{"steps": [], "sm": [0, 0, 0]}', 'line 2: "steps" must be a non-empty list'),
])
def test_malformed_lines_are_named_by_number(tmp_path, line, message):
    path = tmp_path / 'bad.jsonl'
    path.write_text('{"T": 1.0, "phi_l": 1.0, "phi_r": 1.0, "sm": [0, 0, 0]}\n' + line + '\n')
    with pytest.raises(SampleFormatError, match=re.escape(f'{path}, ') + '.*' +
                       re.escape(message)):
        read_samples(path)


def test_mixed_covariance_presence_is_rejected(tmp_path):
    path = tmp_path / 'mixed.jsonl'
    cov = json.dumps(np.eye(3).tolist())
    path.write_text('{"steps": [[1, 1, 0.1]], "sm": [0, 0, 0], "sm_cov": ' + cov + '}\n'
                    '{"steps": [[1, 1, 0.1]], "sm": [0, 0, 0]}\n')
    with pytest.raises(SampleFormatError, match='1 of 2 samples carry a laser covariance'):
        read_samples(path)


def test_unknown_header_is_rejected(tmp_path):
    path = tmp_path / 'h.jsonl'
    path.write_text('{"format": "something_else", "version": 7}\n')
    with pytest.raises(SampleFormatError, match='line 1: unknown header'):
        read_samples(path)


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(SampleFormatError, match='cannot read sample file'):
        read_samples(tmp_path / 'nope.jsonl')


def test_unwritable_directory_raises_output_path_error(tmp_path):
    blocker = tmp_path / 'a_file'
    blocker.write_text('x')
    d = draw(np.random.default_rng(0), 3)
    with pytest.raises(OutputPathError, match='cannot write into'):
        write_samples(blocker / 'sub' / 'samples.jsonl', d.samples.to_list())


def test_a_name_too_long_raises_output_path_error(tmp_path):
    d = draw(np.random.default_rng(0), 3)
    for path in (tmp_path / ('a' * 300), tmp_path / ('a' * 300) / 'samples.jsonl'):
        with pytest.raises(OutputPathError, match=r'File name too long .*\[ENAMETOOLONG\]: a '
                           'name in the path is longer than the file system allows') as info:
            write_samples(path, d.samples.to_list())
        assert info.value.__cause__.errno == errno.ENAMETOOLONG
    assert list(tmp_path.iterdir()) == []


def _reference_records(n: int, seed: int = 0) -> tuple[list[str], np.ndarray]:
    """Reference-format records (one constant-speed step each) and their laser motions."""
    d = draw(np.random.default_rng(seed), n, max_sub_steps=1)
    records = []
    for s in d.samples.to_list():
        (left, right, dt), = s.wheel_steps
        records.append(json.dumps({'T': dt, 'phi_l': left / dt, 'phi_r': right / dt,
                                   'sm': s.laser_motion.tolist()}))
    return records, d.samples.laser_motion


def test_json_object_streams_as_the_reference_files_are_published(tmp_path):
    """Objects concatenated without a line break (`}{`), several on a line, one over lines."""
    records, motion = _reference_records(6)
    spread = json.dumps(json.loads(records[4]), indent=2)  # one object over 10 lines
    path = tmp_path / 'lstraight.tuple'
    path.write_text(f'{records[0]}\n{records[1]}{records[2]}\n{records[3]}  {spread}\n'
                    f'{records[5]}')  # no final line break
    sample_file = read_sample_file(path)
    assert np.array_equal(sample_file.samples.laser_motion, motion)
    assert sample_file.lines.tolist() == [1, 2, 2, 3, 3, 13]


def test_bad_json_in_a_stream_is_named_by_line_and_column(tmp_path):
    records, _ = _reference_records(3)
    path = tmp_path / 's.tuple'
    path.write_text(f'{records[0]}\n{records[1]}{records[2][:-1]},}}\n')
    column = len(records[1]) + len(records[2]) + 1  # the '}' after the ','
    with pytest.raises(SampleFormatError,
                       match=f'line 2, column {column}: not valid JSON: Expecting'):
        read_samples(path)


def test_binary_and_latin_1_files_are_named_with_the_position(tmp_path):
    binary = tmp_path / 'scan.png'
    binary.write_bytes(b'\x89PNG\r\n\x1a\n\0\0\0\rIHDR')
    with pytest.raises(SampleFormatError,
                       match=re.escape(f'{binary}, line 1, column 1 (byte 0): a binary file')):
        read_samples(binary)
    latin = tmp_path / 'latin1.jsonl'
    first = '{"T": 1.0, "phi_l": 1.0, "phi_r": 1.0, "sm": [0, 0, 0]}\n'
    latin.write_bytes(first.encode() + '{"note": "Caf\u00e9", "T": 1}\n'.encode('latin-1'))
    column = len('{"note": "Caf') + 1
    with pytest.raises(SampleFormatError, match=re.escape(
            f'{latin}, line 2, column {column} (byte {len(first) + column - 1}): not UTF-8 '
            'text (byte 0xe9)')):
        read_samples(latin)


def test_a_byte_order_mark_is_accepted(tmp_path):
    records, motion = _reference_records(2)
    path = tmp_path / 'bom.jsonl'
    path.write_bytes(b'\xef\xbb\xbf' + '\n'.join(records).encode())
    assert np.array_equal(read_samples(path)[0].laser_motion, motion)


def test_deep_nesting_is_a_format_error_not_a_recursion_error(tmp_path):
    path = tmp_path / 'deep.jsonl'
    path.write_text('{"T": 1.0, "phi_l": 1.0, "phi_r": 1.0, "sm": [0, 0, 0]}\n'
                    '{"sm": ' + '[' * 100_000 + ']' * 100_000 + '}\n')
    with pytest.raises(SampleFormatError, match='line 2: not valid JSON: nested too deeply'):
        read_samples(path)


@pytest.mark.parametrize('text, what', [
    ('', 'no JSON object'),
    ('\n  \n\t\n', 'no JSON object'),
    ('{"format": "odom_laser_calib/samples", "version": 1, "meta": {}}\n', 'only a header'),
])
def test_a_file_without_samples_is_a_format_error(tmp_path, text, what):
    path = tmp_path / 'empty.jsonl'
    path.write_text(text)
    with pytest.raises(SampleFormatError, match=f'no motion samples in the file \\({what}\\)'):
        read_samples(path)


def test_duplicated_stamped_samples_are_dropped_and_named(tmp_path):
    d = draw(np.random.default_rng(3), 20)
    path = write_samples(tmp_path / 's.jsonl', d.samples.to_list())
    lines = path.read_text().splitlines()
    changed = json.loads(lines[5])
    changed['sm'][0] += 0.01  # same start_ns, other values: still the same interval
    path.write_text('\n'.join(lines + lines[1:] + [json.dumps(changed)]) + '\n')
    sample_file = read_sample_file(path)
    assert np.array_equal(sample_file.samples.laser_motion, d.samples.laser_motion)
    assert np.array_equal(sample_file.samples.start_ns, d.samples.start_ns)
    assert [(x.line, x.first_line) for x in sample_file.duplicates] == \
        [(21 + k, 1 + k) for k in range(1, 21)] + [(42, 6)]
    assert [x.same_content for x in sample_file.duplicates] == [True] * 20 + [False]
    assert sample_file.duplicates_summary() == (
        'dropped 21 duplicate samples (a replayed bag or a file written twice is not new '
        'information): lines 22–42 repeat lines 2–21; 1 of them with the same start_ns but '
        'other values')
    assert len(read_sample_file(path, drop_duplicates=False).samples) == 41


def test_identical_reference_records_are_dropped_and_near_identical_kept(tmp_path):
    records, motion = _reference_records(5)
    near = json.loads(records[2])
    near['sm'][2] += 1e-12
    path = tmp_path / 'ref.tuple'
    path.write_text('\n'.join(records + [records[2], records[0], json.dumps(near)]))
    sample_file = read_sample_file(path)
    assert len(sample_file.samples) == 6
    assert [(x.line, x.first_line) for x in sample_file.duplicates] == [(6, 3), (7, 1)]
    assert sample_file.duplicates_summary().endswith('lines 6–7 repeat lines 1, 3')


def test_a_second_header_is_noted_and_its_meta_ignored(tmp_path):
    d = draw(np.random.default_rng(4), 3)
    a = write_samples(tmp_path / 'a.jsonl', d.samples.to_list(), meta={'source': 'a'})
    b = write_samples(tmp_path / 'b.jsonl', draw(np.random.default_rng(5), 3).samples.to_list(),
                      meta={'source': 'b'})
    both = tmp_path / 'both.jsonl'
    both.write_text(a.read_text() + b.read_text())
    sample_file = read_sample_file(both)
    assert sample_file.meta == {'source': 'a'}
    assert sample_file.notes == ('line 5: another header (files concatenated?); its meta is '
                                 'ignored',)


@pytest.mark.parametrize('meta, problem', [
    ({}, ''),
    ({'truth': None}, 'meta.truth is null, not a mapping of the six parameters'),
    ({'truth': [1, 2]}, 'meta.truth is a list, not a mapping of the six parameters'),
    ({'truth': {'wheel_base': 0.3}}, 'meta.truth lacks wheel_radius_left, wheel_radius_right, '
                                     'laser_x, laser_y, laser_yaw'),
    ({'truth': dict(TRUTH, laser_x='0.1')},
     '"meta.truth.laser_x" must be a number, got a string'),
    ({'truth': dict(TRUTH, laser_yaw=True)},
     '"meta.truth.laser_yaw" must be a number, got a boolean (true)'),
    ({'truth': dict(TRUTH, laser_y=float('nan'))}, 'meta.truth.laser_y is not finite'),
])
def test_unusable_truth_is_ignored_with_the_reason(meta, problem):
    truth, why = truth_from_meta(meta)
    assert truth is None and why.startswith(problem)


def test_usable_truth_is_read():
    assert truth_from_meta({'truth': dict(TRUTH)}) == (TRUTH, '')

"""Sample files with integers longer than Python converts (``sys.get_int_max_str_digits``,
4300 digits by default): a clear error naming the file, the line and the field, as for any
other bad value, never ``ValueError: Exceeds the limit (4300 digits)``."""
from __future__ import annotations

import json
import sys

import pytest

from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.errors import SampleFormatError
from odom_laser_calib.io.samples_file import read_sample_file, truth_from_meta

#: Digits Python converts to an int at most (0: no limit, then nothing here is too long).
INT_DIGITS_LIMIT = sys.get_int_max_str_digits()
#: The integer of the issue: 5000 digits.
HUGE = '9' * 5000
HEADER = '{"format": "odom_laser_calib/samples", "version": 1, "meta": {}}\n'
GOOD = '{"T": 1.0, "phi_l": 1.0, "phi_r": 1.1, "sm": [0.1, 0.0, 0.01]}\n'

pytestmark = pytest.mark.skipif(INT_DIGITS_LIMIT == 0, reason='no integer digit limit set')


def _write(tmp_path, *lines: str):
    path = tmp_path / 'huge.jsonl'
    path.write_text(''.join(lines))
    return path


@pytest.mark.parametrize('record, line, field', [
    (f'{{"T": 1.0, "phi_l": 1.0, "phi_r": 1.0, "sm": [0, {HUGE}, 0]}}\n', 3, '"sm"'),
    (f'{{"T": {HUGE}, "phi_l": 1.0, "phi_r": 1.0, "sm": [0, 0, 0]}}\n', 3, '"T"'),
    (f'{{"T": 1.0, "phi_l": -{HUGE}, "phi_r": 1.0, "sm": [0, 0, 0]}}\n', 3, '"phi_l"'),
    (f'{{"start_ns": {HUGE}, "steps": [[1, 1, 0.1]], "sm": [0, 0, 0]}}\n', 3, '"start_ns"'),
    (f'{{"start_ns": 1, "steps": [[1, {HUGE}, 0.1]], "sm": [0, 0, 0]}}\n', 3, '"steps"'),
    (f'{{"steps": [[1, 1, 0.1]], "sm": [0, 0, 0],\n "sm_cov": [[{HUGE}, 0, 0], [0, 1, 0], '
     '[0, 0, 1]]}\n', 3, '"sm_cov"'),
])
def test_a_huge_integer_in_a_sample_names_file_line_and_field(tmp_path, record, line, field):
    path = _write(tmp_path, HEADER, GOOD, record, GOOD)
    with pytest.raises(SampleFormatError) as info:
        read_sample_file(path)
    message = str(info.value)
    assert message.startswith(f'{path}, line {line}: {field} ')
    assert '5000 digits' in message and 'Exceeds the limit' not in message


def test_one_digit_over_the_limit_is_refused_and_at_the_limit_is_too_large_for_a_float(
        tmp_path):
    over = _write(tmp_path, GOOD, f'{{"T": 1.0, "phi_l": 1.0, "phi_r": 1.0, "sm": '
                                  f'[{"1" * (INT_DIGITS_LIMIT + 1)}, 0, 0]}}\n')
    with pytest.raises(SampleFormatError, match=rf'line 2: "sm" .*{INT_DIGITS_LIMIT + 1} digits'):
        read_sample_file(over)
    at = _write(tmp_path, GOOD, f'{{"T": 1.0, "phi_l": 1.0, "phi_r": 1.0, "sm": '
                                f'[{"1" * INT_DIGITS_LIMIT}, 0, 0]}}\n')
    with pytest.raises(SampleFormatError, match='line 2: "sm" holds a number too large'):
        read_sample_file(at)


def test_a_huge_integer_in_an_unread_field_is_ignored_like_any_other_value(tmp_path):
    path = _write(tmp_path, HEADER, f'{{"T": 1.0, "phi_l": 1.0, "phi_r": 1.1, "sm": [0.1, 0, '
                                    f'0.01], "comment": {HUGE}}}\n', GOOD)
    sample_file = read_sample_file(path)
    assert len(sample_file.samples) == 1  # the two records are equal: one dropped
    assert [d.line for d in sample_file.duplicates] == [3]


def test_a_huge_integer_in_the_header_truth_is_no_truth_with_the_reason(tmp_path):
    truth = {n: 0.1 for n in PARAM_NAMES}
    header = json.dumps({'format': 'odom_laser_calib/samples', 'version': 1,
                         'meta': {'truth': truth}}).replace('0.1', HUGE, 1)
    sample_file = read_sample_file(_write(tmp_path, header + '\n', GOOD))
    got, problem = truth_from_meta(sample_file.meta)
    assert got is None
    assert problem.startswith(f'"meta.truth.{PARAM_NAMES[0]}" ') and '5000 digits' in problem


def test_a_huge_header_version_is_an_unknown_header(tmp_path):
    header = f'{{"format": "odom_laser_calib/samples", "version": {HUGE}, "meta": {{}}}}\n'
    with pytest.raises(SampleFormatError, match=r'line 1: unknown header .* version an '
                                                r'integer of 5000 digits \(expected'):
        read_sample_file(_write(tmp_path, header, GOOD))

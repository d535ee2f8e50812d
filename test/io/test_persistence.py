"""Sample files: the reference format, the package's own, and their errors."""
from __future__ import annotations

import json
import os

import numpy as np
import pytest
from sim_samples import draw

from odom_laser_calib.errors import SampleFormatError
from odom_laser_calib.io.atomic import OutputPathError
from odom_laser_calib.io.samples_file import read_samples, write_samples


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


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@pytest.mark.parametrize('line, message', [
    ('{"T": 1.0, "phi_l": 1.0, "sm": [0, 0, 0]}', "line 2: missing field 'phi_r'"),
    ('{"T": 1.0, "phi_l": 1, "phi_r": 1, "sm": [0, 0]}', 'line 2: "sm" must be'),
    ('{"T": 1.0, "phi_l": 1, "phi_r": 1, "sm": [0, 0, NaN]}', 'line 2: non-finite'),
    ('{"T": -1.0, "phi_l": 1, "phi_r": 1, "sm": [0, 0, 0]}', 'line 2: "T" must be > 0'),
    ('{"T": 1.0, "phi_l": 1, "phi_r": 1, "sm": [0, 0, 0', 'line 2: not valid JSON'),
    ('[1, 2, 3]', 'line 2: expected a JSON object'),
    ('{"steps": [[1, 1, 0.1]], "sm": [0, 0, 0], "sm_cov": [[1, 0, 0], [0, -1, 0], [0, 0, 1]]}',
     'line 2: laser covariance is not symmetric positive definite'),
    ('{"steps": [], "sm": [0, 0, 0]}', 'line 2: "steps" must be a non-empty list'),
])
def test_malformed_lines_are_named_by_number(tmp_path, line, message):
    path = tmp_path / 'bad.jsonl'
    path.write_text('{"T": 1.0, "phi_l": 1.0, "phi_r": 1.0, "sm": [0, 0, 0]}\n' + line + '\n')
    with pytest.raises(SampleFormatError, match=message.replace('[', r'\[')):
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

"""The odom-laser-calib command line: solve, table and JSON, exit codes and messages."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from repo import ROOT, installed_executable
from sim_samples import TRUE_PARAMS, draw

from odom_laser_calib.cli.main import EXIT_BAD_INPUT, EXIT_OK, EXIT_UNSOLVABLE, main
from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.io.samples_file import write_samples

SIGMA_TOL = 4.0


@pytest.fixture
def sample_file(tmp_path):
    d = draw(np.random.default_rng(21), 300, outlier_fraction=0.03)
    truth = {n: float(v) for n, v in zip(PARAM_NAMES, TRUE_PARAMS)}
    return write_samples(tmp_path / 'samples.jsonl', d.samples.to_list(), meta={'truth': truth})


def test_solve_json_has_the_documented_keys_and_recovers_truth(sample_file, capsys):
    assert main(['solve', str(sample_file), '--json']) == EXIT_OK
    out = json.loads(capsys.readouterr().out)
    assert set(PARAM_NAMES + ('covariance', 'samples', 'inliers', 'noise', 'observability')) \
        <= set(out)
    cov = np.array(out['covariance'])
    assert cov.shape == (6, 6) and np.allclose(cov, cov.T)
    est = np.array([out[n] for n in PARAM_NAMES])
    assert np.all(np.abs(est - TRUE_PARAMS) < SIGMA_TOL * np.sqrt(np.diag(cov)))
    assert out['samples'] == 300 and 270 <= out['inliers'] <= 300


def test_solve_options_change_the_outlier_rounds(sample_file, capsys):
    assert main(['solve', str(sample_file), '--json', '--outlier-iterations', '0']) == EXIT_OK
    assert json.loads(capsys.readouterr().out)['inliers'] == 300


def test_solve_table_shows_units_truth_and_both_estimates(sample_file, capsys):
    assert main(['solve', str(sample_file), '--both']) == EXIT_OK
    text = capsys.readouterr().out
    assert 'maximum-likelihood estimate' in text and 'closed-form estimate' in text
    row = next(line for line in text.splitlines() if line.startswith('wheel radius left'))
    assert row.endswith('mm') and '48.500' in row  # the truth column, in millimetres
    assert 'deg' in text and 'observability:' in text


def test_solve_words_the_advice_as_what_to_record_next_time(capsys):
    """A sample file is a drive that is over: the demo file's radii (1σ 0.16 %) are above
    their 0.1 % target, and the advice is for the next recording."""
    assert main(['solve', str(ROOT / 'data' / 'demo_samples.jsonl')]) == EXIT_OK
    line = next(line for line in capsys.readouterr().out.splitlines()
                if line.startswith('observability:'))
    assert line.startswith('observability: to improve wheel radius left, wheel radius right '
                           '(1σ targets: radius 0.1 %, base 0.5 %, laser 5 mm and 0.2°), in the '
                           'next recording: drive '), line


def test_degenerate_file_exits_1_with_the_driving_advice(tmp_path, capsys):
    d = draw(np.random.default_rng(1), 50, kinds=('spin',))
    path = write_samples(tmp_path / 'spin.jsonl', d.samples.to_list())
    assert main(['solve', str(path)]) == EXIT_UNSOLVABLE
    assert 'drive straight' in capsys.readouterr().err


def test_malformed_file_exits_2_naming_the_line(tmp_path, capsys):
    path = tmp_path / 'bad.jsonl'
    path.write_text('{"T": 1, "phi_l": 1, "phi_r": 2, "sm": [0, 0, 0]}\n{"T": 1}\n')
    assert main(['solve', str(path)]) == EXIT_BAD_INPUT
    assert 'line 2' in capsys.readouterr().err


def test_bad_option_value_is_rejected(sample_file):
    with pytest.raises(SystemExit):
        main(['solve', str(sample_file), '--outlier-fraction', '0.7'])


def test_console_script_runs_the_shipped_demo_file():
    """The console script sits where `ros2 run` finds it: <prefix>/lib/odom_laser_calib/."""
    exe = installed_executable('odom-laser-calib')
    if exe is None:
        pytest.skip(f'package installed neither into {sys.prefix} (scripts/test installs it) '
                    'nor on AMENT_PREFIX_PATH (colcon build)')
    proc = subprocess.run([str(exe), 'solve', str(ROOT / 'data' / 'demo_samples.jsonl'),
                           '--json'], capture_output=True, text=True, timeout=120, check=True)
    out = json.loads(proc.stdout)
    est = np.array([out[n] for n in PARAM_NAMES])
    assert np.all(np.abs(est - TRUE_PARAMS) < SIGMA_TOL * np.array(
        [out['std'][n] for n in PARAM_NAMES]))


HEADER = '{"format": "odom_laser_calib/samples", "version": 1, "meta": {}}\n'
GOOD = '{"T": 1.0, "phi_l": 1.0, "phi_r": 1.0, "sm": [0, 0, 0]}\n'


@pytest.mark.parametrize('content, message', [
    (b'\x89PNG\r\n\x1a\n\0\0\0\rIHDR', 'line 1, column 1 (byte 0): a binary file'),
    (GOOD.encode() + b'{"T": 1.0, "note": "Caf\xe9"}\n', 'line 2, column 24 (byte 79): not UTF-8'),
    (GOOD.encode() + b'{"start_ns": 99999999999999999999, "steps": [[1, 1, 0.1]], '
                     b'"sm": [0, 0, 0]}\n', 'line 2: "start_ns" must be an integer in the int64'),
    (GOOD.encode() + b'{"sm": ' + b'[' * 100_000 + b']' * 100_000 + b'}\n',
     'line 2: not valid JSON: nested too deeply'),
    (b'', 'no motion samples in the file (no JSON object)'),
    (HEADER.encode(), 'no motion samples in the file (only a header)'),
    (GOOD.encode() + b'{"T": 1.0, "phi_l": true, "phi_r": 1.0, "sm": [0, 0, 0]}\n',
     'line 2: "phi_l" must be a number, got a boolean (true)'),
])
@pytest.mark.parametrize('verb', ['solve', 'report'])
def test_unusable_input_exits_2_naming_file_and_position(tmp_path, capsys, content, message,
                                                         verb):
    path = tmp_path / 'bad.jsonl'
    path.write_bytes(content)
    assert main([verb, str(path)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert f'odom-laser-calib: {path}, ' in err or f'odom-laser-calib: {path}: ' in err
    assert message in err


#: An integer longer than Python converts (4300 digits by default).
HUGE_INTEGER = '9' * 5000


@pytest.mark.parametrize('verb', ['solve', 'report'])
def test_a_huge_integer_exits_2_naming_file_line_and_field(tmp_path, capsys, verb):
    path = tmp_path / 'huge.jsonl'
    path.write_text(HEADER + GOOD + f'{{"start_ns": {HUGE_INTEGER}, "steps": [[1, 1, 0.1]], '
                    '"sm": [0, 0, 0]}\n' + GOOD)
    assert main([verb, str(path), '--nominal-wheel-radius', '0.05',
                 '--nominal-wheel-base', '0.3']) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.startswith(f'odom-laser-calib: {path}, line 3: "start_ns" must be an integer')
    assert '5000 digits' in err and 'Exceeds the limit' not in err
    assert not (tmp_path / 'calibration.png').exists()


@pytest.mark.parametrize('truth, reason', [
    (None, 'meta.truth is null'),
    ({'wheel_base': 'abc'}, 'meta.truth lacks'),
    (dict(zip(PARAM_NAMES, ['x'] * 6)), '"meta.truth.wheel_radius_left" must be a number'),
])
def test_unusable_truth_is_no_truth_and_said_on_stderr(tmp_path, capsys, truth, reason):
    d = draw(np.random.default_rng(21), 100)
    path = write_samples(tmp_path / 's.jsonl', d.samples.to_list(), meta={'truth': truth})
    assert main(['solve', str(path)]) == EXIT_OK
    captured = capsys.readouterr()
    assert reason in captured.err and 'treated as no ground truth' in captured.err
    assert 'err/σ' not in captured.out and 'wheel radius left' in captured.out
    assert main(['report', str(path), '--nominal-wheel-radius', '0.05',
                 '--nominal-wheel-base', '0.3', '-o', str(tmp_path / 'r.png')]) == EXIT_OK
    assert 'treated as no ground truth' in capsys.readouterr().err


#: Copies of each line in the duplication test.
DUPLICATION = 10


def test_duplicated_lines_are_dropped_and_sigma_does_not_shrink(sample_file, tmp_path, capsys):
    """Each line ten times (a bag replayed): the same estimate and σ as the file once."""
    assert main(['solve', str(sample_file), '--json']) == EXIT_OK
    once = json.loads(capsys.readouterr().out)
    lines = sample_file.read_text().splitlines()
    repeated = tmp_path / 'repeated.jsonl'
    repeated.write_text('\n'.join(lines[:1] + [x for x in lines[1:] for _ in range(DUPLICATION)]))
    assert main(['solve', str(repeated), '--json']) == EXIT_OK
    captured = capsys.readouterr()
    assert json.loads(captured.out) == once
    dropped = (len(lines) - 1) * (DUPLICATION - 1)
    assert f'{repeated}: dropped {dropped} duplicate samples' in captured.err
    assert 'lines 3–11, 13–21, 23–31, 33–41, … (296 more ranges) repeat lines 2, 12, 22, 32, …' \
        in captured.err
    est = np.array([once[n] for n in PARAM_NAMES])
    std = np.array([once['std'][n] for n in PARAM_NAMES])
    assert np.all(np.abs(est - TRUE_PARAMS) < SIGMA_TOL * std)


def test_solve_reads_a_concatenated_json_object_stream(tmp_path, capsys):
    """The reference implementation's published `.tuple` files: `…] }{ "T": …`."""
    d = draw(np.random.default_rng(5), 400, max_sub_steps=1)
    records = []
    for s in d.samples.to_list():
        (left, right, dt), = s.wheel_steps
        records.append(json.dumps({'T': dt, 'phi_l': left / dt, 'phi_r': right / dt,
                                   'sm': s.laser_motion.tolist()}))
    path = tmp_path / 'lstraight.tuple'
    path.write_text('\n'.join(records[:150]) + ''.join(records[150:]) + '\n')
    assert main(['solve', str(path), '--json']) == EXIT_OK
    out = json.loads(capsys.readouterr().out)
    assert out['samples'] == 400
    est = np.array([out[n] for n in PARAM_NAMES])
    std = np.array([out['std'][n] for n in PARAM_NAMES])
    assert np.all(np.abs(est - TRUE_PARAMS) < SIGMA_TOL * std)


def test_solve_refuses_an_implausible_result_unless_forced(capsys):
    """The shipped demo file against a nominal radius of twice the truth (a diameter)."""
    demo = str(ROOT / 'data' / 'demo_samples.jsonl')
    assert main(['solve', demo, '--nominal-wheel-radius', '0.1']) == EXIT_UNSOLVABLE
    err = capsys.readouterr().err
    assert 'implausible' in err and 'not the diameter' in err and '--force' in err
    assert main(['solve', demo, '--nominal-wheel-radius', '0.1', '--force', '--json']) == EXIT_OK
    captured = capsys.readouterr()
    assert 'printed anyway' in captured.err
    assert json.loads(captured.out)['wheel_radius_left'] == pytest.approx(0.0486, abs=1e-3)
    assert main(['solve', demo]) == EXIT_OK  # the file's own meta.nominal: plausible

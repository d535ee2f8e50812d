"""The odom-laser-calib command line: solve, table and JSON, exit codes and messages."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from repo import ROOT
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
    exe = Path(sys.prefix) / 'lib' / 'odom_laser_calib' / 'odom-laser-calib'
    if not exe.exists():
        pytest.skip(f'package not installed into {sys.prefix} (scripts/test installs it)')
    proc = subprocess.run([str(exe), 'solve', str(ROOT / 'data' / 'demo_samples.jsonl'),
                           '--json'], capture_output=True, text=True, timeout=120, check=True)
    out = json.loads(proc.stdout)
    est = np.array([out[n] for n in PARAM_NAMES])
    assert np.all(np.abs(est - TRUE_PARAMS) < SIGMA_TOL * np.array(
        [out['std'][n] for n in PARAM_NAMES]))

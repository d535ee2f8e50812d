"""``odom-laser-calib monitor BAG --reference calibration.yaml``: a simulated drive against a
reference that is the truth (no drift: exit 0) and one whose laser yaw is 2° off (exit 3, the
alarm names laser yaw and the drift); unusable references and params (exit 2); the picture;
``--every``."""
from __future__ import annotations

import contextlib
import io
import math
import re

import cv2
import numpy as np
import pytest

from odom_laser_calib.cli.main import EXIT_BAD_INPUT, EXIT_OK, main
from odom_laser_calib.cli.monitor import (
    AFTER_ALARM_MARK,
    EXIT_DRIFT,
    NOT_OBSERVABLE,
    RAISED_MARK,
    drift_table,
)
from odom_laser_calib.core.drift import DriftState, ParameterDrift
from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.io.calibration_file import calibration_yaml, parameter_document
from odom_laser_calib.io.picture import DRIFT_IMAGE_SIZE
from odom_laser_calib.io.picture.drift import (
    BAND_COLOR,
    DESIGN_COLOR,
    DETECTED_COLOR,
    DRIFT_PANELS,
    SINCE_COLOR,
)
from odom_laser_calib.io.png_text import png_text
from odom_laser_calib.sim import SimConfig, iter_events
from odom_laser_calib.sim.bag import write_sim_bag

#: The simulated drive [s]: 3.5 min, ten 20 s blocks.
DRIVE_S = 210.0
SEED = 1
#: monitor.block [s] and monitor.min_block_samples of the params file.
BLOCK_S, MIN_BLOCK_SAMPLES = 20.0, 5
#: At least this many blocks close in the drive (its first seconds give no sample).
MIN_BLOCKS = 8
#: The wrong reference's laser yaw is the truth plus this [deg]: the drift is minus it.
YAW_OFFSET_DEG = 2.0
#: The reported yaw drift is within this of -YAW_OFFSET_DEG [deg] (about 2 σ at detection).
YAW_DRIFT_TOL_DEG = 0.35
#: σ of the reference's parameters [m, m, m, m, m, rad]: small beside the design sizes.
REFERENCE_STD = (1e-5, 1e-5, 3e-5, 1e-3, 1e-3, 5e-4)
#: Without a change, every drift shown lies within this many of its σ of zero (the truth).
DRIFT_SIGMA_TOL = 4.0
#: The test of each parameter is tuned to these changes in the table's units (%, %, %, cm,
#: cm, deg): an observable parameter's σ is below them (MonitorConfig defaults).
DESIGN_DISPLAY = (0.25, 0.25, 0.5, 1.0, 1.0, 0.25)
#: Fewest pixels of exactly an element's colour for it to count as drawn.
MIN_COLOUR_PIXELS = 40
#: The simulated robot's noise level (σ_x, σ_y [m], σ_θ [rad]) as its calibration found it.
SIM_NOISE_STD = (1.2e-3, 1.15e-3, 3.2e-4)
#: Another robot's reference: the wheel radii this many times the truth.
OTHER_ROBOT_RADIUS_FACTOR = 2.0
#: A table cell: drift ± σ in display units, with an optional alarm mark.
CELL = re.compile(r'^([+-]\d+\.\d+)(?: %| cm|°) ± (\d+\.\d+)(?: %| cm|°)(?: ([!*]))?$')


def _reference_yaml(path, values, nominal, noise=None):
    params = [values[n] for n in PARAM_NAMES]
    doc = parameter_document(params, np.diag(np.square(REFERENCE_STD)),
                             nominal_wheel_radius_m=nominal['wheel_radius'],
                             nominal_wheel_base_m=nominal['wheel_base'], base_frame='base_link',
                             laser_frame='laser', upside_down=False, samples_used=500,
                             samples_rejected=0)
    doc = {'save_id': '20261201T100000Z-abc123', **doc}
    if noise is not None:
        doc['noise'] = dict(zip(('std_x', 'std_y', 'std_theta'), noise), estimated=True)
    path.write_text(calibration_yaml(doc), encoding='utf-8')
    return path


@pytest.fixture(scope='module')
def drive(tmp_path_factory):
    """The bag, the params file and two references: the truth, and the truth with the laser
    yaw YAW_OFFSET_DEG off."""
    root = tmp_path_factory.mktemp('monitor')
    config = SimConfig(seed=SEED)
    bag = write_sim_bag(root / 'drive', iter_events(DRIVE_S, config), config=config).path
    params = root / 'monitor.yaml'
    params.write_text('odom_laser_calib_monitor:\n  ros__parameters:\n    monitor:\n'
                      f'      block: {BLOCK_S}\n      min_block_samples: {MIN_BLOCK_SAMPLES}\n')
    truth = config.truth()
    wrong = dict(truth, laser_yaw=truth['laser_yaw'] + math.radians(YAW_OFFSET_DEG))
    other = dict(truth, **{k: OTHER_ROBOT_RADIUS_FACTOR * truth[k]
                           for k in ('wheel_radius_left', 'wheel_radius_right')})
    return {'root': root, 'bag': bag, 'params': params,
            'truth': _reference_yaml(root / 'truth.yaml', truth, config.nominal()),
            'truth_noise': _reference_yaml(root / 'truth_noise.yaml', truth, config.nominal(),
                                           SIM_NOISE_STD),
            'other_robot': _reference_yaml(root / 'other_robot.yaml', other, config.nominal(),
                                           SIM_NOISE_STD),
            'wrong_yaw': _reference_yaml(root / 'wrong_yaw.yaml', wrong, config.nominal())}


def _run(argv):
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def _monitor(drive, reference, *extra):
    return _run(['monitor', str(drive['bag']), '--reference', str(drive[reference]),
                 '--params', str(drive['params']), '--no-progress', *extra])


@pytest.fixture(scope='module')
def runs(drive):
    """Both references, with pictures."""
    out = {}
    for name in ('truth', 'wrong_yaw'):
        picture = drive['root'] / f'{name}.png'
        out[name] = (*_monitor(drive, name, '--picture', str(picture)), picture)
    return out


def _table(text):
    """The header and the rows of the drift table, split into cells."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith('t [min]'))
    header = [c for c in re.split(r'\s{2,}', lines[start].strip())]
    rows = []
    for line in lines[start + 1:]:
        if not line.strip() or not line.lstrip()[0].isdigit():
            break
        rows.append(re.split(r'\s{2,}', line.strip()))
    return header, rows


def _alarm_lines(text):
    lines = text.splitlines()
    start = lines.index('alarms:')
    return [line.strip() for line in lines[start + 1:] if line.startswith('  ')]


def test_no_drift_exits_0_with_a_row_per_block_within_sigma_of_the_truth(runs):
    code, out, err, _ = runs['truth']
    assert code == EXIT_OK, err
    assert 'alarms: none' in out
    assert re.search(r'^status: OK \(monitoring\): no change since the calibration of '
                     r'2026-12-01 10:00 UTC', out, re.M)
    assert 'reference: ' in out and '(made 2026-12-01 10:00 UTC)' in out
    assert 'false alarms per hour of driving (threshold' in out
    header, rows = _table(out)
    assert header[1:] == ['left wheel radius', 'right wheel radius', 'wheel base', 'laser x',
                          'laser y', 'laser yaw']
    blocks = int(re.search(r'\((\d+) blocks, \d+ samples\)', out).group(1))
    assert len(rows) == blocks >= MIN_BLOCKS
    times = [float(r[0]) for r in rows]
    assert times == sorted(times) and times[-1] <= DRIVE_S / 60.0
    for row in rows:
        for cell, design in zip(row[1:], DESIGN_DISPLAY):
            if cell == NOT_OBSERVABLE:
                continue
            m = CELL.match(cell)
            assert m and m.group(3) is None, cell
            change, std = float(m.group(1)), float(m.group(2))
            assert 0.0 < std <= design, cell
            assert abs(change) <= DRIFT_SIGMA_TOL * std + 0.01, cell  # 0.01: the rounding
    last = [CELL.match(c) for c in rows[-1][1:]]
    assert all(last), rows[-1]  # 3.5 min of this driving determines all six


def test_wrong_reference_exits_3_and_names_laser_yaw_with_the_drift(runs):
    code, out, err, _ = runs['wrong_yaw']
    assert code == EXIT_DRIFT, err
    alarms = _alarm_lines(out)
    assert len(alarms) == 1 and alarms[0].startswith('laser yaw (down): '), alarms
    m = re.search(r': ([+-]\d+\.\d+)° ± (\d+\.\d+)° \(z ([+-]\d+\.\d+)\), the change began at '
                  r'(\d+\.\d+) min, detected at (\d+\.\d+) min', alarms[0])
    assert m, alarms[0]
    change, std, z = float(m.group(1)), float(m.group(2)), float(m.group(3))
    assert abs(change + YAW_OFFSET_DEG) <= YAW_DRIFT_TOL_DEG and 0.0 < std < 0.25
    assert z < 0.0 and float(m.group(4)) <= float(m.group(5)) <= DRIVE_S / 60.0
    status = next(line for line in out.splitlines() if line.startswith('status: '))
    assert status.startswith('status: ERROR (drift): laser yaw -'), status
    yaw = float(re.search(r'laser yaw ([+-]\d+\.\d+)°', status).group(1))
    assert abs(yaw + YAW_OFFSET_DEG) <= YAW_DRIFT_TOL_DEG
    _, rows = _table(out)
    marks = [CELL.match(r[6]).group(3) if CELL.match(r[6]) else None for r in rows]
    raised = [i for i, mark in enumerate(marks) if mark == RAISED_MARK]
    assert len(raised) == 1 and all(m == AFTER_ALARM_MARK for m in marks[raised[0] + 1:])
    assert not any(c.endswith((RAISED_MARK, AFTER_ALARM_MARK)) for r in rows for c in r[1:6])
    assert (any(NOT_OBSERVABLE in r for r in rows)
            == ('-- not observable in this driving' in out))


def test_another_robot_s_reference_is_not_fitting_with_no_alarm(drive):
    """Radii ×2: most samples do not fit at all; their residuals must not teach the noise
    level that they are normal and then pass as a wheel or laser drift. The truth with the
    same noise level stays OK."""
    code, out, err = _monitor(drive, 'other_robot')
    assert code == EXIT_DRIFT, err
    status = next(line for line in out.splitlines() if line.startswith('status: '))
    assert status.startswith('status: ERROR (not_fitting): '), status
    assert 'alarms: none' in out, out
    code, out, err = _monitor(drive, 'truth_noise')
    assert code == EXIT_OK, out + err
    assert 'status: OK (monitoring)' in out and 'alarms: none' in out


def test_every_thins_the_table_but_keeps_the_alarm_and_the_last_row(drive, runs):
    _, full_out, _, _ = runs['wrong_yaw']
    _, full = _table(full_out)
    code, out, err = _monitor(drive, 'wrong_yaw', '--every', '4')
    assert code == EXIT_DRIFT, err
    _, rows = _table(out)
    raised = next(i for i, r in enumerate(full) if r[6].endswith(RAISED_MARK))
    expected = sorted({i for i in range(len(full)) if (i + 1) % 4 == 0}
                      | {raised, len(full) - 1})
    assert rows == [full[i] for i in expected] and len(rows) < len(full)
    assert f'{len(rows)} of {len(full)} blocks shown (--every 4' in out


def test_picture_has_a_panel_per_parameter_with_band_design_and_alarm_marks(runs):
    for name, alarmed in (('truth', ()), ('wrong_yaw', ('laser_yaw',))):
        code, out, _, path = runs[name]
        assert f'wrote {path}' in out
        data = path.read_bytes()
        assert png_text(data)['odom_laser_calib.reference'].startswith(str(path.parent))
        img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
        assert (img.shape[1], img.shape[0]) == DRIFT_IMAGE_SIZE
        for param, (x0, y0, x1, y1) in zip(PARAM_NAMES, DRIFT_PANELS):
            panel = img[y0:y1 + 1, x0:x1 + 1]

            def count(bgr):
                return int(np.all(panel == np.array(bgr, np.uint8), axis=-1).sum())

            assert count(BAND_COLOR) >= MIN_COLOUR_PIXELS, (name, param)
            assert count(DESIGN_COLOR) >= MIN_COLOUR_PIXELS, (name, param)
            for colour in (SINCE_COLOR, DETECTED_COLOR):
                assert (count(colour) >= MIN_COLOUR_PIXELS) == (param in alarmed), (name, param)


def _state(stamp_ns, *, base_observable):
    """A DriftState with every drift at +0.2 design sizes, σ 0.4 design sizes, and the wheel
    base observable or not (σ 3 design sizes)."""
    reference = (0.05, 0.05, 0.3, 0.1, 0.0, 0.0)
    design = (1.25e-4, 1.25e-4, 1.5e-3, 0.01, 0.01, 0.004363)
    params = tuple(ParameterDrift(
        name=n, reference=r, change=0.2 * d, std=(0.4 if base_observable or n != 'wheel_base'
                                                  else 3.0) * d,
        z=0.5, observable=base_observable or n != 'wheel_base', design_size=d,
        cusum_fraction=(0.0, 0.0), alarm=None) for n, r, d in zip(PARAM_NAMES, reference, design))
    return DriftState(stamp_ns=stamp_ns, blocks=1, samples=10, outliers=0,
                      window_outlier_fraction=0.0, window_s=20.0, parameters=params,
                      change=np.zeros(6), covariance=np.eye(6), threshold=12.0,
                      noise_std=(1e-3, 1e-3, 1e-3))


def test_a_parameter_not_observable_shows_dashes_and_the_footnote():
    start = 1_000_000_000
    states = [_state(start + 60_000_000_000, base_observable=False),
              _state(start + 120_000_000_000, base_observable=True)]
    lines = drift_table(states, start_ns=start)
    rows = [re.split(r'\s{2,}', line.strip()) for line in lines[1:3]]
    assert [r[0] for r in rows] == ['1.0', '2.0']
    assert rows[0][3] == NOT_OBSERVABLE and rows[1][3] == '+0.10 % ± 0.20 %'
    assert rows[0][1] == '+0.05 % ± 0.10 %' and rows[0][6] == '+0.05° ± 0.10°'
    assert rows[0][4] == '+0.20 cm ± 0.40 cm'
    assert lines[3].startswith(f'{NOT_OBSERVABLE} not observable in this driving')
    only_seen = drift_table(states[1:], start_ns=start)
    assert not any('not observable' in line for line in only_seen)


def test_missing_reference_is_one_line_naming_the_file_and_what_to_give(drive):
    missing = drive['root'] / 'nowhere' / 'calibration.yaml'
    code, out, err = _run(['monitor', str(drive['bag']), '--reference', str(missing)])
    assert code == EXIT_BAD_INPUT and out == ''
    lines = err.strip().splitlines()
    assert len(lines) == 1 and str(missing) in lines[0], err
    assert 'No such file or directory' in lines[0] and "'odom-laser-calib bag' wrote" in lines[0]
    assert 'choose a directory' not in lines[0]  # the advice for writing, not for reading
    code, _, err = _run(['monitor', str(drive['bag'])])
    assert code == EXIT_BAD_INPUT and '--reference calibration.yaml' in err


def test_reference_that_is_not_yaml_is_one_line_with_the_line_and_what_to_give(drive):
    bad = drive['root'] / 'bad.yaml'
    bad.write_text('wheel_radius_left: [0.05, 0.06\nwheel_base: 0.3\n')
    code, out, err = _run(['monitor', str(drive['bag']), '--reference', str(bad)])
    assert code == EXIT_BAD_INPUT and out == ''
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert str(bad) in lines[0] and 'not valid YAML' in lines[0] and 'line 2' in lines[0]
    assert "'odom-laser-calib bag' wrote" in lines[0]


def test_unknown_monitor_parameter_and_missing_bag_exit_2(drive):
    params = drive['root'] / 'typo.yaml'
    params.write_text('odom_laser_calib_monitor:\n  ros__parameters:\n    monitor.blok: 20.0\n')
    code, _, err = _run(['monitor', str(drive['bag']), '--reference', str(drive['truth']),
                         '--params', str(params)])
    assert code == EXIT_BAD_INPUT and 'monitor.blok' in err and 'monitor.block' in err
    code, _, err = _run(['monitor', str(drive['root'] / 'no_bag'), '--reference',
                         str(drive['truth'])])
    assert code == EXIT_BAD_INPUT and 'no_bag' in err and 'does not exist' in err


def test_reference_that_is_binary_is_one_line_not_a_traceback(drive):
    binary = drive['root'] / 'binary.yaml'
    binary.write_bytes(b'\x89PNG\r\n\x1a\n\xff\xfe\x00')
    code, out, err = _run(['monitor', str(drive['bag']), '--reference', str(binary)])
    assert code == EXIT_BAD_INPUT and out == ''
    lines = err.strip().splitlines()
    assert len(lines) == 1 and str(binary) in lines[0] and 'not a text file' in lines[0], err

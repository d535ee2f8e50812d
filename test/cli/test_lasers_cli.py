"""Several lasers through the command line, on one simulated bag with a front and a rear
laser: ``bag`` with ``--scan-topic`` twice writes the ``lasers:`` mapping (every laser's
pose, σ, δ, transform, topic), the relative pose and the joint covariance; ``solve`` and
``--folds`` read the saved samples file; ``monitor`` watches each laser against that file,
and a reference whose rear laser was knocked names that laser only (exit 3)."""
from __future__ import annotations

import contextlib
import io
import math

import numpy as np
import pytest
import yaml

from odom_laser_calib.cli.main import EXIT_OK, main
from odom_laser_calib.cli.monitor import EXIT_DRIFT
from odom_laser_calib.sim import SimConfig, iter_events
from odom_laser_calib.sim.bag import write_sim_bag
from odom_laser_calib.sim.config import with_lasers

DRIVE_S = 150.0
TOPICS = ('--scan-topic', '/scan', '--scan-topic', '/scan_rear')
#: Every laser pose within this many σ of the truth.
MAX_Z = 3.0
#: The knocked reference's rear laser yaw [rad] (about 0.6°, many σ).
KNOCK_RAD = 0.01
#: monitor.block [s] and monitor.min_block_samples: five blocks in the drive.
PARAMS = '/**:\n  ros__parameters:\n    initial.laser_poses: [-0.2, 0.0, 3.1]\n'
MONITOR_PARAMS = '/**:\n  ros__parameters:\n    monitor.block: 25.0\n    monitor.min_block_samples: 5\n'


def _run(*argv: str) -> tuple[int, str]:
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
        code = main(list(argv))
    return code, out.getvalue()


@pytest.fixture(scope='module')
def saved(tmp_path_factory):
    tmp = tmp_path_factory.mktemp('lasers')
    config = with_lasers(SimConfig(seed=2), 2)
    bag = write_sim_bag(tmp / 'bag', iter_events(DRIVE_S, config), config=config).path
    params = tmp / 'params.yaml'
    params.write_text(PARAMS)
    (tmp / 'monitor.yaml').write_text(MONITOR_PARAMS)
    code, text = _run('bag', str(bag), *TOPICS, '--params-file', str(params), '--output',
                      str(tmp / 'out'), '--no-progress')
    assert code == EXIT_OK, text
    return bag, tmp / 'monitor.yaml', tmp / 'out', config, text


def test_bag_writes_every_laser(saved) -> None:
    _, _, out, config, text = saved
    doc = yaml.safe_load((out / 'calibration.yaml').read_text())
    assert list(doc['lasers']) == ['laser', 'laser_rear']
    for frame, truth in config.laser_truths().items():
        entry = doc['lasers'][frame]
        assert entry['topic'] == truth['topic']
        for name in ('laser_x', 'laser_y', 'laser_yaw'):
            err = math.remainder(entry[name] - truth[name], 2 * math.pi)
            assert abs(err) < MAX_Z * entry['std'][name], (frame, name, err)
        assert entry['static_transform']['child'] == frame
        assert entry['time_offset']['determined']
    assert doc['laser_x'] == doc['lasers']['laser']['laser_x']  # top level: the first laser
    assert 'laser_rear_in_laser' in doc['relative_poses']
    assert len(doc['joint_covariance']['names']) == 9
    assert 'laser_rear (/scan_rear): x' in text and 'best single laser' in text


def test_solve_and_folds_read_the_lasers_of_the_samples_file(saved) -> None:
    _, _, out, _, _ = saved
    doc = yaml.safe_load((out / 'calibration.yaml').read_text())
    code, text = _run('solve', str(out / 'samples.jsonl'), '--json', '--folds', '3')
    assert code == EXIT_OK
    import json
    result = json.loads(text)
    joint = result['joint']
    assert joint['used'] == ['laser', 'laser_rear']
    names = joint['names']
    std = np.sqrt(np.diag(doc['joint_covariance']['matrix']))
    for i, name in enumerate(names):
        frame, _, key = name.rpartition('.')
        saved_value = doc['lasers'][frame][key] if frame else doc[name]
        assert abs(joint['params'][i] - saved_value) < 1e-3 * std[i], name
    assert len(result['folds']['folds']) == 3


def test_monitor_watches_each_laser_and_names_the_knocked_one(saved, tmp_path) -> None:
    bag, params, out, _, _ = saved
    code, text = _run('monitor', str(bag), '--reference', str(out / 'calibration.yaml'),
                      *TOPICS, '--params-file', str(params), '--no-progress')
    assert code == EXIT_OK, text
    assert text.count('status: OK') == 2
    doc = yaml.safe_load((out / 'calibration.yaml').read_text())
    doc['lasers']['laser_rear']['laser_yaw'] += KNOCK_RAD
    knocked = tmp_path / 'knocked.yaml'
    knocked.write_text(yaml.safe_dump(doc, sort_keys=False))
    code, text = _run('monitor', str(bag), '--reference', str(knocked), *TOPICS,
                      '--params-file', str(params), '--no-progress')
    assert code == EXIT_DRIFT, text
    front, rear = text.split('== laser laser_rear')
    assert 'status: OK' in front
    assert '(drift): laser yaw' in rear


def test_the_order_of_the_lasers_lines_changes_nothing(saved, tmp_path) -> None:
    """The rear laser's lines first: the same joint estimate, the same first laser."""
    import json
    _, _, out, _, _ = saved
    header, *lines = (out / 'samples.jsonl').read_text().splitlines()
    rear = [line for line in lines if json.loads(line).get('laser') == 'laser_rear']
    front = [line for line in lines if line not in rear]
    moved = tmp_path / 'samples.jsonl'
    moved.write_text('\n'.join([header, *rear, *front]) + '\n')
    results = [json.loads(_run('solve', str(path), '--json')[1])['joint']
               for path in (out / 'samples.jsonl', moved)]
    assert results[0]['names'] == results[1]['names']
    np.testing.assert_allclose(results[1]['params'], results[0]['params'], rtol=1e-12)


def test_report_pictures_the_first_lasers_samples_with_the_joint_result(saved, tmp_path) -> None:
    from odom_laser_calib.cli.report import pictured
    from odom_laser_calib.io.samples_file import read_samples, settings_from_meta

    _, _, out, _, _ = saved
    samples, meta = read_samples(out / 'samples.jsonl')
    estimator, time_offset, _ = settings_from_meta(meta)
    shown, result = pictured(samples, meta, estimator, time_offset, nominal_wheel_radius_m=0.05,
                             nominal_wheel_base_m=0.3)
    assert result.joint is not None and result.joint.used == ('laser', 'laser_rear')
    assert len(shown) == result.n_samples == int(np.sum(samples.laser == 'laser'))
    code, _ = _run('report', str(out / 'samples.jsonl'), '--output', str(tmp_path / 'r.png'))
    assert code == EXIT_OK and (tmp_path / 'r.png').stat().st_size > 0

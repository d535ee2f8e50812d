"""The files of ~/save and bag as one set: layout, adoption of old files, leftovers, paths in
the way, failures that lose nothing, and kill -9 at random instants during saves."""
from __future__ import annotations

import dataclasses
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from sim_samples import draw

from odom_laser_calib.config import EstimatorConfig, OutputConfig
from odom_laser_calib.core.estimator import calibrate
from odom_laser_calib.io import outputs
from odom_laser_calib.io.atomic import OutputPathError
from odom_laser_calib.io.outputs import (
    CALIBRATION_FILE,
    OUTPUT_FILES,
    PICTURE_FILE,
    SAMPLES_FILE,
    check_output_directory,
    save_outputs,
)
from odom_laser_calib.io.picture import IMAGE_SIZE
from odom_laser_calib.io.samples_file import read_samples
from odom_laser_calib.pipeline.calibrator import CalibrationContext

STATE = OutputConfig().state_directory
#: Kill trials, and the largest kill delay in units of one save's duration.
KILL_TRIALS = 30
KILL_DELAY_SAVES = 2.5
#: Variants of the file set the saver cycles through (their sample counts differ).
KILL_VARIANTS = 3
#: Of the kill trials, at least this many must have found a new set and at least this many
#: the set of before (else the kills did not land during saves and the test proves nothing).
MIN_TRIALS_EACH_WAY = 3
KILL_TIMEOUT_S = 60.0


@dataclasses.dataclass
class Run:
    result: object
    items: list
    context: CalibrationContext


def _run(n: int, seed: int = 0) -> Run:
    samples = draw(np.random.default_rng(seed), n).samples
    config = dataclasses.replace(EstimatorConfig(), outlier_iterations=0)
    return Run(calibrate(samples, config), samples.to_list(),
               CalibrationContext(0.05, 0.30, 'base_link', 'laser', 0, 'test'))


@pytest.fixture(scope='module')
def runs():
    return _run(40), _run(45, seed=1)


def _save(directory, run: Run):
    return save_outputs(directory, run.result, run.items, run.context)


def _listing(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob('*'))


def _check_set(out: Path, n: int) -> None:
    """The three files at the documented paths, all of one save of ``n`` samples."""
    doc = yaml.safe_load((out / CALIBRATION_FILE).read_text())
    samples, _ = read_samples(out / SAMPLES_FILE)
    assert doc['samples_used'] == len(samples) == n
    assert cv2.imread(str(out / PICTURE_FILE)).shape == (*IMAGE_SIZE[::-1], 3)
    generations = {os.path.realpath(out / name).rsplit('/', 2)[-2] for name in OUTPUT_FILES}
    assert len(generations) == 1


def test_save_writes_the_set_at_the_documented_paths(tmp_path, runs):
    out = tmp_path / 'out'
    paths = _save(out, runs[0])
    assert paths == {'calibration': out / CALIBRATION_FILE, 'samples': out / SAMPLES_FILE,
                     'picture': out / PICTURE_FILE}
    _check_set(out, 40)
    for name in OUTPUT_FILES:
        assert (out / name).is_symlink()
        assert os.readlink(out / name) == f'{STATE}/current/{name}'  # relative: movable
    mode = (out / CALIBRATION_FILE).stat().st_mode & 0o777
    assert mode == 0o666 & ~_umask()


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_a_second_save_replaces_the_set_and_keeps_user_files(tmp_path, runs):
    out = tmp_path / 'out'
    out.mkdir()
    (out / 'notes.txt').write_text('mine')
    (out / 'old_runs').mkdir()
    (out / 'old_runs' / 'calibration.yaml').write_text('mine too')
    _save(out, runs[0])
    _save(out, runs[1])
    _check_set(out, 45)
    assert (out / 'notes.txt').read_text() == 'mine'
    assert (out / 'old_runs' / 'calibration.yaml').read_text() == 'mine too'
    generations = [p for p in (out / STATE).iterdir() if p.name.startswith('gen-')]
    assert len(generations) == 1  # the old one removed after the switch


def test_plain_files_of_an_older_version_are_adopted_then_replaced(tmp_path, runs):
    out = tmp_path / 'out'
    out.mkdir()
    for name in OUTPUT_FILES:
        (out / name).write_text(f'old {name}')
    _save(out, runs[0])
    _check_set(out, 40)
    assert not [p for p in out.iterdir() if p.name.endswith('.tmp')]


def test_leftovers_of_an_interrupted_save_are_removed_and_nothing_else(tmp_path, runs):
    out = tmp_path / 'out'
    _save(out, runs[0])
    state = out / STATE
    (state / 'gen-000099-leftover').mkdir()
    (state / 'gen-000099-leftover' / SAMPLES_FILE).write_text('half a save')
    os.symlink('gen-000099-leftover', state / '.current.123.456.tmp')
    (out / f'.{CALIBRATION_FILE}.abc123.tmp').write_text('old-style temporary')
    (out / f'.{CALIBRATION_FILE}.keep').write_text('a user file')
    _save(out, runs[1])
    _check_set(out, 45)
    assert sorted(p.name for p in state.iterdir() if not p.name.startswith('gen-')) == \
        ['current', 'lock']
    assert not (state / 'gen-000099-leftover').exists()
    assert not (out / f'.{CALIBRATION_FILE}.abc123.tmp').exists()
    assert (out / f'.{CALIBRATION_FILE}.keep').read_text() == 'a user file'


@pytest.mark.parametrize('name', OUTPUT_FILES)
def test_a_directory_in_the_way_is_refused_before_writing_anything(tmp_path, runs, name):
    out = tmp_path / 'out'
    (out / name).mkdir(parents=True)
    (out / name / 'inside').write_text('x')
    before = _listing(tmp_path)
    with pytest.raises(OutputPathError, match=f'{out / name}: a directory is in the way'):
        _save(out, runs[0])
    assert _listing(tmp_path) == before


@pytest.mark.parametrize('directory, message', [
    ('', 'the output path is empty'),
    ('   ', 'the output path is empty'),
    ('~nosuchuser_olc/x', "cannot expand '~nosuchuser_olc/x': there is no user 'nosuchuser_olc'"),
])
def test_unusable_directory_strings_are_refused(tmp_path, runs, monkeypatch, directory, message):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(OutputPathError, match=message):
        _save(directory, runs[0])
    with pytest.raises(OutputPathError, match=message):
        check_output_directory(directory)
    assert _listing(tmp_path) == []  # nothing written into the working directory


def test_a_file_instead_of_the_directory_is_refused(tmp_path, runs):
    blocker = tmp_path / 'out'
    blocker.write_text('x')
    with pytest.raises(OutputPathError, match=f'cannot write into {blocker}: it is a file'):
        _save(blocker, runs[0])
    assert blocker.read_text() == 'x'


def test_a_failed_save_loses_nothing_and_the_next_one_succeeds(tmp_path, runs, monkeypatch):
    out = tmp_path / 'out'
    _save(out, runs[0])

    def broken(path, image):
        raise OutputPathError(f'cannot write {path}: No space left on device')

    monkeypatch.setattr(outputs, 'write_report', broken)
    with pytest.raises(OutputPathError, match='No space left'):
        _save(out, runs[1])
    _check_set(out, 40)  # the old set, complete
    assert len([p for p in (out / STATE).iterdir() if p.name.startswith('gen-')]) == 1
    monkeypatch.undo()
    _save(out, runs[1])
    _check_set(out, 45)


def test_check_output_directory_writes_nothing(tmp_path):
    assert check_output_directory(tmp_path / 'new' / 'dir') == tmp_path / 'new' / 'dir'
    assert _listing(tmp_path) == []


def _state_of(out: Path, reference: Path) -> int | None:
    """Which variant ``out`` holds, checking that all three files are byte-identical to that
    variant's reference set; None when none of the files exists yet. Fails on a mix."""
    present = [name for name in OUTPUT_FILES if (out / name).exists()]
    if not present:
        return None
    assert present == list(OUTPUT_FILES), f'an incomplete set: only {present}'
    n = yaml.safe_load((out / CALIBRATION_FILE).read_text())['samples_used']
    samples, _ = read_samples(out / SAMPLES_FILE)
    assert len(samples) == n, f'samples.jsonl has {len(samples)} samples, the yaml {n}'
    for name in OUTPUT_FILES:
        assert (out / name).read_bytes() == (reference / str(n) / name).read_bytes(), \
            f'{name} is not of the same save as calibration.yaml ({n} samples)'
    return n


def test_kill_9_at_random_instants_leaves_a_complete_set(tmp_path):
    out, reference = tmp_path / 'out', tmp_path / 'reference'
    env = dict(os.environ, OPENBLAS_NUM_THREADS='1', OMP_NUM_THREADS='1')
    server = subprocess.Popen(
        [sys.executable, str(Path(__file__).with_name('kill_saver.py')), str(out),
         str(reference), str(KILL_VARIANTS)],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env)
    rng = random.Random(2013)
    changed = kept = 0
    deadline = time.monotonic() + KILL_TIMEOUT_S
    try:
        ready = server.stdout.readline().split()
        assert ready and ready[0] == 'ready', ready
        save_s = float(ready[1]) * 1e-3
        sizes = sorted(int(p.name) for p in reference.iterdir())
        state = None
        for trial in range(KILL_TRIALS):
            assert time.monotonic() < deadline, f'only {trial} trials in {KILL_TIMEOUT_S} s'
            start = 0 if state is None else (sizes.index(state) + 1) % len(sizes)
            server.stdin.write(f'go {start}\n')  # the first save changes the set
            server.stdin.flush()
            pid = int(server.stdout.readline())
            time.sleep(rng.uniform(0.0, KILL_DELAY_SAVES * save_s))
            os.kill(pid, signal.SIGKILL)
            server.stdin.write('reap\n')
            server.stdin.flush()
            assert os.WIFSIGNALED(int(server.stdout.readline())), 'the saver ended by itself'
            new_state = _state_of(out, reference)
            changed += new_state != state
            kept += new_state == state
            state = new_state
    finally:
        server.stdin.close()
        server.wait(timeout=30)
    print(f"kill trials: {changed} new set, {kept} old set; save {save_s * 1e3:.0f} ms")
    assert changed >= MIN_TRIALS_EACH_WAY and kept >= MIN_TRIALS_EACH_WAY, (changed, kept)
    # The next save removes what the killed ones left behind.
    reference_run = _run(45, seed=1)
    _save(out, reference_run)
    _check_set(out, 45)
    state_dir = out / STATE
    assert sorted(p.name for p in state_dir.iterdir() if not p.name.startswith('gen-')) == \
        ['current', 'lock']
    assert len([p for p in state_dir.iterdir() if p.name.startswith('gen-')]) == 1
    assert not [p for p in out.iterdir() if p.name.endswith('.tmp')]

"""The files of ~/save and bag as one save: plain files tied by a save id, leftovers, paths
in the way, OS errors, failures that lose nothing, copies that `solve` reads, and kill -9 at
random instants and at every step of a save."""
from __future__ import annotations

import dataclasses
import errno
import fcntl
import functools
import json
import os
import random
import re
import shutil
import signal
import stat
import subprocess
import sys
import tarfile
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml
from sim_samples import TRUE_PARAMS, draw

from odom_laser_calib.cli.main import EXIT_OK, main
from odom_laser_calib.config import EstimatorConfig, OutputConfig
from odom_laser_calib.core.estimator import calibrate
from odom_laser_calib.core.likelihood import PARAM_NAMES
from odom_laser_calib.io import outputs
from odom_laser_calib.io.atomic import JOURNAL_FILE, OutputPathError, read_journal
from odom_laser_calib.io.outputs import (
    CALIBRATION_FILE,
    OUTPUT_FILES,
    PICTURE_FILE,
    PNG_SAVE_ID_KEYWORD,
    SAMPLES_FILE,
    check_output_directory,
    complete_saved_set,
    describe_mixed_set,
    save_ids,
    save_outputs,
)
from odom_laser_calib.io.picture import IMAGE_SIZE
from odom_laser_calib.io.png_text import png_text
from odom_laser_calib.io.samples_file import read_samples
from odom_laser_calib.pipeline.calibrator import CalibrationContext

sys.path.insert(0, str(Path(__file__).parent))
from kill_saver import KILLED_AT_STEP  # noqa: E402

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
#: A save has fewer file system changes than this (the step test stops at the first step
#: the save does not reach).
MAX_STEPS = 200
#: Rows of the picture above this one hold the title, which names the save id [px].
TITLE_BAND_PX = 60
#: `solve` of copied files against the truth of the simulated samples, in reported σ.
SIGMA_TOL = 5.0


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


def _save(directory, run: Run, **kwargs):
    return save_outputs(directory, run.result, run.items, run.context, **kwargs)


def _listing(root: Path) -> list[str]:
    return sorted(str(p.relative_to(root)) for p in root.rglob('*'))


def _state_listing(out: Path) -> list[str]:
    return sorted(p.name for p in (out / STATE).iterdir())


def _check_set(out: Path, n: int) -> str:
    """The three plain files at the documented paths, all of one save of ``n`` samples;
    returns its save id."""
    for name in OUTPUT_FILES:
        assert stat.S_ISREG(os.lstat(out / name).st_mode), f'{name} is not a plain file'
    doc = yaml.safe_load((out / CALIBRATION_FILE).read_text())
    samples, _ = read_samples(out / SAMPLES_FILE)
    assert doc['samples_used'] == len(samples) == n
    assert cv2.imread(str(out / PICTURE_FILE)).shape == (*IMAGE_SIZE[::-1], 3)
    ids = save_ids(out)
    assert len(set(ids.values())) == 1 and None not in ids.values(), ids
    assert describe_mixed_set(out) == ''
    return ids[CALIBRATION_FILE]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_save_writes_plain_files_that_carry_one_save_id(tmp_path, runs):
    out = tmp_path / 'out'
    paths = _save(out, runs[0], save_id='20261218T150102Z-abc123')
    assert paths == {'calibration': out / CALIBRATION_FILE, 'samples': out / SAMPLES_FILE,
                     'picture': out / PICTURE_FILE}
    assert _check_set(out, 40) == '20261218T150102Z-abc123'
    assert yaml.safe_load((out / CALIBRATION_FILE).read_text())['save_id'] == \
        '20261218T150102Z-abc123'
    header = json.loads((out / SAMPLES_FILE).read_text().splitlines()[0])
    assert header['save_id'] == '20261218T150102Z-abc123'
    assert png_text((out / PICTURE_FILE).read_bytes()) == \
        {PNG_SAVE_ID_KEYWORD: '20261218T150102Z-abc123'}
    for name in OUTPUT_FILES:
        assert (out / name).stat().st_mode & 0o777 == 0o666 & ~_umask()
    assert _state_listing(out) == ['lock']  # no journal, no staging left


def test_a_second_save_replaces_the_set_and_keeps_user_files(tmp_path, runs):
    out = tmp_path / 'out'
    out.mkdir()
    (out / 'notes.txt').write_text('mine')
    (out / 'old_runs').mkdir()
    (out / 'old_runs' / 'calibration.yaml').write_text('mine too')
    _save(out, runs[0])
    first = _check_set(out, 40)
    _save(out, runs[1])
    assert _check_set(out, 45) != first
    assert (out / 'notes.txt').read_text() == 'mine'
    assert (out / 'old_runs' / 'calibration.yaml').read_text() == 'mine too'
    assert _state_listing(out) == ['lock']


def test_plain_files_of_an_older_version_are_replaced(tmp_path, runs):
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
    (state / 'staging-20261218T000000Z-000000').mkdir()
    (state / 'staging-20261218T000000Z-000000' / SAMPLES_FILE).write_text('half a save')
    (out / f'.{CALIBRATION_FILE}.abc123.tmp').write_text('old-style temporary')
    (out / f'.{CALIBRATION_FILE}.keep').write_text('a user file')
    _save(out, runs[1])
    _check_set(out, 45)
    assert _state_listing(out) == ['lock']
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
    ('out\0put', 'holds a NUL character'),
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


def _not_writable(monkeypatch):
    monkeypatch.setattr(os, 'access', lambda path, mode: False)


def _read_only(monkeypatch):
    real = os.statvfs

    def statvfs(path):
        result = real(path)
        return os.statvfs_result((*result[:8], result.f_flag | os.ST_RDONLY, *result[9:]))

    monkeypatch.setattr(os, 'statvfs', statvfs)


@pytest.mark.parametrize('where, patch, message, cause', [
    ('/proc/nonexistent/x', None,
     r'cannot create /proc/nonexistent/x: its nearest existing ancestor /proc is under /proc, '
     r'a kernel file system, not a disk: choose a directory on a disk', None),
    ('/sys/olc_test', None, r'is under /sys, a kernel file system', None),
    ('{tmp}/' + 'a' * 300, None, r'cannot write into {tmp}/a{300}: File name too long '
     r'\({tmp}/a{300}\) \[ENAMETOOLONG\]: a name in the path is longer than the file system '
     r'allows: choose a shorter directory name', errno.ENAMETOOLONG),
    ('{tmp}/' + 'a' * 300 + '/sub', None, r'File name too long', errno.ENAMETOOLONG),
    ('{tmp}/a_file/sub', None, r'cannot create {tmp}/a_file/sub: its nearest existing '
     r'ancestor {tmp}/a_file is a file, not a directory', None),
    ('{tmp}/new/dir', _not_writable, r'cannot create {tmp}/new/dir: its nearest existing '
     r'ancestor {tmp}: permission denied: this user may not write there', None),
    ('{tmp}', _not_writable, r'cannot write into {tmp}: permission denied', None),
    ('{tmp}/new', _read_only, r'its nearest existing ancestor {tmp} is on a read-only file '
     r'system: choose a directory on a writable disk', None),
])
def test_a_directory_that_cannot_be_created_or_written_is_refused_without_a_trace(
        tmp_path, runs, monkeypatch, where, patch, message, cause):
    (tmp_path / 'a_file').write_text('x')
    before = _listing(tmp_path)
    directory = where.replace('{tmp}', str(tmp_path))
    if patch is not None:
        patch(monkeypatch)
    pattern = message.replace('{tmp}', re.escape(str(tmp_path)))
    with pytest.raises(OutputPathError, match=pattern) as info:
        check_output_directory(directory)
    assert cause is None or info.value.__cause__.errno == cause
    with pytest.raises(OutputPathError, match=pattern):
        _save(directory, runs[0])
    assert _listing(tmp_path) == before


def _broken_report(path, image, **kwargs):
    raise OutputPathError(f'cannot write {path}: No space left on device')


def test_a_failed_save_loses_nothing_and_the_next_one_succeeds(tmp_path, runs, monkeypatch):
    out = tmp_path / 'out'
    _save(out, runs[0])
    before = {name: (out / name).read_bytes() for name in OUTPUT_FILES}
    monkeypatch.setattr(outputs, 'write_report', _broken_report)
    with pytest.raises(OutputPathError, match='No space left'):
        _save(out, runs[1])
    assert {name: (out / name).read_bytes() for name in OUTPUT_FILES} == before
    assert _state_listing(out) == ['lock']  # the partial staging directory is gone
    monkeypatch.undo()
    _save(out, runs[1])
    _check_set(out, 45)


@pytest.mark.parametrize('code, advice', [
    (errno.ENOSPC, 'the disk is full: free some space'),
    (errno.EACCES, 'this user may not write there'),
    (errno.EROFS, 'the file system is read-only'),
    (errno.EIO, 'choose another directory'),
])
def test_an_os_error_while_writing_is_an_output_path_error_and_loses_nothing(
        tmp_path, runs, monkeypatch, code, advice):
    out = tmp_path / 'out'
    _save(out, runs[0])
    before = {name: (out / name).read_bytes() for name in OUTPUT_FILES}
    real_fsync = os.fsync

    def failing_fsync(fd):
        if any(n.startswith('staging-') for n in os.listdir(out / STATE)):
            raise OSError(code, os.strerror(code))
        real_fsync(fd)

    monkeypatch.setattr(os, 'fsync', failing_fsync)
    with pytest.raises(OutputPathError, match=re.escape(
            f'{os.strerror(code)} [{errno.errorcode[code]}]: {advice}')) as info:
        _save(out, runs[1])
    assert isinstance(info.value.__cause__, OSError) and info.value.__cause__.errno == code
    monkeypatch.undo()
    assert {name: (out / name).read_bytes() for name in OUTPUT_FILES} == before
    assert _state_listing(out) == ['lock']
    _save(out, runs[1])
    _check_set(out, 45)


def test_a_rename_that_fails_after_the_commit_is_completed_by_the_next_reader(
        tmp_path, runs, monkeypatch, capsys):
    out = tmp_path / 'out'
    _save(out, runs[0])
    old_id = save_ids(out)[CALIBRATION_FILE]
    real_replace = os.replace

    def replace(src, dst):
        if Path(dst) == out / CALIBRATION_FILE:
            raise OSError(errno.EIO, os.strerror(errno.EIO), str(dst))
        real_replace(src, dst)

    monkeypatch.setattr(os, 'replace', replace)
    with pytest.raises(OutputPathError, match=r'cannot finish the save \S+ into .*Input/output '
                       r'error .*the next save there completes the set'):
        _save(out, runs[1], save_id='20261218T150102Z-new000')
    monkeypatch.undo()
    assert save_ids(out) == {SAMPLES_FILE: '20261218T150102Z-new000',
                             CALIBRATION_FILE: old_id, PICTURE_FILE: old_id}
    assert describe_mixed_set(out) == (
        f'{out} holds files of different saves: samples.jsonl of save 20261218T150102Z-new000, '
        f'calibration.yaml and calibration.png of save {old_id} (save 20261218T150102Z-new000 '
        'was interrupted (or is still running) while renaming its files into place; the next '
        'save there, or solve or report of its samples.jsonl, completes it)')
    with open(out / STATE / 'lock') as held:  # another save is running: the reader waits not
        fcntl.flock(held, fcntl.LOCK_EX)
        notes = complete_saved_set(out / SAMPLES_FILE)
    assert len(notes) == 2 and 'an interrupted save is not completed: another save into' in \
        notes[0] and 'is running' in notes[0] and 'holds files of different saves' in notes[1]
    assert main(['solve', str(out / SAMPLES_FILE), '--json']) == EXIT_OK
    assert 'completed the interrupted save 20261218T150102Z-new000' in capsys.readouterr().err
    assert _check_set(out, 45) == '20261218T150102Z-new000'
    assert _state_listing(out) == ['lock']


def test_check_output_directory_writes_nothing(tmp_path):
    assert check_output_directory(tmp_path / 'new' / 'dir') == tmp_path / 'new' / 'dir'
    assert _listing(tmp_path) == []


def _solve_json(path: Path, capsys) -> dict:
    capsys.readouterr()
    assert main(['solve', str(path), '--json']) == EXIT_OK
    captured = capsys.readouterr()
    assert 'different saves' not in captured.err
    return json.loads(captured.out)


def test_copies_of_the_three_names_are_plain_files_that_solve_reads(tmp_path, capsys):
    """`cp`, `tar`, `docker cp` of the three names copy links as links (here
    ``follow_symlinks=False`` and a tar archive): the copies must be the files."""
    run = _run(120, seed=3)
    out = tmp_path / 'out'
    _save(out, run)
    copied, untarred = tmp_path / 'copied', tmp_path / 'untarred'
    copied.mkdir()
    for name in OUTPUT_FILES:
        shutil.copy(out / name, copied / name, follow_symlinks=False)
    with tarfile.open(tmp_path / 'set.tar', 'w') as tar:
        for name in OUTPUT_FILES:
            tar.add(out / name, arcname=name)
    with tarfile.open(tmp_path / 'set.tar') as tar:
        tar.extractall(untarred, **({'filter': 'data'} if hasattr(tarfile, 'data_filter')
                                    else {}))
    original = _solve_json(out / SAMPLES_FILE, capsys)
    for dest in (copied, untarred):
        assert _check_set(dest, 120) == save_ids(out)[CALIBRATION_FILE]
        result = _solve_json(dest / SAMPLES_FILE, capsys)
        assert result == original
        est = np.array([result[n] for n in PARAM_NAMES])
        assert np.all(np.abs(est - TRUE_PARAMS) < SIGMA_TOL * np.sqrt(np.diag(
            np.array(result['covariance'])))), (est, TRUE_PARAMS)


def test_solve_names_a_set_copied_together_from_different_saves(tmp_path, runs, capsys):
    a, b = tmp_path / 'a', tmp_path / 'b'
    _save(a, runs[0], save_id='20261218T150000Z-aaaaaa')
    _save(b, runs[1], save_id='20261218T150100Z-bbbbbb')
    shutil.copy(b / CALIBRATION_FILE, a / CALIBRATION_FILE)
    mixed = (f'{a} holds files of different saves: samples.jsonl and calibration.png of save '
             '20261218T150000Z-aaaaaa, calibration.yaml of save 20261218T150100Z-bbbbbb (copied '
             'together from different saves?)')
    assert main(['solve', str(a / SAMPLES_FILE)]) == EXIT_OK
    assert mixed in capsys.readouterr().err
    assert main(['report', str(a / SAMPLES_FILE), '--output', str(tmp_path / 'r.png')]) == 0
    assert mixed in capsys.readouterr().err


def test_report_beside_a_saved_set_keeps_it_one_save(tmp_path, runs, capsys):
    """`report` writes calibration.png next to the samples by default: over a saved set, its
    picture carries the samples' save id, so the set does not turn into a mix."""
    out = tmp_path / 'out'
    _save(out, runs[0], save_id='20261218T150000Z-cccccc')
    assert main(['report', str(out / SAMPLES_FILE)]) == 0
    assert save_ids(out) == dict.fromkeys(OUTPUT_FILES, '20261218T150000Z-cccccc')
    capsys.readouterr()
    assert main(['solve', str(out / SAMPLES_FILE)]) == EXIT_OK
    assert 'different saves' not in capsys.readouterr().err


@functools.lru_cache(maxsize=64)
def _canonical(name: str, data: bytes) -> bytes:
    """A file's content without its save id: what two saves of one variant share. Fails
    when the file is not complete."""
    if name == CALIBRATION_FILE:
        doc = yaml.safe_load(data)
        doc.pop('save_id', None)
        return json.dumps(doc, sort_keys=True).encode()
    if name == SAMPLES_FILE:
        header, rest = data.split(b'\n', 1)
        record = json.loads(header)
        record.pop('save_id', None)
        assert data.endswith(b'\n'), 'samples.jsonl is cut short'
        return json.dumps(record).encode() + b'\n' + rest
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    assert image is not None and image.shape == (*IMAGE_SIZE[::-1], 3), 'a broken picture'
    return image[TITLE_BAND_PX:].tobytes()


def _variant_of(out: Path, name: str, reference: Path) -> int:
    """Which reference variant ``out/name`` is (a complete file of one save) or fail."""
    data = _canonical(name, (out / name).read_bytes())
    matches = [int(p.name) for p in reference.iterdir()
               if _canonical(name, (p / name).read_bytes()) == data]
    assert matches, f'{name} is not complete: it matches no save'
    return matches[0]


def _state_of(out: Path, reference: Path) -> int | None:
    """Which variant ``out`` holds after a kill: every file complete and of one save, or a
    mix that the journal names and the next reader rolls forward to one save; None before
    the first save. Fails on anything else."""
    present = [name for name in OUTPUT_FILES if (out / name).exists()]
    if not present:
        return None
    journal = read_journal(out, OUTPUT_FILES)
    variants = {name: _variant_of(out, name, reference) for name in present}
    ids = save_ids(out)
    if journal is None:
        assert present == list(OUTPUT_FILES), f'an incomplete set: only {present}'
        assert len(set(ids.values())) == 1 and len(set(variants.values())) == 1, \
            (ids, variants)
        return variants[CALIBRATION_FILE]
    assert len(set(ids.values()) - {journal.save_id}) <= 1, (ids, journal)  # old and new
    notes = complete_saved_set(out / SAMPLES_FILE)  # what solve and report do first
    assert notes and f'completed the interrupted save {journal.save_id}' in notes[0], notes
    assert read_journal(out, OUTPUT_FILES) is None
    assert set(save_ids(out).values()) == {journal.save_id}
    new = {_variant_of(out, name, reference) for name in OUTPUT_FILES}
    assert len(new) == 1, new
    return new.pop()


def _start_saver(out: Path, reference: Path) -> tuple[subprocess.Popen, float]:
    env = dict(os.environ, OPENBLAS_NUM_THREADS='1', OMP_NUM_THREADS='1')
    server = subprocess.Popen(
        [sys.executable, str(Path(__file__).with_name('kill_saver.py')), str(out),
         str(reference), str(KILL_VARIANTS)],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env)
    ready = server.stdout.readline().split()
    assert ready and ready[0] == 'ready', ready
    return server, float(ready[1]) * 1e-3


def _ask(server: subprocess.Popen, line: str) -> int:
    server.stdin.write(f'{line}\n')
    server.stdin.flush()
    return int(server.stdout.readline())


def _check_clean_after_next_save(out: Path) -> None:
    _save(out, _run(45, seed=1))
    _check_set(out, 45)
    assert _state_listing(out) == ['lock']
    assert not [p for p in out.iterdir() if p.name.endswith('.tmp')]


def test_kill_9_at_random_instants_leaves_the_old_or_the_new_set(tmp_path):
    out, reference = tmp_path / 'out', tmp_path / 'reference'
    server, save_s = _start_saver(out, reference)
    rng = random.Random(2013)
    changed = kept = 0
    deadline = time.monotonic() + KILL_TIMEOUT_S
    try:
        sizes = sorted(int(p.name) for p in reference.iterdir())
        state = None
        for trial in range(KILL_TRIALS):
            assert time.monotonic() < deadline, f'only {trial} trials in {KILL_TIMEOUT_S} s'
            start = 0 if state is None else (sizes.index(state) + 1) % len(sizes)
            pid = _ask(server, f'go {start}')  # the first save changes the set
            time.sleep(rng.uniform(0.0, KILL_DELAY_SAVES * save_s))
            os.kill(pid, signal.SIGKILL)
            assert os.WIFSIGNALED(_ask(server, 'reap')), 'the saver ended by itself'
            new_state = _state_of(out, reference)
            changed += new_state != state
            kept += new_state == state
            state = new_state
    finally:
        server.stdin.close()
        server.wait(timeout=30)
    print(f"kill trials: {changed} new set, {kept} old set; save {save_s * 1e3:.0f} ms")
    assert changed >= MIN_TRIALS_EACH_WAY and kept >= MIN_TRIALS_EACH_WAY, (changed, kept)
    _check_clean_after_next_save(out)


def test_a_kill_before_any_step_of_a_save_leaves_the_old_or_the_new_set(tmp_path):
    """Kill the saver just before its k-th file system change, for every k of one save: each
    file is always complete; with no journal the set is the old one or the new one; with a
    journal (between the commit and its removal) the next reader completes the new one."""
    out, reference = tmp_path / 'out', tmp_path / 'reference'
    server, _ = _start_saver(out, reference)
    sizes = sorted(int(p.name) for p in reference.iterdir())
    old, new = sizes[0], sizes[1]
    seen = []
    try:
        for step in range(1, MAX_STEPS):
            shutil.rmtree(out, ignore_errors=True)
            shutil.copytree(reference / str(old), out)
            before_id = save_ids(out).get(CALIBRATION_FILE)
            _ask(server, f'step {step} {sizes.index(new)}')
            status = os.waitstatus_to_exitcode(_ask(server, 'reap'))
            assert status in (0, KILLED_AT_STEP), status
            journal = (out / STATE / JOURNAL_FILE).exists()
            state = _state_of(out, reference)
            assert state in (old, new)
            if state == old:
                assert save_ids(out).get(CALIBRATION_FILE) == before_id
            seen.append((journal, state))
            if status == 0:
                break
        else:
            pytest.fail(f'a save made more than {MAX_STEPS} file system changes')
    finally:
        server.stdin.close()
        server.wait(timeout=30)
    print(f'{len(seen) - 1} steps; (journal, variant) after each: {seen}')
    assert seen[0] == (False, old) and seen[-1] == (False, new)
    assert (True, new) in seen  # kills between the commit and the end were tried
    assert [s for _, s in seen] == sorted(s for _, s in seen)  # old, ..., old, new, ... new
    _check_clean_after_next_save(out)

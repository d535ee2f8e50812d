"""Atomic writes: one file (a temporary file in the same directory, fsync, rename), or a set
of plain files that a save replaces as a whole, with a journal.

The output directory holds the set's files as plain files, each carrying the save's id; a
hidden state directory beside them holds what only a running or interrupted save needs::

    <output>/calibration.yaml, samples.jsonl, calibration.png   plain files, one save id
    <output>/.odom_laser_calib/lock                   one save at a time (flock)
    <output>/.odom_laser_calib/staging-<save id>/     the new files, while a save runs
    <output>/.odom_laser_calib/journal.json           the commit record, while it renames

A save (:func:`write_file_set`), under the lock:

1. completes what an interrupted save left (:func:`recover_file_set`);
2. writes every new file into ``staging-<id>/`` and fsyncs them (kill: the old set stays;
   the next save removes the staging directory);
3. writes ``journal.json`` atomically: the commit (kill before its rename: the old set);
4. renames each staged file over its target (kill before, between or after the renames:
   the old set, or a mix of old and new files, each complete, which the journal names and
   the next save or reader rolls forward to the new set);
5. fsyncs the output directory, removes the journal and the staging directory (kill: the
   new set; leftovers go next time).

Every OSError becomes an OutputPathError that says which path, what the OS said and what
to do (:func:`os_error_text`). Files other than the set's names are never touched.
"""
from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import re
import secrets
import shutil
import stat
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator, Sequence

from odom_laser_calib.config import OutputConfig
from odom_laser_calib.errors import CalibrationError

#: The lock file in the state directory.
LOCK_FILE = 'lock'
#: The commit record of a save whose renames have begun, in the state directory.
JOURNAL_FILE = 'journal.json'
#: A save writes its new files into ``staging-<save id>`` in the state directory.
STAGING_PREFIX = 'staging-'
#: How often a save retries a lock that another save holds [s].
_LOCK_POLL_S = 0.05
#: What a save id looks like (it names the staging directory).
_SAVE_ID = re.compile(r'[A-Za-z0-9][A-Za-z0-9._-]{0,63}')
#: Kernel file systems that take no output files, though a path under them may look usable.
_VIRTUAL_ROOTS = (Path('/proc'), Path('/sys'))
#: What to do about an OSError, by errno.
_ADVICE = {
    errno.ENOSPC: 'the disk is full: free some space or choose a directory on another disk',
    errno.EDQUOT: 'the disk quota is used up: free some space or choose another directory',
    errno.EACCES: 'this user may not write there: fix the permissions or choose another '
                  'directory',
    errno.EPERM: 'the operation is not permitted there: choose another directory',
    errno.EROFS: 'the file system is read-only: choose a directory on a writable disk',
    errno.ENAMETOOLONG: 'a name in the path is longer than the file system allows: choose a '
                        'shorter directory name',
    errno.ENOENT: 'a directory on the path does not exist and cannot be created there: '
                  'choose a directory on a disk, e.g. ~/calibration',
    errno.ENOTDIR: 'a part of the path is a file, not a directory: choose another directory',
    errno.EISDIR: 'a directory is in the way: move it or choose another directory',
    errno.ELOOP: 'the path has a loop of symbolic links: choose another directory',
}


class OutputPathError(CalibrationError):
    """An output file or directory cannot be written."""


def os_error_text(exc: OSError) -> str:
    """What the OS said about ``exc``, on which path, and what to do, for a message."""
    said = exc.strerror or str(exc)
    where = f' ({exc.filename})' if exc.filename else ''
    code = f' [{errno.errorcode[exc.errno]}]' if exc.errno in errno.errorcode else ''
    advice = _ADVICE.get(exc.errno, 'choose another directory')
    return f'{said}{where}{code}: {advice}'


def _read_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


#: Read once at import: os.umask() is process-wide and not safe to toggle from threads.
_UMASK = _read_umask()


def expand_path(path: str | os.PathLike[str]) -> Path:
    """``path`` with ``~`` / ``~user`` expanded. Raises OutputPathError for an empty path
    and for a ``~user`` that does not exist (instead of writing into the working directory,
    or a RuntimeError)."""
    text = os.fspath(path)
    if not str(text).strip():
        raise OutputPathError('the output path is empty: give a directory, e.g. '
                              '~/calibration')
    if '\0' in str(text):
        raise OutputPathError(f'the output path {str(text)!r} holds a NUL character, which no '
                              'file name can: give a directory, e.g. ~/calibration')
    try:
        return Path(text).expanduser()
    except RuntimeError as exc:
        user = str(text)[1:].split('/', 1)[0]
        who = f'there is no user {user!r}' if user else 'the home directory is unknown'
        raise OutputPathError(f'cannot expand {str(text)!r}: {who}') from exc


def fsync_directory(directory: Path) -> None:
    """Make the entries of ``directory`` (creations, renames) durable."""
    fd = os.open(directory, os.O_RDONLY | getattr(os, 'O_DIRECTORY', 0))
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def write_text_atomic(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; see :func:`write_bytes_atomic`."""
    return write_bytes_atomic(path, text.encode('utf-8'))


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` via a temporary file, fsync and rename (then fsync the
    directory); parent directories are created. Raises OutputPathError; a failed write leaves
    no temporary file and any old file intact."""
    p = expand_path(path)
    try:
        if stat.S_ISDIR(_lstat_mode(p) or 0):
            raise OutputPathError(f'cannot write {p}: a directory is in the way')
        p.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f'.{p.name}.', suffix='.tmp')
    except OSError as exc:
        raise OutputPathError(f'cannot write into {p.parent}: {os_error_text(exc)}') from exc
    try:
        with os.fdopen(fd, 'wb') as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the usual file mode
        os.replace(tmp, p)
        fsync_directory(p.parent)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise OutputPathError(f'cannot write {p}: {os_error_text(exc)}') from exc
    return p


def check_file_set_targets(directory: str | os.PathLike[str], names: Sequence[str], *,
                           config: OutputConfig = OutputConfig()) -> Path:
    """The expanded output directory, after checking, without writing anything, that a file
    set ``names`` can be saved there: not an empty path; the directory, or when it does not
    exist its nearest existing ancestor, a writable directory on a writable file system that
    is not a kernel one (/proc, /sys); no directory where a file of the set goes. Raises
    OutputPathError naming the path in the way, what the OS said and what to do."""
    out = expand_path(directory)
    try:
        existing = _nearest_existing(out)
        _check_writable_directory(existing, out)
        if existing != out:
            return out
        for name in names:
            target = out / name
            if stat.S_ISDIR(_lstat_mode(target) or 0):
                raise OutputPathError(f'cannot write {target}: a directory is in the way; '
                                      'move it or choose another output directory')
        state = out / config.state_directory
        mode = _lstat_mode(state)
        if mode is not None and not stat.S_ISDIR(mode):
            raise OutputPathError(f'cannot write into {out}: {state} is in the way (this '
                                  'package keeps its lock and journal there); move it')
    except OSError as exc:
        raise OutputPathError(f'cannot write into {out}: {os_error_text(exc)}') from exc
    return out


def _lstat_mode(path: Path) -> int | None:
    """The mode of ``path`` itself (a link not followed); None when it does not exist."""
    try:
        return os.lstat(path).st_mode
    except FileNotFoundError:
        return None


def _nearest_existing(path: Path) -> Path:
    """``path``, or its nearest ancestor that exists. Raises OSError (a name too long...)."""
    p = path
    while True:
        try:
            os.stat(p)
            return p
        except (FileNotFoundError, NotADirectoryError):
            if p.parent == p:
                raise
            p = p.parent


def _check_writable_directory(existing: Path, out: Path) -> None:
    """``existing`` (``out`` or its nearest existing ancestor) can take ``out``'s files."""
    what = f'cannot write into {out}' if existing == out else \
        f'cannot create {out}: its nearest existing ancestor {existing}'
    if not stat.S_ISDIR(os.stat(existing).st_mode):
        if existing == out:
            raise OutputPathError(f'cannot write into {out}: it is a file, not a directory')
        raise OutputPathError(f'{what} is a file, not a directory: choose another output '
                              'directory')
    real = Path(os.path.realpath(existing))
    for root in _VIRTUAL_ROOTS:
        if real == root or root in real.parents:
            raise OutputPathError(f'{what} is under {root}, a kernel file system, not a '
                                  'disk: choose a directory on a disk, e.g. ~/calibration')
    if os.statvfs(existing).f_flag & os.ST_RDONLY:
        raise OutputPathError(f'{what} is on a read-only file system: choose a directory '
                              'on a writable disk')
    if not os.access(existing, os.W_OK | os.X_OK):
        raise OutputPathError(f'{what}: permission denied: this user may not write there; '
                              'fix the permissions or choose another output directory')


def new_save_id() -> str:
    """A fresh save id: the UTC time of the save and a random suffix, e.g.
    ``20261218T150102Z-3f9a1c``."""
    return f'{time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())}-{secrets.token_hex(3)}'


@dataclass(frozen=True)
class Journal:
    """The commit record of a save: its id, its staging directory (in the state directory)
    and the files it renames from there over the set's paths."""

    save_id: str
    staging: str
    files: tuple[str, ...]

    def to_json(self) -> str:
        return json.dumps({'save_id': self.save_id, 'staging': self.staging,
                           'files': list(self.files)}) + '\n'


def read_journal(directory: str | os.PathLike[str], names: Sequence[str], *,
                 config: OutputConfig = OutputConfig()) -> Journal | None:
    """The journal of an interrupted save into ``directory``, None when there is none.
    Raises OutputPathError when it cannot be read or is not one this package wrote."""
    path = expand_path(directory) / config.state_directory / JOURNAL_FILE
    try:
        text = path.read_text(encoding='utf-8')
    except FileNotFoundError:
        return None
    except (OSError, UnicodeDecodeError) as exc:
        why = os_error_text(exc) if isinstance(exc, OSError) else 'not UTF-8 text'
        raise OutputPathError(f'cannot read the journal {path}: {why}') from exc
    try:
        record = json.loads(text)
        journal = Journal(str(record['save_id']), str(record['staging']),
                          tuple(str(n) for n in record['files']))
    except (ValueError, KeyError, TypeError) as exc:
        raise OutputPathError(f'{path} is not a journal of this package ({exc}): move it '
                              'away, then save again') from exc
    if not (_SAVE_ID.fullmatch(journal.save_id) and journal.staging ==
            f'{STAGING_PREFIX}{journal.save_id}' and set(journal.files) <= set(names)):
        raise OutputPathError(f'{path} is not a journal of this package (it names '
                              f'{journal.staging!r} and {list(journal.files)}): move it away, '
                              'then save again')
    return journal


def write_file_set(directory: str | os.PathLike[str], names: Sequence[str],
                   write: Callable[[Path], None], *, save_id: str | None = None,
                   config: OutputConfig = OutputConfig()) -> dict[str, Path]:
    """Replace the plain files ``names`` in ``directory`` as one save (see the module
    docstring).

    ``write(staging)`` must create every one of ``names`` in the directory ``staging``,
    each carrying ``save_id`` (default :func:`new_save_id`). Returns ``{name: directory /
    name}``. Raises OutputPathError: before writing anything when a path is in the way
    (:func:`check_file_set_targets`); when a write fails, the old set stays and the staging
    directory is removed; when a rename fails after the commit, the new files wait in the
    staging directory and the next save completes the set.
    """
    out = check_file_set_targets(directory, names, config=config)
    save_id = save_id or new_save_id()
    if not _SAVE_ID.fullmatch(save_id):
        raise ValueError(f'not a save id: {save_id!r}')
    state = out / config.state_directory
    try:
        out.mkdir(parents=True, exist_ok=True)
        if not state.is_dir():
            state.mkdir()
            fsync_directory(out)
        with _locked(state / LOCK_FILE, config.lock_timeout_s):
            _recover(out, state, names, config)
            journal = Journal(save_id, f'{STAGING_PREFIX}{save_id}', tuple(names))
            _stage(state / journal.staging, names, write, out)
            try:
                _roll_forward(out, state, journal)
            except OSError as exc:
                raise OutputPathError(
                    f'cannot finish the save {save_id} into {out}: {os_error_text(exc)}; the '
                    f'new files wait in {state / journal.staging} and the next save there '
                    'completes the set') from exc
            _remove_leftovers(out, state, names)
    except OSError as exc:
        raise OutputPathError(f'cannot write into {out}: {os_error_text(exc)}') from exc
    return {name: out / name for name in names}


def _stage(staging: Path, names: Sequence[str], write: Callable[[Path], None],
           out: Path) -> None:
    """Write the new files into ``staging``, fsync them, then commit by writing the journal
    beside it; on any failure before the commit, remove ``staging``."""
    committed = False
    try:
        staging.mkdir()
        os.chmod(staging, 0o777 & ~_UMASK)
        write(staging)
        missing = [n for n in names if not (staging / n).is_file()]
        if missing:
            raise OutputPathError(f'cannot write {", ".join(missing)} into {out}: the writer '
                                  'did not create them')
        for name in names:
            _fsync_file(staging / name)
        fsync_directory(staging)
        journal = Journal(staging.name[len(STAGING_PREFIX):], staging.name, tuple(names))
        write_text_atomic(staging.parent / JOURNAL_FILE, journal.to_json())  # the commit
        committed = True
    finally:
        if not committed:
            shutil.rmtree(staging, ignore_errors=True)
            with contextlib.suppress(OSError):
                (staging.parent / JOURNAL_FILE).unlink(missing_ok=True)


def recover_file_set(directory: str | os.PathLike[str], names: Sequence[str], *,
                     config: OutputConfig = OutputConfig(),
                     timeout_s: float | None = None) -> str:
    """Complete what an interrupted save into ``directory`` left: roll a committed save
    (a journal) forward, remove an uncommitted staging directory. Waits
    ``timeout_s`` (default the config's) for a running save. Returns the id of the save it
    completed, '' when there was none. Raises OutputPathError."""
    out = expand_path(directory)
    state = out / config.state_directory
    if not state.is_dir():
        return ''
    wait_s = config.lock_timeout_s if timeout_s is None else timeout_s
    try:
        with _locked(state / LOCK_FILE, wait_s):
            done = _recover(out, state, names, config)
            _remove_leftovers(out, state, names)
    except OSError as exc:
        raise OutputPathError(f'cannot complete the interrupted save in {out}: '
                              f'{os_error_text(exc)}') from exc
    return done


def _recover(out: Path, state: Path, names: Sequence[str], config: OutputConfig) -> str:
    """Roll a committed save forward (under the lock); returns its id, or ''."""
    journal = read_journal(out, names, config=config)
    if journal is None:
        return ''
    _roll_forward(out, state, journal)
    return journal.save_id


def _roll_forward(out: Path, state: Path, journal: Journal) -> None:
    """Rename the journal's staged files that are still staged over their targets, then
    remove the journal and the staging directory. Idempotent: a kill anywhere in it is
    completed by running it again."""
    staging = state / journal.staging
    for name in journal.files:
        if os.path.lexists(staging / name):
            os.replace(staging / name, out / name)
    fsync_directory(out)
    (state / JOURNAL_FILE).unlink(missing_ok=True)
    fsync_directory(state)
    shutil.rmtree(staging, ignore_errors=True)


@contextlib.contextmanager
def _locked(path: Path, timeout_s: float) -> Iterator[None]:
    """An exclusive flock on ``path``: one save per directory at a time (released by the
    kernel when the process dies)."""
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666 & ~_UMASK)
    try:
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() >= deadline:
                    held = f' for over {timeout_s:g} s' if timeout_s > 0 else ''
                    raise OutputPathError(f'another save into {path.parent.parent} is running: '
                                          f'it has held {path}{held}') from None
                time.sleep(_LOCK_POLL_S)
        yield
    finally:
        os.close(fd)  # releases the lock


def _remove_leftovers(out: Path, state: Path, names: Sequence[str]) -> None:
    """Remove (under the lock, with no journal left) what interrupted saves left: staging
    directories and temporary journals in the state directory, ``.<name>.*.tmp`` in the
    output directory. Nothing else is touched."""
    for entry in state.iterdir():
        name = entry.name
        is_tree = entry.is_dir() and not entry.is_symlink()
        if name.startswith(STAGING_PREFIX) or (
                name.startswith(f'.{JOURNAL_FILE}.') and name.endswith('.tmp')):
            if is_tree:
                shutil.rmtree(entry, ignore_errors=True)
            else:
                entry.unlink(missing_ok=True)
    for name in names:
        for entry in out.glob(f'.{name}.*.tmp'):
            if entry.is_symlink() or entry.is_file():
                entry.unlink(missing_ok=True)

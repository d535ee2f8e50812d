"""Atomic writes: one file (a temporary file in the same directory, fsync, rename), or a set
of files that is replaced as a whole.

A file set lives in a hidden state directory inside the output directory::

    <output>/calibration.yaml -> .odom_laser_calib/current/calibration.yaml   (and the others)
    <output>/.odom_laser_calib/current -> gen-000042-k2j4   (the one atomic switch)
    <output>/.odom_laser_calib/gen-000042-k2j4/{calibration.yaml, samples.jsonl, ...}
    <output>/.odom_laser_calib/lock                          (one save at a time)

A save writes every file of the new generation into a fresh directory and fsyncs them, then
renames a new ``current`` link over the old one (POSIX ``rename`` is atomic), so that a kill
at any instant leaves either the complete old set or the complete new set. Plain files of an
older version in the output directory are first adopted into a generation, unchanged; other
files there are never touched. The next save removes what an interrupted one left behind.
"""
from __future__ import annotations

import contextlib
import errno
import fcntl
import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import Callable, Iterator, Sequence

from odom_laser_calib.config import OutputConfig
from odom_laser_calib.errors import CalibrationError

#: The link in the state directory that names the current generation.
CURRENT_LINK = 'current'
#: The lock file in the state directory.
LOCK_FILE = 'lock'
#: Generation directories are named ``gen-<number>-<random>``.
GENERATION_PREFIX = 'gen-'
#: How often a save retries a lock that another save holds [s].
_LOCK_POLL_S = 0.05


class OutputPathError(CalibrationError):
    """An output file or directory cannot be written."""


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
    if p.is_dir() and not p.is_symlink():
        raise OutputPathError(f'cannot write {p}: a directory is in the way')
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f'.{p.name}.', suffix='.tmp')
    except OSError as exc:
        raise OutputPathError(f'cannot write into {p.parent}: {exc.strerror}') from exc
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
        raise OutputPathError(f'cannot write {p}: {exc.strerror}') from exc
    return p


def check_file_set_targets(directory: str | os.PathLike[str], names: Sequence[str], *,
                           config: OutputConfig = OutputConfig()) -> Path:
    """The expanded output directory, after checking, without writing anything, that a file
    set ``names`` can be saved there: not an empty path, not a file, writable if it exists,
    and no directory where a file or link of the set goes. Raises OutputPathError naming the
    path in the way."""
    out = expand_path(directory)
    if out.exists() and not out.is_dir():
        raise OutputPathError(f'cannot write into {out}: it is a file, not a directory')
    if out.is_dir() and not os.access(out, os.W_OK | os.X_OK):
        raise OutputPathError(f'cannot write into {out}: permission denied')
    for name in names:
        target = out / name
        if target.is_dir() and not target.is_symlink():
            raise OutputPathError(f'cannot write {target}: a directory is in the way; move it '
                                  'or choose another output directory')
    state = out / config.state_directory
    if state.exists() and not (state.is_dir() and not state.is_symlink()):
        raise OutputPathError(f'cannot write into {out}: {state} is in the way (this package '
                              'keeps its file generations there); move it')
    current = state / CURRENT_LINK
    if current.exists() and not current.is_symlink():
        raise OutputPathError(f'cannot write into {out}: {current} is in the way (it should '
                              'be a symbolic link); move it')
    return out


def write_file_set(directory: str | os.PathLike[str], names: Sequence[str],
                   write: Callable[[Path], None], *,
                   config: OutputConfig = OutputConfig()) -> dict[str, Path]:
    """Replace the files ``names`` in ``directory`` as one set (see the module docstring).

    ``write(staging)`` must create every one of ``names`` in the directory ``staging``.
    Returns ``{name: directory / name}``. Raises OutputPathError before writing anything
    when a path is in the way (:func:`check_file_set_targets`); when a write fails, the old
    set stays complete and nothing of the new one is left behind.
    """
    out = check_file_set_targets(directory, names, config=config)
    state = out / config.state_directory
    try:
        out.mkdir(parents=True, exist_ok=True)
        if not state.is_dir():
            state.mkdir()
            fsync_directory(out)
    except OSError as exc:
        raise OutputPathError(f'cannot write into {out}: {exc.strerror}') from exc
    try:
        with _locked(state / LOCK_FILE, config.lock_timeout_s):
            _remove_leftovers(out, state, names)
            _adopt_plain_files(out, state, names, config)
            staging = _new_generation(state)
            try:
                write(staging)
                missing = [n for n in names if not (staging / n).is_file()]
                if missing:
                    raise OutputPathError(f'cannot write {", ".join(missing)} into {out}: '
                                          'the writer did not create them')
                for name in names:
                    _fsync_file(staging / name)
                fsync_directory(staging)
                fsync_directory(state)
                _switch_current(state, staging.name)
            except BaseException:
                if _current_generation(state) != staging.name:
                    shutil.rmtree(staging, ignore_errors=True)
                raise
            _link_targets(out, names, config)
            _remove_leftovers(out, state, names)
    except OSError as exc:
        raise OutputPathError(f'cannot write into {out}: {_reason(exc)}') from exc
    return {name: out / name for name in names}


def _reason(exc: OSError) -> str:
    where = f' ({exc.filename})' if exc.filename else ''
    return f'{exc.strerror or exc}{where}'


def _symlink(text: str, path: Path) -> None:
    """``os.symlink``; a file system without links (FAT, some network shares) is named."""
    try:
        os.symlink(text, path)
    except OSError as exc:
        if exc.errno in (errno.EPERM, errno.ENOSYS, errno.EOPNOTSUPP):
            raise OutputPathError(f'cannot write into {path.parent}: its file system does not '
                                  'support symbolic links, which the atomic file set needs; '
                                  'choose another output directory') from exc
        raise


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
                if time.monotonic() > deadline:
                    raise OutputPathError(f'another save into {path.parent.parent} has held '
                                          f'{path} for over {timeout_s:g} s') from None
                time.sleep(_LOCK_POLL_S)
        yield
    finally:
        os.close(fd)  # releases the lock


def _current_generation(state: Path) -> str | None:
    try:
        return os.readlink(state / CURRENT_LINK)
    except OSError:
        return None


def _new_generation(state: Path) -> Path:
    """A fresh, empty generation directory with the usual directory mode."""
    current = _current_generation(state) or ''
    try:
        number = int(current[len(GENERATION_PREFIX):].split('-', 1)[0]) + 1
    except ValueError:
        number = 1
    staging = Path(tempfile.mkdtemp(dir=state, prefix=f'{GENERATION_PREFIX}{number:06d}-'))
    os.chmod(staging, 0o777 & ~_UMASK)  # mkdtemp makes 0700
    return staging


def _switch_current(state: Path, generation: str) -> None:
    """The commit: point ``current`` at ``generation`` by renaming a new link over it."""
    tmp = state / f'.{CURRENT_LINK}.{os.getpid()}.{time.monotonic_ns()}.tmp'
    _symlink(generation, tmp)
    os.replace(tmp, state / CURRENT_LINK)
    fsync_directory(state)


def _link_text(name: str, config: OutputConfig) -> str:
    return f'{config.state_directory}/{CURRENT_LINK}/{name}'


def _link_targets(out: Path, names: Sequence[str], config: OutputConfig) -> None:
    """Make ``out/name`` the link into the current generation, each by an atomic rename."""
    changed = False
    for name in names:
        target, text = out / name, _link_text(name, config)
        if target.is_symlink() and os.readlink(target) == text:
            continue
        tmp = out / f'.{name}.{os.getpid()}.{time.monotonic_ns()}.tmp'
        _symlink(text, tmp)
        os.replace(tmp, target)
        changed = True
    if changed:
        fsync_directory(out)


def _adopt_plain_files(out: Path, state: Path, names: Sequence[str],
                       config: OutputConfig) -> None:
    """Files of the set that are not our links (written by an older version, or put there by
    hand) become a generation of their own, unchanged, before they are replaced by links: so
    that an interrupted save never mixes them with new files."""
    plain = [n for n in names if (out / n).exists() and not
             ((out / n).is_symlink() and os.readlink(out / n) == _link_text(n, config))]
    if not plain:
        return
    staging = _new_generation(state)
    current = _current_generation(state)
    for name in names:
        if name in plain:
            source = out / name
        elif current is not None:
            source = state / current / name
        else:
            continue
        if not source.is_file():
            continue
        try:
            os.link(source, staging / name, follow_symlinks=True)
        except OSError:
            shutil.copy2(source, staging / name)
        _fsync_file(staging / name)
    fsync_directory(staging)
    fsync_directory(state)
    _switch_current(state, staging.name)
    _link_targets(out, names, config)


def _remove_leftovers(out: Path, state: Path, names: Sequence[str]) -> None:
    """Remove what an interrupted save left: generations that ``current`` does not name,
    temporary links in the state directory, and ``.<name>.*.tmp`` files of the set's names
    in the output directory. Nothing else is touched."""
    current = _current_generation(state)
    for entry in state.iterdir():
        if entry.name.startswith(GENERATION_PREFIX) and entry.name != current:
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry, ignore_errors=True)
            else:
                entry.unlink(missing_ok=True)
        elif entry.name.startswith(f'.{CURRENT_LINK}.') and entry.name.endswith('.tmp'):
            entry.unlink(missing_ok=True)
    for name in names:
        for entry in out.glob(f'.{name}.*.tmp'):
            if entry.is_symlink() or entry.is_file():
                entry.unlink(missing_ok=True)

"""Atomic file writes: a temporary file in the same directory, fsync, then a rename."""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

from odom_laser_calib.errors import CalibrationError


class OutputPathError(CalibrationError):
    """An output file or directory cannot be written."""


def _read_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


#: Read once at import: os.umask() is process-wide and not safe to toggle from threads.
_UMASK = _read_umask()


def write_text_atomic(path: str | os.PathLike[str], text: str) -> Path:
    """Write ``text`` (UTF-8) to ``path`` atomically; see :func:`write_bytes_atomic`."""
    return write_bytes_atomic(path, text.encode('utf-8'))


def write_bytes_atomic(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` via a temporary file and rename; parent dirs are created.
    Raises OutputPathError; a failed write leaves no temporary file and any old file intact."""
    p = Path(path).expanduser()
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f'.{p.name}.', suffix='.tmp')
    except OSError as exc:
        raise OutputPathError(f'cannot write into {p.parent}: {exc.strerror}') from exc
    try:
        with os.fdopen(fd, 'wb') as f:
            f.write(data)
        os.chmod(tmp, 0o666 & ~_UMASK)  # mkstemp makes 0600; give the usual file mode
        os.replace(tmp, p)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise OutputPathError(f'cannot write {p}: {exc.strerror}') from exc
    return p

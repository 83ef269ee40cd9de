"""Atomic file writes: a reader sees the old file or the new one, never half of either.

The text goes to a temporary file in the target's directory (so the final rename stays on one
file system), is flushed to disk, and is renamed over the target with :func:`os.replace`, which
is atomic on POSIX and Windows. On any failure the temporary file is removed and an existing
target is left untouched.
"""

from __future__ import annotations

import os
import secrets
import stat
from pathlib import Path

from handeye.errors import InputError

__all__ = ["atomic_write"]


def atomic_write(path: str | os.PathLike[str], text: str, *, executable: bool = False) -> None:
    """Write ``text`` (UTF-8, ``\\n`` line ends) to ``path`` atomically.

    A new file gets the permissions the process's umask gives any new file; an existing file
    keeps its permissions. ``executable`` adds the execute bit wherever the read bit is set (as
    ``chmod +x`` under the umask does).

    Raises
    ------
    InputError
        When the file cannot be written (missing directory, no permission, disk full); the
        message names the path and the reason.
    """
    target = Path(path)
    data = text.encode("utf-8")
    try:
        fd, temp = _create_temp(target)
    except OSError as exc:
        raise InputError(f"cannot write {path}: {exc.strerror or exc}") from exc
    try:
        with os.fdopen(fd, "wb") as stream:
            stream.write(data)
            stream.flush()
            os.fsync(stream.fileno())
        if target.exists():
            os.chmod(temp, stat.S_IMODE(target.stat().st_mode))
        if executable:
            mode = stat.S_IMODE(os.stat(temp).st_mode)
            os.chmod(temp, mode | ((mode & 0o444) >> 2))
        os.replace(temp, target)
    except BaseException as exc:
        Path(temp).unlink(missing_ok=True)
        if isinstance(exc, OSError):
            raise InputError(f"cannot write {path}: {exc.strerror or exc}") from exc
        raise
    _sync_directory(target.parent)


def _create_temp(target: Path) -> tuple[int, str]:
    """Create ``.<name>.<random>.tmp`` beside ``target``; mode 0o666 lets the umask apply."""
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)
    while True:
        temp = target.parent / f".{target.name}.{secrets.token_hex(4)}.tmp"
        try:
            return os.open(temp, flags, 0o666), str(temp)
        except FileExistsError:
            continue


def _sync_directory(directory: Path) -> None:
    """Make the rename durable (POSIX); directories cannot be opened on Windows."""
    if os.name != "posix":
        return
    fd = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)

"""Atomic file writes: a reader sees the old file or the new one, never half of either.

The text goes to a temporary file in the target's directory (so the final rename stays on one
file system), is flushed to disk, and is renamed over the target with :func:`os.replace`, which
is atomic on POSIX and Windows. On any failure the temporary file is removed and an existing
target is left untouched.

:func:`write_files` does the same for a set of files as one transaction: every file is staged
first, and only when all are staged are they renamed into place (with SIGINT and SIGTERM held
back during the renames), so a failure, Ctrl-C or a kill while staging leaves every old file as
it was and no temporary file behind.
"""

from __future__ import annotations

import os
import secrets
import signal
import stat
import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

from handeye.errors import InputError

__all__ = ["atomic_write", "write_files"]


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
    write_files([(path, text, executable)])


def write_files(files: Sequence[tuple[str | os.PathLike[str], str, bool]]) -> None:
    """Write every ``(path, text, executable)`` of ``files`` or none of them.

    Each text is staged in a temporary file beside its target and flushed to disk; then all are
    renamed into place, SIGINT and SIGTERM held back meanwhile. On any failure before the renames
    (a missing directory, no permission, a full disk, an interrupt) the staged files are removed
    and every target keeps its old content.

    Raises
    ------
    InputError
        When a file cannot be written; the message names the path and the reason.
    """
    staged: list[tuple[str, Path]] = []
    try:
        with _terminate_as_interrupt():
            for path, text, executable in files:
                _stage(Path(path), text, executable, staged)
            with _signals_held():
                while staged:
                    temp, target = staged[0]
                    try:
                        os.replace(temp, target)
                    except OSError as exc:
                        raise InputError(f"cannot write {target}: {exc.strerror or exc}") from exc
                    staged.pop(0)
    except BaseException:
        for temp, _ in staged:
            Path(temp).unlink(missing_ok=True)
        raise
    for directory in {Path(path).parent for path, _, _ in files}:
        _sync_directory(directory)


def _stage(target: Path, text: str, executable: bool, staged: list[tuple[str, Path]]) -> str:
    """Stage ``target`` in a temporary file, written and flushed, with the target's mode; the
    file is added to ``staged`` as soon as it exists (so an interrupt never orphans it)."""
    try:
        fd, temp = _create_temp(target)
    except OSError as exc:
        raise InputError(f"cannot write {target}: {exc.strerror or exc}") from exc
    staged.append((temp, target))
    try:
        with os.fdopen(fd, "wb") as stream:
            stream.write(text.encode("utf-8"))
            stream.flush()
            os.fsync(stream.fileno())
        if target.exists():
            os.chmod(temp, stat.S_IMODE(target.stat().st_mode))
        if executable:
            mode = stat.S_IMODE(os.stat(temp).st_mode)
            os.chmod(temp, mode | ((mode & 0o444) >> 2))
    except OSError as exc:
        raise InputError(f"cannot write {target}: {exc.strerror or exc}") from exc
    return temp


def _main_thread() -> bool:
    return threading.current_thread() is threading.main_thread()


@contextmanager
def _terminate_as_interrupt() -> Iterator[None]:
    """SIGTERM raises KeyboardInterrupt meanwhile (so staged files are cleaned up)."""
    if not _main_thread() or not hasattr(signal, "SIGTERM"):
        yield
        return

    def interrupt(signum: int, frame: object) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextmanager
def _signals_held() -> Iterator[None]:
    """SIGINT and SIGTERM are delivered only after the block (POSIX): the renames finish."""
    if not _main_thread() or not hasattr(signal, "pthread_sigmask"):
        yield
        return
    held = {signal.SIGINT, signal.SIGTERM}
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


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

"""Atomic file writes: a reader sees the old file or the complete new one, never a part.

The data go to a temporary file in the target's directory (same file system), are
flushed and ``fsync``-ed, and the temporary file then replaces the target with
:func:`os.replace` (atomic on POSIX and Windows). The directory is ``fsync``-ed
afterwards where the platform allows it. On any error the temporary file is removed
and the target is left as it was.
"""

from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

__all__ = ["atomic_open", "atomic_path", "atomic_write_bytes", "atomic_write_text"]


def _create_temp(target: Path, suffix: str = ".tmp") -> tuple[Path, int]:
    for _ in range(100):
        tmp = target.with_name(f".{target.name}.{secrets.token_hex(6)}{suffix}")
        try:
            # 0o666 filtered by the umask: the new file gets ordinary permissions.
            flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0)
            return tmp, os.open(tmp, flags, 0o666)
        except FileExistsError:
            continue
    raise FileExistsError(f"could not create a temporary file beside {target}")


def _fsync_dir(directory: Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:  # e.g. Windows cannot open directories
        return
    try:
        with contextlib.suppress(OSError):
            os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def _replacing(path: str | os.PathLike[str], suffix: str = ".tmp") -> Iterator[tuple[Path, int]]:
    """A new temporary file beside ``path`` (its path and open descriptor, which the
    block closes once it has written and ``fsync``-ed it); when the block ends without
    error the file takes an overwritten file's permissions and replaces ``path``, and
    the directory is ``fsync``-ed; on any error it is removed and ``path`` left as it was."""
    target = Path(path)
    if target.is_dir():
        raise IsADirectoryError(f"{target} is a directory")
    tmp, fd = _create_temp(target, suffix)
    try:
        yield tmp, fd
        if target.exists():  # an overwritten file keeps its permissions
            os.chmod(tmp, target.stat().st_mode & 0o777)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    _fsync_dir(target.parent)


@contextlib.contextmanager
def atomic_open(path: str | os.PathLike[str]) -> Iterator[BinaryIO]:
    """Open ``path`` for binary writing so that it appears only complete.

    Args:
        path: Target file; its directory must exist.

    Yields:
        A binary file object writing to a temporary file beside ``path``; when the
        ``with`` block ends without error it replaces ``path``. A new file gets the
        usual permissions (0o666 less the umask); an overwritten one keeps its own.
    """
    with _replacing(path) as (_, fd), os.fdopen(fd, "wb") as fh:
        yield fh
        fh.flush()
        os.fsync(fh.fileno())


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """A temporary file's path beside ``path``, for writers that take a file name (an
    encoder run as another program): when the ``with`` block ends without error, the
    file written there is ``fsync``-ed and replaces ``path`` as :func:`atomic_open`'s
    does (an overwritten file keeps its permissions); on any error it is removed and
    ``path`` is left as it was. The temporary name ends as ``path`` does (a writer may
    choose its format by it) and is unique to this call."""
    with _replacing(path, "".join(Path(path).suffixes[-1:]) or ".tmp") as (tmp, fd):
        os.close(fd)  # the writer opens the file by its name
        yield tmp
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def file_in_the_way(path: str | os.PathLike[str]) -> Path | None:
    """The nearest existing ancestor of ``path`` when it is a file, not a folder (nothing
    can then be written at ``path``), or ``None``."""
    for parent in Path(path).parents:
        if parent.exists():
            return None if parent.is_dir() else parent
    return None


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (see :func:`atomic_open`)."""
    with atomic_open(path) as fh:
        fh.write(data)


def atomic_write_text(path: str | os.PathLike[str], text: str, encoding: str = "utf-8") -> None:
    """Write ``text`` to ``path`` atomically (see :func:`atomic_open`)."""
    atomic_write_bytes(path, text.encode(encoding))

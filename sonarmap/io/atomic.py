"""Files that are either complete or absent, never half written; and opening inputs.

A file is written under a temporary name beside its target, synced, and renamed
over the target (then the directory is synced, so the rename itself survives a
crash).  :func:`open_input` opens a log with one clear error for each way that fails.
"""

from __future__ import annotations

import errno
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any

from sonarmap.errors import InputError, OutputError


def temporary_beside(path: Path) -> tuple[int, Path]:
    """A new temporary file in ``path``'s directory (descriptor and name), with the
    usual permissions (0666 less the umask; mkstemp's 0600 would outlive the rename)."""
    fd, temp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    umask = os.umask(0)
    os.umask(umask)
    os.fchmod(fd, 0o666 & ~umask)
    return fd, Path(temp)


def fsync_directory(directory: Path) -> None:
    """Make the renames and creations in ``directory`` durable."""
    handle = os.open(directory, os.O_RDONLY)
    try:
        os.fsync(handle)
    finally:
        os.close(handle)


def write_error(path: Path, err: OSError) -> OutputError:
    """The error for a failed write of ``path``: what failed, and for a full disk what to do."""
    if err.errno == errno.ENOSPC:
        return OutputError(f"{path}: writing failed: the disk is full (ENOSPC); what was written "
                           f"and flushed before stays readable; free some space, or write to "
                           f"another disk, and start again")
    return OutputError(f"{path}: writing failed: {err.strerror or err}")


def write_atomically(path: Path, write: Callable[[IO[bytes]], object]) -> None:
    """Write ``path`` through a synced temporary file in its directory, then rename it.

    An earlier file of the same name is replaced only once the new one is complete.
    """
    try:
        fd, temp = temporary_beside(path)
        try:
            with os.fdopen(fd, "wb") as handle:
                write(handle)
                handle.flush()
                os.fsync(handle.fileno())
            os.replace(temp, path)
            fsync_directory(path.parent)
        finally:
            temp.unlink(missing_ok=True)
    except OSError as err:
        raise OutputError(f"{path}: writing failed: {err.strerror or err}") from err


def open_input(path: Path, mode: str = "r", **options: Any) -> IO[Any]:
    """``path.open(mode, **options)``, or an :class:`InputError` saying why it cannot be read."""
    try:
        return path.open(mode, **options)
    except FileNotFoundError as err:
        raise InputError(f"{path}: no such file") from err
    except IsADirectoryError as err:
        raise InputError(f"{path}: is a directory, not a log file") from err
    except OSError as err:
        raise InputError(f"{path}: cannot read: {err.strerror}") from err

"""Replacing a directory's set of outputs as one step that a kill cannot leave half done.

Each file is complete before it is moved (written and fsynced in a staging
directory inside the output directory), but a set of files cannot be renamed at
once.  So the move is journalled:

1. the files are complete and fsynced in ``.sonarmap-staging-XXXX/``;
2. the journal ``.sonarmap-commit.json`` (the staging directory's name and the
   file names) is written beside them atomically and the directory synced: from
   here on the new set *is* the outputs, still partly in staging;
3. each file is renamed over its old version, and the directory synced;
4. the journal is removed, then the empty staging directory.

A run killed before step 2 leaves the previous outputs, plus its staging
directory (and perhaps a ``.sonarmap-commit.json.*.tmp``) that never reached
the commit.  Killed after it, the directory holds the journal, some files
already replaced and the others waiting in staging.  :func:`recover` puts
either right: it rolls a journalled commit forward (the staged files are
complete) and removes staging directories and journal temporaries nothing
refers to.  It runs whenever sonarmap opens the directory again for writing
(:class:`~sonarmap.io.export.StagedOutput`) or reading (:func:`recover_for_reading`).

While a run owns the directory it holds an exclusive ``flock`` on it (the
directory itself: no lock file to leave behind, and the kernel releases it when
the process dies), so recovery never touches a live run's staging directory
and two runs cannot write the same outputs at once.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import json
import os
import shutil
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from sonarmap.errors import InputError, OutputError
from sonarmap.io.atomic import fsync_directory, write_atomically

JOURNAL = ".sonarmap-commit.json"
STAGING_PREFIX = ".sonarmap-staging-"
_JOURNAL_TEMP_PREFIX = f".{JOURNAL}."  # write_atomically's temporaries of the journal
_JOURNAL_VERSION = 1


@dataclass(frozen=True)
class Recovery:
    """What :func:`recover` found and did: an empty one means the directory was clean."""

    completed: tuple[str, ...] = ()  # files moved into place from an interrupted commit
    removed: tuple[str, ...] = ()  # staging directories and journal temporaries of killed runs

    def __bool__(self) -> bool:
        return bool(self.completed or self.removed)

    def describe(self, directory: Path) -> str:
        """A sentence for the user."""
        parts = []
        if self.completed:
            parts.append(f"finished replacing the outputs that an interrupted run had begun "
                         f"({', '.join(self.completed)})")
        if self.removed:
            parts.append(f"removed what killed runs left unfinished ({', '.join(self.removed)})")
        return f"{directory}: " + "; ".join(parts)


class DirectoryLock:
    """An exclusive ``flock`` on ``directory`` for as long as the context lasts.

    Raises :class:`OutputError` (or ``busy_error``'s class) at once if another
    process holds it.
    """

    def __init__(self, directory: Path, busy_error: type[Exception] = OutputError) -> None:
        self.directory = directory
        self.busy_error = busy_error
        self._fd: int | None = None

    def __enter__(self) -> DirectoryLock:
        fd = os.open(self.directory, os.O_RDONLY | os.O_DIRECTORY)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as err:
            os.close(fd)
            if err.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
                raise self.busy_error(f"{self.directory}: another sonarmap run is writing its "
                                      f"outputs there; wait for it to end") from err
            raise
        self._fd = fd
        return self

    def __exit__(self, *exc: object) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing releases the lock
            self._fd = None


def commit(directory: Path, staging: Path, names: Sequence[str]) -> None:
    """Move the complete files ``names`` from ``staging`` into ``directory`` (steps 2-4 above).

    The caller holds the :class:`DirectoryLock`.  If this raises after the
    journal is written, the journal and staging directory stay for :func:`recover`.
    """
    try:
        for name in names:
            with open(staging / name, "rb") as handle:
                os.fsync(handle.fileno())
        fsync_directory(staging)
        document = {"version": _JOURNAL_VERSION, "staging": staging.name, "files": list(names)}
        text = json.dumps(document, indent=1) + "\n"
        write_atomically(directory / JOURNAL, lambda handle: handle.write(text.encode("utf-8")))
        fsync_directory(directory)
    except (OSError, OutputError) as err:
        with contextlib.suppress(OSError):  # no file has moved yet: the run fails, undone
            (directory / JOURNAL).unlink(missing_ok=True)
        raise OutputError(f"--out {directory}: could not prepare the outputs' move into place: "
                          f"{err}; the previous outputs are untouched") from err
    _roll_forward(directory, staging, names)


def journalled(directory: Path) -> bool:
    """Whether ``directory`` holds the journal of a commit not yet complete."""
    return (directory / JOURNAL).exists()


def recover(directory: Path) -> Recovery:
    """Complete an interrupted commit in ``directory`` and remove what killed runs left.

    The caller holds the :class:`DirectoryLock`.  A missing directory is clean.
    Raises :class:`OutputError` when the journal is damaged or the files cannot be moved.
    """
    if not directory.is_dir():
        return Recovery()
    completed: tuple[str, ...] = ()
    journal = directory / JOURNAL
    live: str | None = None
    if journal.exists():
        staging_name, names = _read_journal(journal)
        live = staging_name
        completed = tuple(name for name in names if (directory / staging_name / name).exists())
        _roll_forward(directory, directory / staging_name, names)
    removed = []
    try:
        for entry in sorted(directory.iterdir()):
            if entry.name.startswith(STAGING_PREFIX) and entry.is_dir() and entry.name != live:
                shutil.rmtree(entry)
                removed.append(entry.name)
            elif entry.name.startswith(_JOURNAL_TEMP_PREFIX) and entry.name.endswith(".tmp"):
                entry.unlink()
                removed.append(entry.name)
        if removed:
            fsync_directory(directory)
    except OSError as err:
        raise OutputError(f"{directory}: cannot remove what a killed run left: {err}") from err
    return Recovery(completed, tuple(removed))


def recover_for_reading(directory: str | Path) -> Recovery:
    """Before reading outputs from ``directory``: complete an interrupted commit, if any.

    Without a journal there is nothing to do (every file there is complete and
    of one run).  Raises :class:`InputError` while a run is committing there,
    or when the commit cannot be completed.
    """
    path = Path(directory)
    if not journalled(path):
        return Recovery()
    try:
        with DirectoryLock(path, busy_error=InputError):
            return recover(path)
    except OutputError as err:
        raise InputError(f"{path}: holds an interrupted replacement of its outputs that cannot "
                         f"be completed: {err}") from err
    except OSError as err:
        raise InputError(f"{path}: cannot complete the interrupted replacement of its "
                         f"outputs: {err.strerror}") from err


@contextlib.contextmanager
def owned(directory: Path) -> Iterator[Recovery]:
    """Hold ``directory``'s lock and yield what :func:`recover` did there first."""
    with DirectoryLock(directory):
        yield recover(directory)


def _roll_forward(directory: Path, staging: Path, names: Sequence[str]) -> None:
    """Steps 3-4; each can be repeated after a kill (a file already moved is left alone)."""
    try:
        for name in names:
            source = staging / name
            if source.exists():
                os.replace(source, directory / name)
            elif not (directory / name).exists():
                raise OutputError(f"{directory}: {JOURNAL} lists {name}, which is neither in "
                                  f"{staging.name} nor in place; remove {JOURNAL} and run again")
        fsync_directory(directory)
        (directory / JOURNAL).unlink(missing_ok=True)
        shutil.rmtree(staging, ignore_errors=True)
        fsync_directory(directory)
    except OSError as err:
        raise OutputError(f"--out {directory}: moving the outputs into place failed: {err}; the "
                          f"next sonarmap command on {directory} completes it") from err


def _read_journal(journal: Path) -> tuple[str, list[str]]:
    """The staging directory's name and the file names, checked to be plain names in place."""
    try:
        document = json.loads(journal.read_text(encoding="utf-8"))
        staging, names = document["staging"], document["files"]
        plain = [staging, *names] if isinstance(names, list) else [None]
        if (document.get("version") != _JOURNAL_VERSION or not staging.startswith(STAGING_PREFIX)
                or not all(isinstance(n, str) and n and n == Path(n).name and n not in (".", "..")
                           for n in plain)):
            raise ValueError("not a journal this version of sonarmap wrote")
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as err:
        raise OutputError(f"{journal}: damaged commit journal ({err}); look at the files and "
                          f"remove it by hand") from err
    return staging, names


__all__ = ["JOURNAL", "STAGING_PREFIX", "DirectoryLock", "Recovery", "commit", "journalled",
           "owned", "recover", "recover_for_reading"]

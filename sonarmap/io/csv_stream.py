"""A CSV log written as readings arrive, for a recorder: append, and make it durable on flush.

Unlike :class:`~sonarmap.io.csv_writer.CsvLogWriter` (all or nothing), this
writer writes into the target itself: every :meth:`CsvStreamWriter.flush`
makes what was written so far durable (fsync), so after a crash the log holds
every row up to the last flush, and at most one row is cut short (the CSV
reader's ``--skip-bad`` skips it).  The columns are the first reading's; rows
follow the contract as :mod:`sonarmap.io.csv_writer` writes them (shortest
round-tripping numbers, +inf as an empty range).
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import IO

from sonarmap.errors import OutputError
from sonarmap.io.atomic import write_error
from sonarmap.io.csv_log import MOUNT_COLUMNS, REQUIRED_COLUMNS, SCAN_COLUMN
from sonarmap.io.csv_writer import field_text

_ORDER = (*REQUIRED_COLUMNS, *MOUNT_COLUMNS, SCAN_COLUMN)


class CsvStreamWriter:
    """Context manager appending readings to a CSV log; see the module docstring."""

    def __init__(self, path: str | Path, *, overwrite: bool = False,
                 comments: Sequence[str] = ()) -> None:
        self.path = Path(path)
        self.overwrite = overwrite
        self.comments = tuple(comments)
        self.columns: tuple[str, ...] | None = None
        self.rows = 0
        self._handle: IO[str] | None = None

    def __enter__(self) -> CsvStreamWriter:
        if self.path.is_dir():
            raise OutputError(f"{self.path}: is a directory, not a log file")
        if not self.path.parent.is_dir():
            raise OutputError(f"{self.path}: directory {self.path.parent} does not exist")
        try:
            self._handle = self.path.open("w" if self.overwrite else "x", encoding="utf-8",
                                          newline="\n")
        except FileExistsError as err:
            raise OutputError(f"{self.path}: exists; pass --overwrite to replace it") from err
        except OSError as err:
            raise OutputError(f"{self.path}: cannot write there: {err.strerror}") from err
        for comment in self.comments:
            self.comment(comment)
        return self

    def comment(self, text: str) -> None:
        """A ``# ...`` line (one per line of ``text``)."""
        handle = self._open_handle()
        try:
            for line in text.splitlines() or [""]:
                handle.write(f"# {line}\n")
        except OSError as err:
            raise write_error(self.path, err) from err

    def write_reading(self, reading: Mapping[str, float | int]) -> None:
        """Append one reading (the CSV contract's fields by name); the first fixes the columns."""
        handle = self._open_handle()
        if self.columns is None:
            self.columns = tuple(name for name in _ORDER if name in reading)
            handle.write(",".join(self.columns) + "\n")
        elif set(reading) != set(self.columns):
            raise ValueError(f"fields {sorted(reading)} differ from the log's {list(self.columns)}")
        try:  # a full buffer is written out here
            handle.write(",".join(field_text(name, reading[name]) for name in self.columns) + "\n")
        except OSError as err:
            raise write_error(self.path, err) from err
        self.rows += 1

    def flush(self) -> None:
        """Make everything written so far durable."""
        handle = self._open_handle()
        try:
            handle.flush()
            os.fsync(handle.fileno())
        except OSError as err:
            raise write_error(self.path, err) from err

    def _open_handle(self) -> IO[str]:
        assert self._handle is not None, "use CsvStreamWriter as a context manager"
        return self._handle

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 trace: TracebackType | None) -> None:
        handle = self._open_handle()
        try:
            self.flush()
        finally:
            handle.close()


__all__ = ["CsvStreamWriter"]

"""Writing a :class:`SonarLog` in the CSV contract that :mod:`sonarmap.io.csv_log` reads.

The file appears all at once: rows go to a temporary file in the target's
directory, which is flushed, synced and renamed over the target only when the
writer closes without an error (a failed or interrupted run leaves no partial
log, and an earlier log intact).  Ranges follow REP 117: +inf (no echo) is an
empty field, -inf and NaN are written as ``-inf`` and ``nan``.  Numbers are
written in the shortest form that reads back to the same float.

>>> with CsvLogWriter("run.csv", comments=["from the simulator"]) as writer:  # doctest: +SKIP
...     writer.write(log)
"""

from __future__ import annotations

import math
import os
from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import IO

import numpy as np
import numpy.typing as npt

from sonarmap.errors import OutputError
from sonarmap.io.atomic import fsync_directory, temporary_beside
from sonarmap.io.csv_log import MOUNT_COLUMNS, REQUIRED_COLUMNS, SCAN_COLUMN
from sonarmap.readings import SonarLog


class CsvLogWriter:
    """Context manager writing one CSV log atomically; see the module docstring.

    Parameters
    ----------
    path
        The log to write.  Its directory must exist.
    overwrite
        Replace an existing file; without it an existing file is an :class:`OutputError`.
    comments
        Lines written as ``# ...`` comments above the header.
    """

    def __init__(self, path: str | Path, *, overwrite: bool = False,
                 comments: Sequence[str] = ()) -> None:
        self.path = Path(path)
        self.overwrite = overwrite
        self.comments = tuple(comments)
        self.columns: tuple[str, ...] | None = None
        self.rows = 0
        self._handle: IO[str] | None = None
        self._temp: Path | None = None

    def __enter__(self) -> CsvLogWriter:
        self._refuse_overwrite()
        directory = self.path.parent
        if not directory.is_dir():
            raise OutputError(f"{self.path}: directory {directory} does not exist")
        try:
            fd, self._temp = temporary_beside(self.path)
        except OSError as err:
            raise OutputError(f"{self.path}: cannot write there: {err.strerror}") from err
        self._handle = os.fdopen(fd, "w", encoding="utf-8", newline="\n")
        for comment in self.comments:
            for line in comment.splitlines() or [""]:
                self._handle.write(f"# {line}\n")
        return self

    def write(self, log: SonarLog) -> None:
        """Append every reading of ``log``; every log written must have the same columns."""
        assert self._handle is not None, "use CsvLogWriter as a context manager"
        columns = list(REQUIRED_COLUMNS)
        values: list[list[str]] = [_numbers(log.time_s), _numbers(log.robot_x_m),
                                   _numbers(log.robot_y_m), _numbers(log.robot_theta_rad),
                                   [str(k) for k in log.sensor.tolist()],
                                   [_range_text(r) for r in log.range_m.tolist()]]
        if log.mount_x_m is not None and log.mount_y_m is not None and log.mount_yaw_rad is not None:
            columns += MOUNT_COLUMNS
            values += [_numbers(log.mount_x_m), _numbers(log.mount_y_m), _numbers(log.mount_yaw_rad)]
        if log.scan is not None:
            columns.append(SCAN_COLUMN)
            values.append([str(k) for k in log.scan.tolist()])
        if self.columns is None:
            self.columns = tuple(columns)
            self._handle.write(",".join(columns) + "\n")
        elif self.columns != tuple(columns):
            raise ValueError(f"columns {columns} differ from the log's {list(self.columns)}")
        self._handle.writelines(",".join(row) + "\n" for row in zip(*values, strict=True))
        self.rows += len(log)

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 trace: TracebackType | None) -> None:
        assert self._handle is not None and self._temp is not None
        try:
            if kind is None:
                self._commit(self._handle, self._temp)
        finally:
            if not self._handle.closed:
                self._handle.close()
            self._temp.unlink(missing_ok=True)

    def _commit(self, handle: IO[str], temp: Path) -> None:
        if self.columns is None:
            raise OutputError(f"{self.path}: no log was written (a log needs a header row)")
        try:
            handle.flush()
            os.fsync(handle.fileno())
            handle.close()
            self._refuse_overwrite()
            os.replace(temp, self.path)
            fsync_directory(self.path.parent)
        except OSError as err:
            raise OutputError(f"{self.path}: writing failed: {err}") from err

    def _refuse_overwrite(self) -> None:
        if self.path.is_dir():
            raise OutputError(f"{self.path}: is a directory, not a log file")
        if self.path.exists() and not self.overwrite:
            raise OutputError(f"{self.path}: exists; pass --overwrite to replace it")


def write_csv_log(path: str | Path, log: SonarLog, *, overwrite: bool = False,
                  comments: Sequence[str] = ()) -> Path:
    """Write ``log`` to ``path`` atomically (see :class:`CsvLogWriter`); returns the path."""
    with CsvLogWriter(path, overwrite=overwrite, comments=comments) as writer:
        writer.write(log)
    return writer.path


def _numbers(values: npt.NDArray[np.float64]) -> list[str]:
    return [repr(float(v)) for v in values.tolist()]


def _range_text(value: float) -> str:
    if value == math.inf:
        return ""
    return "nan" if math.isnan(value) else repr(value)


def field_text(name: str, value: float | int) -> str:
    """One field of the CSV contract as this writer writes it (see the module docstring)."""
    if name in ("sensor", SCAN_COLUMN):
        return str(int(value))
    if name == "range":
        return _range_text(float(value))
    return repr(float(value))


__all__ = ["CsvLogWriter", "field_text", "write_csv_log"]

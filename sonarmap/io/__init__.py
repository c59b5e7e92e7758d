"""Reading logs and writing maps.  Log readers and writers are chosen by file suffix.

A reader yields a log in chunks of consecutive readings (each a :class:`SonarLog`
with the accounting of its part), so a log of any length is read with bounded
memory; :func:`read_log` joins them.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Protocol

from sonarmap.config import Config
from sonarmap.errors import InputError
from sonarmap.io.csv_log import LogOptions, iter_csv_log
from sonarmap.io.csv_writer import write_csv_log
from sonarmap.io.mcap_log import iter_mcap_log
from sonarmap.io.native_mcap import write_native_mcap
from sonarmap.readings import SonarLog, concat_logs

LogReader = Callable[[Path, LogOptions, int], Iterator[SonarLog]]
"""``reader(path, options, chunk_readings)``: the log's readings, about that many a chunk."""

CHUNK_READINGS = 100_000


class LogWriter(Protocol):
    """Writes a whole log atomically; an existing file only with ``overwrite``."""

    def __call__(self, path: str | Path, log: SonarLog, *, overwrite: bool = False) -> Path: ...


LOG_READERS: dict[str, LogReader] = {
    ".csv": iter_csv_log,
    ".mcap": iter_mcap_log,
}
LOG_WRITERS: dict[str, LogWriter] = {
    ".csv": write_csv_log,
    ".mcap": write_native_mcap,
}


def log_options(config: Config, *, skip_bad: bool = False) -> LogOptions:
    """How to read logs under ``config``."""
    return LogOptions(config.sensors.count, config.input.allow_unknown_columns, skip_bad,
                      sensors=config.sensors, ros=config.ros)


def iter_log(path: str | Path, options: LogOptions, chunk_readings: int = CHUNK_READINGS
             ) -> Iterator[SonarLog]:
    """Read one log in chunks with the reader registered for its suffix."""
    path = Path(path)
    reader = LOG_READERS.get(path.suffix.lower())
    if reader is None:
        known = ", ".join(sorted(LOG_READERS))
        raise InputError(f"{path}: unknown log format {path.suffix or '(no suffix)'!r}; "
                         f"sonarmap reads {known}")
    return reader(path, options, chunk_readings)


def read_log(path: str | Path, options: LogOptions) -> SonarLog:
    """Read one whole log with the reader registered for its suffix."""
    return concat_logs(list(iter_log(path, options)))


__all__ = ["CHUNK_READINGS", "LOG_READERS", "LOG_WRITERS", "LogOptions", "iter_log", "log_options",
           "read_log"]

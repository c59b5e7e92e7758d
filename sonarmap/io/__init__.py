"""Reading logs and writing maps.  Log readers and writers are chosen by file suffix."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Protocol

from sonarmap.config import Config
from sonarmap.errors import InputError
from sonarmap.io.csv_log import LogOptions, read_csv_log
from sonarmap.io.csv_writer import write_csv_log
from sonarmap.io.mcap_log import read_mcap_log
from sonarmap.io.native_mcap import write_native_mcap
from sonarmap.readings import SonarLog

LogReader = Callable[[Path, LogOptions], SonarLog]


class LogWriter(Protocol):
    """Writes a whole log atomically; an existing file only with ``overwrite``."""

    def __call__(self, path: str | Path, log: SonarLog, *, overwrite: bool = False) -> Path: ...


LOG_READERS: dict[str, LogReader] = {
    ".csv": read_csv_log,
    ".mcap": read_mcap_log,
}
LOG_WRITERS: dict[str, LogWriter] = {
    ".csv": write_csv_log,
    ".mcap": write_native_mcap,
}


def log_options(config: Config, *, skip_bad: bool = False) -> LogOptions:
    """How to read logs under ``config``."""
    return LogOptions(config.sensors.count, config.input.allow_unknown_columns, skip_bad,
                      sensors=config.sensors, ros=config.ros)


def read_log(path: str | Path, options: LogOptions) -> SonarLog:
    """Read one log with the reader registered for its suffix."""
    path = Path(path)
    reader = LOG_READERS.get(path.suffix.lower())
    if reader is None:
        known = ", ".join(sorted(LOG_READERS))
        raise InputError(f"{path}: unknown log format {path.suffix or '(no suffix)'!r}; "
                         f"sonarmap reads {known}")
    return reader(path, options)


__all__ = ["LOG_READERS", "LOG_WRITERS", "LogOptions", "log_options", "read_log"]

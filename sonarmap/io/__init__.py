"""Reading logs and writing maps.  Log readers are chosen by file suffix."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from sonarmap.errors import InputError
from sonarmap.io.csv_log import LogOptions, read_csv_log
from sonarmap.readings import SonarLog

LogReader = Callable[[Path, LogOptions], SonarLog]

LOG_READERS: dict[str, LogReader] = {
    ".csv": read_csv_log,
}


def read_log(path: str | Path, options: LogOptions) -> SonarLog:
    """Read one log with the reader registered for its suffix."""
    path = Path(path)
    reader = LOG_READERS.get(path.suffix.lower())
    if reader is None:
        known = ", ".join(sorted(LOG_READERS))
        raise InputError(f"{path}: unknown log format {path.suffix or '(no suffix)'!r}; "
                         f"sonarmap reads {known}")
    return reader(path, options)


__all__ = ["LOG_READERS", "LogOptions", "read_log"]

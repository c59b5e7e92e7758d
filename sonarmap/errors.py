"""The errors sonarmap raises.  The CLI turns each into a message and an exit code."""

from __future__ import annotations


class SonarmapError(Exception):
    """Raised for any failure sonarmap can explain to its user (the root of the others)."""


class ConfigError(SonarmapError):
    """Raised when a configuration file or ``--set`` override is invalid.

    The message names the source (file and line, or the ``--set`` text), the key,
    what was expected and, where it helps, the valid choices.
    """

    def __init__(self, source: str, key: str, problem: str) -> None:
        self.source = source
        self.key = key
        self.problem = problem
        where = f"{source}: " if source else ""
        super().__init__(f"{where}{key}: {problem}" if key else f"{where}{problem}")


class LogFormatError(SonarmapError):
    """Raised when a log row cannot be read; names the file, line, column and value."""

    def __init__(
        self, path: str, line: int, problem: str, column: str | None = None, value: str | None = None
    ) -> None:
        self.path = path
        self.line = line
        self.column = column
        self.value = value
        self.problem = problem
        where = f"{path}:{line}" if line else path
        if column is not None:
            where += f": column '{column}'"
            if value is not None:
                where += f" = {value!r}"
        super().__init__(f"{where}: {problem}")


class InputError(SonarmapError):
    """Raised when an input as a whole is unusable: missing, unreadable, empty or unsupported."""


class OutputError(SonarmapError):
    """Raised when the output directory cannot be created or written, or would be overwritten."""


class ClusterError(SonarmapError):
    """Raised when a Dask cluster cannot do the work: Dask missing, no scheduler at the
    address, no workers, or a worker lost during the run."""

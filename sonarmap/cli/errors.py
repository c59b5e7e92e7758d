"""The CLI's error boundary: library errors become one-line messages and exit codes.

Exit codes: 0 success; 1 bad input data or an unwritable output; 2 bad usage
(click's own code: unknown options, and invalid configuration keys or values).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import ParamSpec, TypeVar

import click

from sonarmap.errors import ConfigError, SonarmapError

P = ParamSpec("P")
R = TypeVar("R")

EXIT_BAD_INPUT = 1
EXIT_USAGE = 2


class CommandError(click.ClickException):
    """A sonarmap error as click prints it: ``Error: <message>``."""

    def __init__(self, message: str, exit_code: int) -> None:
        super().__init__(message)
        self.exit_code = exit_code


def reports_errors(command: Callable[P, R]) -> Callable[P, R]:
    """Turn :class:`SonarmapError` raised by ``command`` into a :class:`CommandError`."""

    @functools.wraps(command)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        try:
            return command(*args, **kwargs)
        except ConfigError as err:
            raise CommandError(str(err), EXIT_USAGE) from err
        except SonarmapError as err:
            raise CommandError(str(err), EXIT_BAD_INPUT) from err

    return wrapper

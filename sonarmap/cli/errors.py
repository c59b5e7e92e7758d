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


class BadInput(click.ClickException):
    """Bad input data, or an output that cannot be written: ``Error: <message>``, exit 1."""

    exit_code = EXIT_BAD_INPUT


class BadUsage(click.ClickException):
    """An invalid configuration: ``Error: <message>``, exit 2 like click's own usage errors."""

    exit_code = EXIT_USAGE


def reports_errors(command: Callable[P, R]) -> Callable[P, R]:
    """Turn :class:`SonarmapError` raised by ``command`` into :class:`BadUsage` or :class:`BadInput`."""

    @functools.wraps(command)
    def wrapper(*args: P.args, **kwargs: P.kwargs) -> R:
        try:
            return command(*args, **kwargs)
        except ConfigError as err:
            raise BadUsage(str(err)) from err
        except SonarmapError as err:
            raise BadInput(str(err)) from err

    return wrapper

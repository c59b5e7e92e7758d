"""Options shared by several commands."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any, TypeVar

import click

F = TypeVar("F", bound=Callable[..., Any])

config_option = click.option(
    "--config", "-c", "config_path", type=click.Path(dir_okay=False, path_type=Path),
    help="YAML configuration (see configs/); keys it omits keep the defaults, which are "
         "configs/default.yaml.",
)
set_option = click.option(
    "--set", "-s", "overrides", multiple=True, metavar="KEY=VALUE",
    help="Override one config key, e.g. --set grid.resolution_m=0.05 (repeatable; the value "
         "is YAML).  `sonarmap config show` lists every key.",
)


thresholds_option = click.option(
    "--thresholds", "thresholds_path", type=click.Path(dir_okay=False, path_type=Path),
    help="Doorway thresholds from `sonarmap detect-doors train` (a doorway: section), applied "
         "over --config and under --set.",
)


def config_options(command: F) -> F:
    """--config, --thresholds and --set."""
    return config_option(thresholds_option(set_option(command)))

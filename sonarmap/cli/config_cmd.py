"""``sonarmap config``: inspect configurations."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import click

from sonarmap.cli.errors import reports_errors
from sonarmap.cli.options import config_options
from sonarmap.config import config_to_yaml, load_config


@click.group("config")
def config_group() -> None:
    """Inspect configurations."""


@config_group.command("show")
@config_options
@reports_errors
def show_command(config_path: Path | None, thresholds_path: Path | None,
                 overrides: Sequence[str]) -> None:
    """Print the effective configuration as YAML, every key with its meaning.

    Without --config this is the built-in default (configs/default.yaml); the
    output is itself a valid config file.
    """
    click.echo(config_to_yaml(load_config(config_path, overrides, thresholds_path)), nl=False)

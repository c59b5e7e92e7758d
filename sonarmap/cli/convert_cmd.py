"""``sonarmap convert``: a log from one format to another (CSV contract, native MCAP)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import click

from sonarmap.cli.errors import reports_errors
from sonarmap.cli.options import config_options
from sonarmap.config import load_config
from sonarmap.io import LOG_WRITERS, log_options, read_log


@click.command("convert")
@click.argument("source", metavar="IN", type=click.Path(readable=False, path_type=Path))
@click.argument("target", metavar="OUT", type=click.Path(readable=False, path_type=Path))
@config_options
@click.option("--skip-bad", is_flag=True, help="Skip malformed readings instead of stopping.")
@click.option("--overwrite", is_flag=True, help="Replace OUT if it exists.")
@reports_errors
def convert_command(source: Path, target: Path, config_path: Path | None,
                    thresholds_path: Path | None, overrides: Sequence[str], skip_bad: bool,
                    overwrite: bool) -> None:
    """Convert the log IN to OUT, the format chosen by OUT's suffix.

    \b
    IN:  .csv (the CSV log contract, see `sonarmap fuse --help`), or .mcap
         (a sonarmap recording, or a ROS 2 recording of sensor_msgs/msg/Range
         with a pose source; see `sonarmap info IN`).
    OUT: .csv, or .mcap (sonarmap's native recording: one JSON message a
         reading on /sonarmap/readings, with the CSV contract's fields).
    CSV -> MCAP -> CSV gives back the same values.  From a ROS 2 recording the
    poses are interpolated to each reading and the mounts resolved (tf_static
    or the configured ring); per-transducer field of view and range limits
    have no CSV column and are not carried over.  OUT is written completely or
    not at all.

    \b
    Exit status: 0 done; 1 bad log or unwritable OUT; 2 bad usage or config.
    """
    config = load_config(config_path, overrides, thresholds_path)
    writer = LOG_WRITERS.get(target.suffix.lower())
    if writer is None:
        raise click.BadParameter(f"{target}: unknown log format {target.suffix or '(no suffix)'!r};"
                                 f" sonarmap writes {', '.join(sorted(LOG_WRITERS))}",
                                 param_hint="OUT")
    log = read_log(source, log_options(config, skip_bad=skip_bad))
    writer(target, log, overwrite=overwrite)
    for warning in log.warnings:
        click.echo(f"warning: {warning}", err=True)
    skipped = ", ".join(f"{reason} {count:,}" for reason, count in sorted(log.skipped.items()))
    click.echo(f"wrote {target}: {len(log):,} readings" + (f" (skipped: {skipped})" if skipped else ""),
               err=True)

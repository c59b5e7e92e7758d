"""``sonarmap info``: what a log holds, without fusing it."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import click

from sonarmap.cli.errors import reports_errors
from sonarmap.cli.options import config_options
from sonarmap.config import load_config
from sonarmap.errors import InputError
from sonarmap.io import log_options
from sonarmap.io.log_info import LogInfo, log_info


@click.command("info")
@click.argument("logs", nargs=-1, required=True, type=click.Path(readable=False, path_type=Path))
@config_options
@click.option("--skip-bad", is_flag=True,
              help="Count malformed rows, messages and damaged chunks instead of stopping.")
@reports_errors
def info_command(logs: Sequence[Path], config_path: Path | None, thresholds_path: Path | None,
                 overrides: Sequence[str], skip_bad: bool) -> None:
    """Describe LOGS as `fuse` would read them, without fusing.

    \b
    For an MCAP recording: every topic with its schema, encodings and message
    count, and the span of log times; for any log: the readings and their time
    span, the pose source (ROS 2: Odometry, /tf or PoseStamped, chosen by the
    ros.* config keys), each transducer with its readings and where its mount
    comes from (/tf_static, the configured ring, or the log's own columns),
    what would be skipped and why.

    \b
    Exit status: 0 every log described and usable; 1 a log is missing,
    unreadable, or holds no usable readings (still described); 2 bad usage or
    config.
    """
    config = load_config(config_path, overrides, thresholds_path)
    options = log_options(config, skip_bad=skip_bad)
    unusable = []
    for path in logs:
        info = log_info(path, options)
        click.echo(describe(info), nl=False)
        if info.error is not None:
            unusable.append(info.error)
    if unusable:
        raise InputError(unusable[0] if len(unusable) == 1
                         else f"{len(unusable)} logs hold no usable readings; the first: {unusable[0]}")


def describe(info: LogInfo) -> str:
    """The text `sonarmap info` prints for one log."""
    lines = [f"{info.path}: {info.kind}"]
    if info.log_time_ns is not None:
        start, end = info.log_time_ns
        lines.append(f"  log time: {start / 1e9:.9f} s to {end / 1e9:.9f} s "
                     f"({(end - start) / 1e9:.3f} s)")
    if info.topics:
        width = max(len(t.topic) for t in info.topics)
        schema_width = max(len(t.schema) for t in info.topics)
        lines.append(f"  topics ({len(info.topics)}):")
        lines.extend(f"    {t.topic:<{width}}  {t.schema:<{schema_width}}  {t.encoding:<13} "
                     f"{t.messages:>9,}" for t in info.topics)
    if info.time_s is not None:
        start_s, end_s = info.time_s
        lines.append(f"  readings: {info.readings:,}, {start_s:.3f} s to {end_s:.3f} s "
                     f"({end_s - start_s:.3f} s)")
    if info.pose is not None:
        lines.append(f"  pose: {info.pose}")
    if info.transducers:
        lines.append(f"  transducers ({len(info.transducers)}):")
        lines.extend(f"    {t.sensor:>4}  {t.readings:>8,} readings  {t.mount}"
                     for t in info.transducers)
    if info.skipped:
        lines.append("  skipped: " + ", ".join(f"{k} {v:,}" for k, v in info.skipped.items()))
    if info.ignored_messages:
        lines.append("  not used: " + ", ".join(f"{name} {count:,}"
                                                for name, count in info.ignored_messages.items()))
    lines.extend(f"  problem: {p}" for p in info.problems[:3])
    lines.extend(f"  warning: {w}" for w in info.warnings)
    if info.error is not None:
        lines.append(f"  unusable: {info.error}")
    return "\n".join(lines) + "\n"

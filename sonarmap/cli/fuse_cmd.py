"""``sonarmap fuse``: logs in, maps out."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import click

from sonarmap.cli.errors import reports_errors
from sonarmap.cli.options import config_options
from sonarmap.config import load_config
from sonarmap.fuse import FuseResult, Progress, fuse
from sonarmap.integrate import default_jobs
from sonarmap.io.export import OUTPUT_FILES, StagedOutput


@click.command("fuse")
# Paths are checked by the library, so that a missing or unreadable log and an
# unusable --out are input errors (exit 1) with one message, not click usage errors.
@click.argument("logs", nargs=-1, required=True, type=click.Path(readable=False, path_type=Path))
@click.option("--out", "-o", "out_dir", required=True, type=click.Path(readable=False),
              help="Directory for the outputs (created if missing).")
@config_options
@click.option("--skip-bad", is_flag=True,
              help="Skip malformed rows, counting them in summary.json, instead of stopping.")
@click.option("--jobs", "-j", type=click.IntRange(min=1), default=default_jobs, show_default="all cores",
              help="Threads sharing the kernel's work; the map is the same whatever their number.")
@click.option("--overwrite", is_flag=True, help="Replace the outputs of an earlier run in --out.")
@click.option("--quiet", "-q", is_flag=True, help="No progress bar and no report on stderr.")
@reports_errors
def fuse_command(logs: Sequence[Path], out_dir: str, config_path: Path | None,
                 thresholds_path: Path | None, overrides: Sequence[str], skip_bad: bool,
                 jobs: int, overwrite: bool, quiet: bool) -> None:
    """Fuse sonar LOGS into one certainty grid and write the maps to --out.

    \b
    LOGS are .mcap recordings (sonarmap's own, or ROS 2: sensor_msgs/msg/Range
    with Odometry, /tf or PoseStamped poses and /tf_static mounts; see
    `sonarmap info LOG`) or CSV files, one reading a row, with a header naming
    the columns:
      time,x,y,theta,sensor,range
    time in s (non-decreasing); x, y robot position in the world frame, m;
    theta robot heading, rad, counter-clockwise from +x (REP 103); sensor the
    transducer index; range in m: empty or inf = no echo, -inf = too close,
    nan = error (REP 117).  Optional columns: sensor_x,sensor_y,sensor_yaw (the
    transducer's mount on the robot, overriding the configured ring) and scan.
    Lines starting with # are comments.  Logs are fused in the order given.
    A recording cut short (a crashed recorder) is read up to its last complete
    message, with a warning.

    \b
    Outputs in --out (all or none: a failed run writes nothing):
      map.png          labels: white empty, grey unknown, black occupied; robot path
      probability.png  P(Oc) (Bayes) or (1 + p_O - p_E)/2 (addition) as grey
      preview.png      the labels at most 2048 px a side (a block occupied if
                       any of its cells is, else the commoner of empty/unknown)
      map.pgm, map.yaml  ROS map_server (nav2) trinary map
      grid.npz         raw grids (float32), labels (int8 -1/0/100), origin, config
      map.mcap         for Foxglove: /map (nav_msgs/OccupancyGrid, latched),
                       /map_grid (foxglove.Grid), /path, /beams (each reading's
                       sector at its time), /doorways (foxglove.SceneUpdate)
      summary.json     readings read/used/skipped by reason, grid, timings

    \b
    Exit status: 0 done; 1 bad log or unwritable --out; 2 bad usage or config.
    """
    config = load_config(config_path, overrides, thresholds_path)
    with StagedOutput(out_dir, overwrite=overwrite) as staged:
        if staged.recovery and not quiet:
            click.echo(f"note: {staged.recovery.describe(staged.out_dir)}", err=True)
        with _progress_bar(enabled=not quiet) as progress:
            result = fuse(logs, config, skip_bad=skip_bad, progress=progress, jobs=jobs,
                          beam_sink=staged.beam_sink())
        staged.write(result)
    if not quiet:
        _report(result, out_dir)
    click.echo(f"map: {staged.path_of('map.png')}")


@contextlib.contextmanager
def _progress_bar(enabled: bool) -> Iterator[Progress | None]:
    """click's progress bar on stderr, when stderr is a terminal."""
    if not enabled or not sys.stderr.isatty():
        yield None
        return
    bars: list[Any] = []

    def progress(done: int, total: int) -> None:
        if not bars:
            bars.append(click.progressbar(length=total, label="fusing readings", file=sys.stderr))
            bars[0].__enter__()
        bars[0].update(done - bars[0].pos)

    try:
        yield progress
    finally:
        if bars:
            bars[0].__exit__(None, None, None)


def _report(result: FuseResult, out_dir: str) -> None:
    summary = result.summary
    readings = summary["readings"]
    skipped = readings["skipped"]
    why = ", ".join(f"{reason} {count:,}" for reason, count in skipped.items())
    grid = summary["grid"]
    click.echo(
        f"fused {readings['used']:,} of {readings['read']:,} readings"
        + (f" (skipped: {why})" if why else "")
        + f" into {grid['width']} x {grid['height']} cells of {grid['resolution_m']:g} m"
        + f" in {summary['kernel_seconds']:.2f} s",
        err=True,
    )
    for warning in summary["warnings"]:
        click.echo(f"warning: {warning}", err=True)
    if summary["ignored_messages"]:
        kinds = ", ".join(f"{name} {count:,}" for name, count in summary["ignored_messages"].items())
        click.echo(f"ignored messages that are not sonar readings or poses: {kinds}", err=True)
    for problem in summary["problems"][:3]:
        click.echo(f"skipped: {problem}", err=True)
    click.echo(f"wrote {out_dir}: {' '.join(OUTPUT_FILES)}", err=True)

"""``sonarmap fuse``: logs in, maps out."""

from __future__ import annotations

import contextlib
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from sonarmap.cli.errors import reports_errors
from sonarmap.cli.options import config_options
from sonarmap.cluster import INSTALL_HINT, LOCAL, ClusterIntegration, dask_client
from sonarmap.config import Config, load_config
from sonarmap.each import EACH_INDEX, fuse_each
from sonarmap.errors import InputError
from sonarmap.fuse import FuseResult, Progress, fuse
from sonarmap.integrate import default_jobs
from sonarmap.io.export import OUTPUT_FILES, StagedOutput

if TYPE_CHECKING:
    from distributed import Client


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
              help="Threads sharing the kernel's work (the map is the same whatever their number); "
                   "with --each, logs fused at once; with --scheduler local, worker processes.")
@click.option("--scheduler", metavar="ADDRESS",
              help="Fuse on the Dask cluster whose scheduler is at ADDRESS (tcp://HOST:PORT), or on "
                   "a LocalCluster of --jobs processes with 'local'; the map is the same.  Needs "
                   f"{INSTALL_HINT}.")
@click.option("--each", is_flag=True,
              help=f"One map per log, each in --out/NAME/ (NAME: the log's stem), indexed in "
                   f"--out/{EACH_INDEX}; a log that fails does not stop the others.")
@click.option("--overwrite", is_flag=True, help="Replace the outputs of an earlier run in --out.")
@click.option("--quiet", "-q", is_flag=True, help="No progress bar and no report on stderr.")
@reports_errors
def fuse_command(logs: Sequence[Path], out_dir: str, config_path: Path | None,
                 thresholds_path: Path | None, overrides: Sequence[str], skip_bad: bool,
                 jobs: int, scheduler: str | None, each: bool, overwrite: bool, quiet: bool) -> None:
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
    Many logs, many machines:
      --each           one map per log, independently: --out/NAME/ holds that
                       log's outputs (all or none), NAME its stem (logs sharing
                       a stem: the file name, then -1, -2, ...); --out/each.json
                       lists every log's directory, status ("ok" or "failed"
                       with the error) and counts.  Up to --jobs logs at once,
                       in processes of their own.  Exit 1 if any log failed
                       (the others' maps are written).
      --scheduler ADDRESS  run on a Dask cluster (`dask scheduler`, `dask worker
                       ADDRESS`); `--scheduler local` starts one here with
                       --jobs worker processes.  Without --each the client reads
                       the logs and the workers fuse bands of grid rows: the map
                       is the one of a single process, bit for bit.  With
                       --each every log is one task, and the workers must see
                       the logs and --out at the same paths.

    \b
    Exit status: 0 done; 1 bad log, unwritable --out, a failed --each log or an
    unusable Dask cluster; 2 bad usage or config.
    """
    config = load_config(config_path, overrides, thresholds_path)
    if scheduler not in (None, LOCAL) and _given("jobs"):
        raise click.UsageError("--jobs sets the workers of --scheduler local; a remote cluster "
                               "has its own (drop --jobs)")
    with _cluster(scheduler, jobs) as client:
        if each:
            _fuse_each(logs, out_dir, config, skip_bad=skip_bad, overwrite=overwrite, jobs=jobs,
                       client=client, quiet=quiet)
            return
        integration = None if client is None else ClusterIntegration.on(client)
        with StagedOutput(out_dir, overwrite=overwrite) as staged:
            if staged.recovery and not quiet:
                click.echo(f"note: {staged.recovery.describe(staged.out_dir)}", err=True)
            with _progress_bar(enabled=not quiet) as progress:
                result = fuse(logs, config, skip_bad=skip_bad, progress=progress, jobs=jobs,
                              beam_sink=staged.beam_sink(), integration=integration)
            staged.write(result)
    if not quiet:
        _report(result, out_dir)
    click.echo(f"map: {staged.path_of('map.png')}")


def _given(parameter: str) -> bool:
    source = click.get_current_context().get_parameter_source(parameter)
    return source is click.core.ParameterSource.COMMANDLINE


@contextlib.contextmanager
def _cluster(scheduler: str | None, jobs: int) -> Iterator[Client | None]:
    if scheduler is None:
        yield None
        return
    with dask_client(scheduler, workers=jobs) as client:
        yield client


def _fuse_each(logs: Sequence[Path], out_dir: str, config: Config, *, skip_bad: bool, overwrite: bool,
               jobs: int, client: Client | None, quiet: bool) -> None:
    with _progress_bar(enabled=not quiet, label="fusing logs") as progress:
        outcomes = fuse_each(logs, out_dir, config, skip_bad=skip_bad, overwrite=overwrite, jobs=jobs,
                             client=client, progress=progress)
    failed = [outcome for outcome in outcomes if not outcome.ok]
    if not quiet:
        click.echo(f"wrote {len(outcomes) - len(failed)} of {len(outcomes)} maps into {out_dir}",
                   err=True)
    click.echo(f"index: {Path(out_dir) / EACH_INDEX}")
    if failed:
        raise InputError(f"{len(failed)} of {len(outcomes)} logs failed (their maps are not written):\n"
                         + "\n".join(f"  {_naming(outcome.log, outcome.error)}" for outcome in failed))


def _naming(log: str, error: str | None) -> str:
    """The error, with the log's name in front unless it names the log already."""
    return str(error) if log in str(error) else f"{log}: {error}"


@contextlib.contextmanager
def _progress_bar(enabled: bool, label: str = "fusing readings") -> Iterator[Progress | None]:
    """click's progress bar on stderr, when stderr is a terminal."""
    if not enabled or not sys.stderr.isatty():
        yield None
        return
    bars: list[Any] = []

    def progress(done: int, total: int) -> None:
        if not bars:
            bars.append(click.progressbar(length=total, label=label, file=sys.stderr))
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

"""``sonarmap detect-doors``: doorways recognised in sparse scans (§5, Fig. 9)."""

from __future__ import annotations

import csv
from collections.abc import Callable, Sequence
from pathlib import Path

import click
import numpy as np
import numpy.typing as npt
from PIL import ImageDraw

from sonarmap.cli.errors import reports_errors
from sonarmap.cli.options import config_options
from sonarmap.config import Config, DoorwayConfig, load_config, thresholds_to_yaml
from sonarmap.doorways import Doorway, cluster_doorways
from sonarmap.errors import InputError, OutputError
from sonarmap.fuse import FuseResult, fuse
from sonarmap.heuristics.doorway_training import (
    Counts,
    Examples,
    evaluate,
    evaluate_doorways,
    examples,
    train,
)
from sonarmap.io.atomic import write_atomically
from sonarmap.io.export import StagedOutput, map_image, png_scale
from sonarmap.world import load_world

DOOR_FILES = ("doors.csv", "doorways.csv", "doors.png")
MARK_RGB = (0, 90, 200)


def _split_options(command: Callable[..., None]) -> Callable[..., None]:
    """--seeds and --held-out: how many simulated runs of each world, and how many of them test."""
    command = click.option("--held-out", default=2, show_default=True, type=click.IntRange(1, 99),
                           help="Of those, how many test (the others train).")(command)
    return click.option("--seeds", default=6, show_default=True, type=click.IntRange(2, 100),
                        help="Simulated runs of each world.")(command)


class _FindByDefault(click.Group):
    """``detect-doors LOG...`` means ``detect-doors find LOG...``; ``train`` is the other command."""

    def parse_args(self, ctx: click.Context, args: list[str]) -> list[str]:
        if args and args[0] not in self.commands and args[0] not in ("-h", "--help"):
            args = ["find", *args]
        return super().parse_args(ctx, args)


@click.group("detect-doors", cls=_FindByDefault)
def detect_doors_group() -> None:
    """Recognise doorways in sparse scans (section 5), or learn the thresholds.

    
      sonarmap detect-doors LOG... --out DIR       (the same as: detect-doors find ...)
      sonarmap detect-doors train WORLD.yaml... --out thresholds.yaml
    """


@detect_doors_group.command("find")
@click.argument("logs", nargs=-1, required=True, type=click.Path(readable=False, path_type=Path))
@click.option("--out", "-o", "out_dir", required=True, type=click.Path(readable=False),
              help="Directory for doors.csv, doorways.csv and doors.png (created if missing).")
@config_options
@click.option("--overwrite", is_flag=True, help="Replace the outputs of an earlier run in --out.")
@reports_errors
def find_command(logs: Sequence[Path], out_dir: str, config_path: Path | None,
                 thresholds_path: Path | None, overrides: Sequence[str], overwrite: bool) -> None:
    """Recognise doorways in the scans of LOGS (section 5) and write them to --out.

    \b
    Every reading is taken as d3 of five consecutive transducers of its scan;
    with P1..P5 their echo points and the main axis d3's beam:
      alpha  angle of the line P2-P4 to the main axis
      beta   angle of the line P1-P5 to the main axis
      d      distance between A and B, where the lines P1-P5 and P2-P4 cross
             the main axis
    A doorway is recognised iff |alpha - 90| < doorway.max_angle_deg,
    |beta - alpha| < doorway.max_angle_deg, |d| < doorway.max_dist_m, and d3
    has an echo doorway.min_depth_m or more beyond the wall (a d3 without an
    echo is taken for a dropout; a neighbour without one gives way to that
    transducer's next nearest reading).

    \b
    Outputs:
      doors.csv      one row per recognition: time_s, sensor, x_m, y_m (B, the
                     doorway point on the wall line), alpha_deg, beta_deg, d_m,
                     wall_yaw_rad, doorway (its index in doorways.csv; -1
                     if its cluster has fewer than doorway.min_sightings)
      doorways.csv   recognitions clustered into doorways of at least
                     doorway.min_sightings: doorway, x_m, y_m, count,
                     start/end of its extent along the wall
      doors.png      the fused map with each doorway marked D, like Fig. 9
    """
    config = load_config(config_path, overrides, thresholds_path)
    with StagedOutput(out_dir, overwrite=overwrite, names=DOOR_FILES) as staged:
        if staged.recovery:
            click.echo(f"note: {staged.recovery.describe(staged.out_dir)}", err=True)
        result = fuse(logs, config)
        index, doorways = cluster_doorways(result.doorways,
                                           min_sightings=config.doorway.min_sightings)

        def outputs(stage: Path) -> None:
            _write_doors(stage / "doors.csv", result, index)
            _write_doorways(stage / "doorways.csv", doorways)
            _write_picture(stage / "doors.png", result, doorways)

        staged.write_with(outputs)
    click.echo(f"{len(result.doorways)} recognitions, {len(doorways)} doorways: "
               f"{staged.path_of('doorways.csv')}")


def _write_doors(path: Path, result: FuseResult, index: npt.NDArray[np.int64]) -> None:
    found = result.doorways
    with open(path, "w", newline="", encoding="utf-8") as handle:
        out = csv.writer(handle)
        out.writerow(["time_s", "sensor", "x_m", "y_m", "alpha_deg", "beta_deg", "d_m",
                      "wall_yaw_rad", "doorway"])
        for k in range(len(found)):
            out.writerow([f"{found.time_s[k]:.6f}", int(found.sensor[k]),
                          f"{found.point_x_m[k]:.4f}", f"{found.point_y_m[k]:.4f}",
                          f"{found.alpha_deg[k]:.3f}", f"{found.beta_deg[k]:.3f}",
                          f"{found.d_m[k]:.4f}", f"{found.wall_yaw_rad[k]:.5f}", int(index[k])])


def _write_doorways(path: Path, doorways: Sequence[Doorway]) -> None:
    with open(path, "w", newline="", encoding="utf-8") as handle:
        out = csv.writer(handle)
        out.writerow(["doorway", "x_m", "y_m", "count", "start_x_m", "start_y_m", "end_x_m",
                      "end_y_m"])
        for number, door in enumerate(doorways):
            out.writerow([number, f"{door.x_m:.4f}", f"{door.y_m:.4f}", door.count,
                          *(f"{v:.4f}" for v in (*door.start_m, *door.end_m))])


def _write_picture(path: Path, result: FuseResult, doorways: Sequence[Doorway]) -> None:
    image = map_image(result)
    draw = ImageDraw.Draw(image)
    grid, scale = result.grid, png_scale(result)
    for door in doorways:
        px = (door.x_m - grid.origin_x_m) / grid.resolution_m * scale
        py = (grid.height - (door.y_m - grid.origin_y_m) / grid.resolution_m) * scale
        draw.rectangle((px - 6, py - 7, px + 6, py + 7), fill=(255, 255, 255), outline=MARK_RGB)
        draw.text((px - 3, py - 6), "D", fill=MARK_RGB)
    image.save(path, format="PNG")


@detect_doors_group.command("train")
@click.argument("worlds", nargs=-1, required=True, type=click.Path(readable=False, path_type=Path))
@click.option("--out", "-o", "out_path", required=True, type=click.Path(readable=False),
              help="The thresholds file to write (YAML, a doorway: section).")
@_split_options
@config_options
@click.option("--overwrite", is_flag=True, help="Replace an existing thresholds file.")
@reports_errors
def train_command(worlds: Sequence[Path], out_path: str, seeds: int, held_out: int,
                  config_path: Path | None, thresholds_path: Path | None,
                  overrides: Sequence[str], overwrite: bool) -> None:
    """Learn doorway.max_angle_deg and doorway.max_dist_m from labelled scans.

    Each WORLD (a `sonarmap simulate` world file with doorways) is simulated
    with --seeds seeds; every five-reading scan is labelled: it points through
    a doorway when d3's beam axis, up to its range, crosses one of the world's
    doorway segments, and looks through it when its range reaches more than
    sensors.max_error_m beyond.  A recognition is true when it looks through
    a doorway, false when it does not point through one; a reading that looks
    through one and is not recognised is missed.  Per doorway,
    clusters of at least doorway.min_sightings recognitions within 0.5 m of a
    doorway, one of them pointing through it, find it, others are false; a
    doorway some reading looks through and no cluster found is missed.  The thresholds with the best F1 per
    doorway on the training runs (then per reading) are written to --out;
    precision and recall on the held-out runs are printed per world and
    overall.  Give the file to `fuse` or `detect-doors` with --thresholds.
    """
    if held_out >= seeds:
        raise click.BadParameter("must be below --seeds", param_hint="'--held-out'")
    target = Path(out_path)
    if target.exists() and not overwrite:
        raise OutputError(f"--out {target}: exists; pass --overwrite to replace it")
    config = load_config(config_path, overrides, thresholds_path)
    thresholds, lines = _train_and_report(worlds, (), seeds, held_out, config, None)
    text = thresholds_to_yaml(thresholds, "\n".join(lines))
    write_atomically(target, lambda handle: handle.write(text.encode("utf-8")))
    click.echo("\n".join(lines))


@detect_doors_group.command("bench")
@click.argument("worlds", nargs=-1, required=True, type=click.Path(readable=False, path_type=Path))
@click.option("--unseen", multiple=True, type=click.Path(readable=False, path_type=Path),
              help="A world only tested on, never trained on (repeatable).")
@_split_options
@config_options
@reports_errors
def bench_command(worlds: Sequence[Path], unseen: Sequence[Path], seeds: int, held_out: int,
                  config_path: Path | None, thresholds_path: Path | None,
                  overrides: Sequence[str]) -> None:
    """Doorway detection precision and recall, trained and with the configured thresholds.

    \b
    Trains as `train` does on the first seeds of WORLDS, then prints, for the
    held-out seeds of every world (and of every --unseen world, all its
    seeds held out), overall (the held-out seeds of WORLDS) and overall with
    the unseen worlds, precision and recall per doorway and per
    reading, with the trained thresholds and with those of the configuration
    (the shipped defaults unless --config, --thresholds or --set say
    otherwise).  What counts as a true or false detection: see `sonarmap
    detect-doors train --help` and the README (Doorway benchmark).
    """
    if held_out >= seeds:
        raise click.BadParameter("must be below --seeds", param_hint="'--held-out'")
    config = load_config(config_path, overrides, thresholds_path)
    _, lines = _train_and_report(worlds, unseen, seeds, held_out, config, config.doorway)
    click.echo("\n".join(lines))


def _train_and_report(worlds: Sequence[Path], unseen: Sequence[Path], seeds: int, held_out: int,
                      config: Config, configured: DoorwayConfig | None
                      ) -> tuple[DoorwayConfig, list[str]]:
    """Train on ``worlds``' first seeds; report lines of held-out precision and recall.

    With ``configured``, the same figures for those thresholds follow the trained ones.
    """
    runs = {path: [examples(load_world(path), config, load_world(path).seed + s)
                   for s in range(seeds)] for path in worlds}
    split = seeds - held_out
    training = [e for run in runs.values() for e in run[:split]]
    if not any(e.through.any() for e in training):
        raise InputError("no labelled doorway in the training runs: give worlds whose trajectory "
                         "looks through one of their doorways")
    trained = train(training, config.doorway)
    lines = [f"trained on {', '.join(str(p) for p in worlds)}: {split} of {seeds} seeds each",
             f"max_angle_deg {trained.max_angle_deg:g}, max_dist_m {trained.max_dist_m:g}"]
    held = {str(path): run[split:] for path, run in runs.items()}
    trained_on = [e for run in held.values() for e in run]
    held.update({f"{path} (unseen)": [examples(load_world(path), config, load_world(path).seed + s)
                                      for s in range(seeds)] for path in unseen})
    everything = [e for run in held.values() for e in run]
    held["overall"] = trained_on  # the worlds trained on, as issue 4's target counts
    if unseen:
        held["overall with unseen"] = everything
    lines += _report("held out", held, trained)
    if configured is not None:
        lines.append(f"configured: max_angle_deg {configured.max_angle_deg:g}, "
                     f"max_dist_m {configured.max_dist_m:g}")
        lines += _report("  held out", held, configured)
    return trained, lines


def _report(prefix: str, held: dict[str, list[Examples]], thresholds: DoorwayConfig) -> list[str]:
    return [line for name, tests in held.items() for line in (
        f"{prefix}, {name}, doorways: " + _rates(evaluate_doorways(tests, thresholds)),
        f"{prefix}, {name}, readings: " + _rates(evaluate(tests, thresholds)))]


def _rates(counts: Counts) -> str:
    def shown(value: float | None) -> str:
        return "n/a" if value is None else f"{value:.3f}"
    return (f"precision {shown(counts.precision)}, recall {shown(counts.recall)} "
            f"({counts.true_positives} found, {counts.false_positives} false, "
            f"{counts.false_negatives} missed)")

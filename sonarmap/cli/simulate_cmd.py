"""``sonarmap simulate``: a world file in, a sonar log (and its ground truth) out."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import IO

import click
import numpy as np
from PIL import Image

from sonarmap.cli.errors import reports_errors
from sonarmap.cli.options import config_options
from sonarmap.config import load_config
from sonarmap.errors import InputError, OutputError
from sonarmap.grid import GridGeometry, grid_for
from sonarmap.io.atomic import write_atomically
from sonarmap.io.csv_writer import CsvLogWriter
from sonarmap.io.export import MAX_PNG_PIXELS
from sonarmap.simulate import Simulation, simulate
from sonarmap.truth import TruthLabel, truth_raster, visible_cells
from sonarmap.world import World, load_world

TRUTH_FILES = ("truth.npz", "truth.png")
# White free, black occupied, grey unreachable: the colours of map.png's labels.
TRUTH_GREY = {TruthLabel.FREE: 255, TruthLabel.OCCUPIED: 0, TruthLabel.UNREACHABLE: 160}


@click.command("simulate")
# Paths are checked by the library (as in `fuse`): one message and the exit code of its kind.
@click.argument("world_path", metavar="WORLD.yaml", type=click.Path(readable=False, path_type=Path))
@click.option("--out", "-o", "out_text", required=True, metavar="LOG.csv",
              type=click.Path(readable=False),
              help="The log to write, in the CSV log contract (see `sonarmap fuse --help`); its "
                   "directory must exist.")
@click.option("--truth", "truth_text", metavar="DIR", type=click.Path(readable=False),
              help="Also write truth.npz and truth.png into this directory (created if missing).")
@click.option("--seed", type=click.IntRange(min=0), metavar="N",
              help="Seed the noise with N instead of the world's seed.")
@config_options
@click.option("--overwrite", is_flag=True, help="Replace an existing log and truth files.")
@reports_errors
def simulate_command(world_path: Path, out_text: str, truth_text: str | None, seed: int | None,
                     config_path: Path | None, thresholds_path: Path | None,
                     overrides: Sequence[str], overwrite: bool) -> None:
    """Simulate the configured sonar ring in a WORLD and write the readings to --out.

    \b
    A world file is YAML, metres in the world frame (REP 103):
      walls:       - {points: [[x, y], ...], surface: NAME}   polylines
      obstacles:   - {points: [[x, y], ...], surface: NAME}   closed, solid inside
      surfaces:    NAME: {kind: diffuse} | {kind: specular, critical_angle_deg: 15}
                   (smooth = specular 15 deg and rough = diffuse are predefined)
      doorways:    - [[x0, y0], [x1, y1]]    ground truth across openings
      free:        - [[x, y], ...]           polygons of reachable free space
      trajectory:  waypoints: [[x, y], ...], speed_m_s, scan_rate_hz
                   or stops: [[x, y, theta_deg], ...] (a full cycle at each)
      noise:       range_sigma_m, quantum_m, dropout,
                   odometry_xy_sigma_m, odometry_theta_sigma_deg (per metre)
      seed:        integer
    samples/worlds/README.md describes every key, with an example.

    \b
    Each reading traces its lobe as a fan of rays: a diffuse wall echoes; a
    specular wall echoes within its critical angle of the normal and otherwise
    mirrors the ray on (up to 3 times), giving the too-long ranges of multiple
    reflections (paper, section 4).  The first echo over the lobe, plus noise,
    rounding and dropouts, is the reading; none within max range is an empty
    range.  The ring, lobe, ranges and firing are the config's sensors.* keys.

    \b
    With --truth DIR, on the config's grid resolution over the whole world:
      truth.npz  labels (int8: 0 free, 1 occupied, 2 unreachable; row 0 = lowest
                 y), resolution_m, origin_m, doorways_m, true poses (true_time_s,
                 true_x_m, true_y_m, true_theta_rad: one per firing round)
      truth.png  white free, black occupied, grey unreachable, north up

    \b
    Exit status: 0 done; 1 an output exists (without --overwrite) or cannot be
    written; 2 bad usage, config or world file.
    """
    config = load_config(config_path, overrides, thresholds_path)
    world = load_world(world_path)
    out_path = Path(out_text)
    if out_path.suffix.lower() != ".csv":
        raise click.BadParameter(f"{out_text!r}: sonarmap simulate writes CSV logs (.csv)",
                                 param_hint="'--out'")
    if truth_text is not None and not truth_text.strip():  # Path("") would mean "."
        raise click.BadParameter("empty: name a directory for truth.npz and truth.png",
                                 param_hint="'--truth'")
    truth_dir = Path(truth_text) if truth_text is not None else None
    _refuse_overwrite([out_path, *(truth_dir / name for name in TRUTH_FILES if truth_dir)],
                      overwrite)
    seed = world.seed if seed is None else seed
    comments = [f"simulated by `sonarmap simulate {world_path}` with seed {seed}",
                *([f"config: {config_path}"] if config_path else []),
                *(f"--set {text}" for text in overrides)]
    # The log is committed last, once the truth files are in place: a failure leaves no log.
    with CsvLogWriter(out_path, overwrite=overwrite, comments=comments) as writer:
        started = time.perf_counter()
        sim = simulate(world, config.sensors, seed)
        elapsed = time.perf_counter() - started
        if truth_dir is not None:
            try:
                grid = grid_for(config.grid, world.bounds_m())
            except InputError as err:
                raise InputError(f"--truth: the world's grid: {err}") from err
            _write_truth(truth_dir, world, grid, sim, config.output.png_scale,
                         config.sensors.max_range_m)
        writer.write(sim.log)
    echoes = int(np.count_nonzero(np.isfinite(sim.log.range_m)))
    click.echo(f"simulated {len(sim.log):,} readings ({echoes:,} with an echo) in "
               f"{len(sim.true_poses):,} firing rounds in {elapsed:.2f} s", err=True)
    click.echo(f"log: {out_path}")
    if truth_dir is not None:
        click.echo(f"truth: {truth_dir / TRUTH_FILES[0]}")


def _refuse_overwrite(paths: Sequence[Path], overwrite: bool) -> None:
    for path in paths:
        if path.is_dir():
            raise OutputError(f"{path}: is a directory, not a file sonarmap can write")
    existing = [str(p) for p in paths if p.exists()]
    if existing and not overwrite:
        raise OutputError(f"would overwrite {', '.join(existing)}; pass --overwrite to replace")


def _write_truth(directory: Path, world: World, grid: GridGeometry, sim: Simulation,
                 png_scale: int, max_range_m: float) -> None:
    """truth.npz and truth.png, each renamed into place once complete."""
    labels = truth_raster(world, grid)
    poses = sim.true_poses
    visible = visible_cells(world, grid, poses.x_m, poses.y_m, max_range_m)
    created = [d for d in (directory, *directory.parents) if not d.exists()]
    try:
        if directory.exists() and not directory.is_dir():
            raise OutputError(f"--truth {directory}: exists and is not a directory")
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        _remove_empty(created)
        raise OutputError(f"--truth {directory}: cannot write there: {err.strerror}") from err

    def npz(handle: IO[bytes]) -> None:
        np.savez_compressed(
            handle,
            labels=labels,
            labels_meaning=np.array("0 free, 1 occupied, 2 unreachable; row 0 = lowest y"),
            visible=visible,
            resolution_m=np.float64(grid.resolution_m),
            origin_m=np.array([grid.origin_x_m, grid.origin_y_m]),
            doorways_m=np.array(world.doorways_m, dtype=np.float64).reshape(-1, 2, 2),
            true_time_s=poses.time_s, true_x_m=poses.x_m, true_y_m=poses.y_m,
            true_theta_rad=poses.theta_rad,
        )

    grey = np.zeros(labels.shape, dtype=np.uint8)
    for label, value in TRUTH_GREY.items():
        grey[labels == label] = value
    image = Image.fromarray(np.ascontiguousarray(grey[::-1]), mode="L")
    scale = max(1, min(png_scale, math.isqrt(MAX_PNG_PIXELS // labels.size)))
    if scale > 1:
        image = image.resize((image.width * scale, image.height * scale), Image.Resampling.NEAREST)
    try:
        write_atomically(directory / "truth.npz", npz)
        write_atomically(directory / "truth.png", lambda handle: image.save(handle, format="PNG"))
    except OutputError:
        _remove_empty(created)
        raise


def _remove_empty(directories: Sequence[Path]) -> None:
    """Remove the directories this run created (deepest first), as long as they are empty."""
    for directory in directories:
        try:
            directory.rmdir()
        except OSError:
            return

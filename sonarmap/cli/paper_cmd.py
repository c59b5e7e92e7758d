"""``sonarmap paper``: the test runs of the paper's section 6 on the shipped worlds."""

from __future__ import annotations

import functools
import json
from pathlib import Path

import click

from sonarmap.cli.errors import reports_errors
from sonarmap.config import load_config
from sonarmap.errors import InputError, OutputError
from sonarmap.fuse import fuse
from sonarmap.io.atomic import write_atomically
from sonarmap.io.export import map_image, write_panels_png
from sonarmap.score import Raster, score
from sonarmap.simulate import simulate
from sonarmap.truth import truth_raster, visible_cells
from sonarmap.world import load_world

# (config file, caption): the paper's comparisons, §6
RUNS = (
    ("quadratic", "Bayes, quadratic (Fig. 7)"),
    ("exponential", "Bayes, exponential"),
    ("default", "Bayes, exponential + safety circle (Fig. 8), surface bound, corroborated echoes"),
    ("addition", "probability addition, exponential"),
)
TABLE_METRICS = ("leaks", "emptiness_behind_walls", "false_free_rate", "occupied_recall",
                 "free_coverage", "wall_placement_error_m")


@click.command("paper")
@click.option("--samples", "samples_dir", default="samples", show_default=True,
              type=click.Path(readable=False),
              help="Directory with the sample logs <world>.csv and worlds/<world>.yaml.")
@click.option("--configs", "configs_dir", default="configs", show_default=True,
              type=click.Path(readable=False), help="Directory with the shipped configs.")
@click.option("--out", "out_dir", default="out/paper", show_default=True,
              type=click.Path(readable=False), help="Where the figures and the table go.")
@reports_errors
def paper_command(samples_dir: str, configs_dir: str, out_dir: str) -> None:
    """Reproduce the paper's test runs (section 6) on the shipped worlds.

    Every sample log with a world file is fused with the quadratic and the
    exponential models, the exponential model with the safety circle (the
    default) and probability addition, then scored against its world's ground
    truth (see `sonarmap score --help` for the metrics).  Writes, into --out,
    <world>.png (the maps side by side, like the paper's Figs. 7 and 8),
    table.md (the metrics as a Markdown table) and metrics.json.
    """
    worlds = sorted(Path(samples_dir, "worlds").glob("*.yaml"))
    if not worlds:
        raise InputError(f"{samples_dir}/worlds: no world files (run from the repository root, "
                         f"or give --samples)")
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise OutputError(f"--out {out}: cannot write there: {err.strerror}") from err
    metrics: dict[str, dict[str, dict[str, float | int | None]]] = {}
    for world_path in worlds:
        name = world_path.stem
        world = load_world(world_path)
        path = simulate(world, load_config().sensors).true_poses
        panels = []
        for config_name, caption in RUNS:
            result = fuse([Path(samples_dir, f"{name}.csv")],
                          load_config(Path(configs_dir, f"{config_name}.yaml")))
            grid = result.grid
            place = (grid.resolution_m, grid.origin_x_m, grid.origin_y_m)
            truth = Raster(truth_raster(world, grid), *place)
            visible = Raster(visible_cells(world, grid, path.x_m, path.y_m,
                                           result.config.sensors.max_range_m), *place)
            labels = Raster(result.labels(), *place)
            metrics.setdefault(name, {})[config_name] = score(labels, result.occupancy(), truth,
                                                              visible)
            panels.append((caption, map_image(result)))
        write_atomically(out / f"{name}.png", functools.partial(write_panels_png, panels=panels))
        click.echo(f"{out / name}.png")
    document = (json.dumps(metrics, indent=2) + "\n").encode("utf-8")
    write_atomically(out / "metrics.json", lambda handle: handle.write(document))
    table = _table(metrics)
    write_atomically(out / "table.md", lambda handle: handle.write(table.encode("utf-8")))
    click.echo(table, nl=False)


def _table(metrics: dict[str, dict[str, dict[str, float | int | None]]]) -> str:
    header = "| world | run | " + " | ".join(m.replace("_", " ") for m in TABLE_METRICS) + " |"
    lines = [header, "|" + " --- |" * (len(TABLE_METRICS) + 2)]
    captions = dict(RUNS)
    for world, runs in metrics.items():
        for config_name, values in runs.items():
            cells = []
            for metric in TABLE_METRICS:
                value = values[metric]
                cells.append("n/a" if value is None else
                             f"{value:,}" if isinstance(value, int) else f"{value:.3f}")
            lines.append(f"| {world} | {captions[config_name]} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"

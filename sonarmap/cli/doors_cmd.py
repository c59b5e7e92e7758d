"""``sonarmap detect-doors``: doorways recognised in sparse scans (§5, Fig. 9)."""

from __future__ import annotations

import csv
from collections.abc import Sequence
from pathlib import Path

import click
import numpy as np
import numpy.typing as npt
from PIL import ImageDraw

from sonarmap.cli.errors import reports_errors
from sonarmap.cli.options import config_options
from sonarmap.config import load_config
from sonarmap.doorways import Doorway, cluster_doorways
from sonarmap.fuse import FuseResult, fuse
from sonarmap.io.export import StagedOutput, map_image, png_scale

DOOR_FILES = ("doors.csv", "doorways.csv", "doors.png")
MARK_RGB = (0, 90, 200)


@click.command("detect-doors")
@click.argument("logs", nargs=-1, required=True, type=click.Path(readable=False, path_type=Path))
@click.option("--out", "-o", "out_dir", required=True, type=click.Path(readable=False),
              help="Directory for doors.csv, doorways.csv and doors.png (created if missing).")
@config_options
@click.option("--overwrite", is_flag=True, help="Replace the outputs of an earlier run in --out.")
@reports_errors
def detect_doors_command(logs: Sequence[Path], out_dir: str, config_path: Path | None,
                         overrides: Sequence[str], overwrite: bool) -> None:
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
    reaches doorway.min_depth_m beyond the wall (or returns no echo).

    \b
    Outputs:
      doors.csv      one row per recognition: time_s, sensor, x_m, y_m (B, the
                     doorway point on the wall line), alpha_deg, beta_deg, d_m,
                     wall_yaw_rad, doorway (its index in doorways.csv)
      doorways.csv   recognitions clustered into doorways: doorway, x_m, y_m,
                     count, start/end of its extent along the wall
      doors.png      the fused map with each doorway marked D, like Fig. 9
    """
    config = load_config(config_path, overrides)
    with StagedOutput(out_dir, overwrite=overwrite, names=DOOR_FILES) as staged:
        result = fuse(logs, config)
        index, doorways = cluster_doorways(result.doorways)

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

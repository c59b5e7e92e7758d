"""``sonarmap score``: how good is a fused map, against ground truth."""

from __future__ import annotations

import json
from pathlib import Path

import click

from sonarmap.cli.errors import reports_errors
from sonarmap.io.atomic import write_atomically
from sonarmap.io.maps import read_fused_map, read_truth
from sonarmap.score import METRICS, score


@click.command("score")
@click.argument("map_dir", type=click.Path(readable=False))
@click.option("--truth", "truth_path", required=True, type=click.Path(readable=False),
              help="truth.npz of `sonarmap simulate --truth`, or its directory.")
@click.option("--json", "json_path", type=click.Path(readable=False),
              help="Where to write the metrics as JSON (default: MAP_DIR/score.json).")
@reports_errors
def score_command(map_dir: str, truth_path: str, json_path: str | None) -> None:
    """Score the map that `sonarmap fuse` wrote in MAP_DIR against ground truth.

    \b
    Within one cell = in the 8-neighbourhood; observed = in sight of the true
    path (the truth's visibility mask; without one, changed by a reading).
      occupied_precision      labelled occupied, within one cell of a true wall
      occupied_recall         observed true walls with a labelled-occupied cell
                              within one cell
      free_coverage           observed true free space labelled empty
      false_free_rate         labelled empty but truly occupied or unreachable
                              (the collision risk), of all labelled empty
      emptiness_behind_walls  labelled empty but truly unreachable, of all
                              labelled empty
      leaks                   unreachable cells labelled empty that connect to
                              the free interior through empty cells (8-connected):
                              a broken wall, in cells
      wall_placement_error_m  mean distance from each observed true wall cell to
                              the nearest labelled-occupied cell
      cross_entropy_bits      mean -log2 P(truth) over observed free and occupied
                              cells, P = P(Oc) (Bayes) or (1 + p_O - p_E)/2

    The map's and the truth's grids must have the same resolution and aligned
    cells (fuse with the resolution the truth was made at).
    """
    labels, occupancy = read_fused_map(map_dir)
    truth, visible = read_truth(truth_path)
    metrics = score(labels, occupancy, truth, visible)
    for name in METRICS:
        value = metrics[name]
        shown = "n/a" if value is None else (f"{value:d}" if isinstance(value, int)
                                              else f"{value:.4f}")
        click.echo(f"{name:<24} {shown:>10}")
    target = Path(json_path) if json_path else Path(map_dir) / "score.json"
    _write_json(target, {"map": str(map_dir), "truth": str(truth_path), "metrics": metrics})


def _write_json(path: Path, document: dict[str, object]) -> None:
    text = json.dumps(document, indent=2) + "\n"
    write_atomically(path, lambda handle: handle.write(text.encode("utf-8")))

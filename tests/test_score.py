"""Map scores on hand-built grids whose metrics are known exactly, and end to end."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from sonarmap.cli import main
from sonarmap.errors import InputError
from sonarmap.score import Raster, connected_to, score, truth_on_map_grid, within_one_cell

ROOT = Path(__file__).resolve().parents[1]
F, W, U = 0, 1, 2  # truth: free, wall (occupied), unreachable
E, OC, K = 0, 100, -1  # map labels: empty, occupied, unknown


def raster(cells, origin=(0.0, 0.0)) -> Raster:
    return Raster(np.array(cells, dtype=np.int8), 0.1, *origin)


def test_a_three_cell_world() -> None:
    """A free cell, a wall, and the unreachable cell behind it, in one row."""
    truth = raster([[F, W, U]])
    perfect = score(raster([[E, OC, K]]), np.array([[0.1, 0.9, 0.5]]), truth)
    assert perfect["occupied_precision"] == 1.0 and perfect["occupied_recall"] == 1.0
    assert perfect["free_coverage"] == 1.0 and perfect["false_free_rate"] == 0.0
    assert perfect["emptiness_behind_walls"] == 0.0 and perfect["leaks"] == 0
    assert perfect["wall_placement_error_m"] == 0.0
    assert perfect["cross_entropy_bits"] == pytest.approx(-math.log2(0.9))
    broken = score(raster([[E, E, E]]), np.array([[0.2, 0.3, 0.4]]), truth)
    assert broken["occupied_precision"] is None  # nothing labelled occupied
    assert broken["occupied_recall"] == 0.0 and broken["wall_placement_error_m"] is None
    assert broken["false_free_rate"] == pytest.approx(2 / 3)
    assert broken["emptiness_behind_walls"] == pytest.approx(1 / 3)
    assert broken["leaks"] == 1  # the cell behind the wall, reached through the wall's cell
    expected_bits = -(math.log2(0.8) + math.log2(0.3)) / 2  # the unreachable cell is not judged
    assert broken["cross_entropy_bits"] == pytest.approx(expected_bits)


def test_tolerance_and_distances_on_a_wall_one_cell_off() -> None:
    truth = raster([[F, F, W, U, U]] * 3)
    shifted = raster([[E, E, E, OC, K]] * 3)  # the wall mapped one cell too far
    metrics = score(shifted, np.full((3, 5), 0.4), truth)
    assert metrics["occupied_precision"] == 1.0 and metrics["occupied_recall"] == 1.0
    assert metrics["wall_placement_error_m"] == pytest.approx(0.1)
    assert metrics["leaks"] == 0  # nothing empty behind the wall
    far = score(raster([[E, E, E, E, OC]] * 3), np.full((3, 5), 0.4), truth)
    assert far["occupied_precision"] == 0.0 and far["occupied_recall"] == 0.0
    assert far["wall_placement_error_m"] == pytest.approx(0.2)
    assert far["leaks"] == 3


def test_unobserved_cells_are_not_counted() -> None:
    truth = raster([[F, F, W]])
    metrics = score(raster([[E, K, K]]), np.array([[0.1, 0.5, 0.5]]), truth)
    assert metrics["free_coverage"] == 1.0  # the unknown free cell was never observed
    assert metrics["occupied_recall"] is None  # the wall's neighbourhood was never observed


def test_the_truth_is_moved_onto_the_maps_cells() -> None:
    truth = raster([[F, W]], origin=(1.0, 2.0))
    on_map = truth_on_map_grid(truth, raster([[K] * 4] * 2, origin=(0.9, 2.0)))
    assert on_map.tolist() == [[U, F, W, U], [U, U, U, U]]
    with pytest.raises(InputError, match="do not line up"):
        truth_on_map_grid(truth, raster([[K]], origin=(0.95, 2.0)))
    with pytest.raises(InputError, match="grid.resolution_m=0.1"):
        truth_on_map_grid(truth, Raster(np.zeros((1, 1), np.int8), 0.05, 1.0, 2.0))


def test_neighbourhoods_and_connectivity() -> None:
    mask = np.zeros((3, 3), dtype=bool)
    mask[0, 0] = True
    assert within_one_cell(mask).sum() == 4
    passable = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=bool)  # a diagonal
    assert connected_to(mask, passable).sum() == 3  # 8-connected, as a planner moves


def test_the_specular_room_breaks_only_without_the_safety_circle(tmp_path: Path) -> None:
    """The paper's Figs. 7 and 8, from `sonarmap score`: quadratic leaks, the default does not."""
    runner = CliRunner()
    world = ROOT / "samples" / "worlds" / "specular_room.yaml"
    log, truth = tmp_path / "room.csv", tmp_path / "truth"
    simulated = runner.invoke(main, ["simulate", str(world), "--out", str(log), "--truth", str(truth)])
    assert simulated.exit_code == 0, simulated.output
    metrics = {}
    for name in ("quadratic", "exponential", "default"):
        out = tmp_path / name
        fused = runner.invoke(main, ["fuse", str(log), "-o", str(out), "-q",
                                     "-c", str(ROOT / "configs" / f"{name}.yaml")])
        assert fused.exit_code == 0, fused.output
        scored = runner.invoke(main, ["score", str(out), "--truth", str(truth)])
        assert scored.exit_code == 0, scored.output
        assert "leaks" in scored.stdout
        metrics[name] = json.loads((out / "score.json").read_text())["metrics"]
    assert metrics["quadratic"]["leaks"] > 100
    behind = {name: m["emptiness_behind_walls"] for name, m in metrics.items()}
    assert behind["quadratic"] > 3 * behind["exponential"]
    assert metrics["default"]["leaks"] == 0
    assert metrics["default"]["emptiness_behind_walls"] == 0.0
    assert metrics["default"]["occupied_recall"] > metrics["quadratic"]["occupied_recall"]


def test_paper_writes_the_figures_and_the_table(tmp_path: Path) -> None:
    result = CliRunner().invoke(main, ["paper", "--samples", str(ROOT / "samples"),
                                       "--configs", str(ROOT / "configs"), "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    worlds = sorted(p.stem for p in (ROOT / "samples" / "worlds").glob("*.yaml"))
    assert sorted(p.stem for p in tmp_path.glob("*.png")) == worlds
    table = (tmp_path / "table.md").read_text()
    assert table.count("\n") == 2 + 4 * len(worlds)
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["specular_room"]["quadratic"]["leaks"] > metrics["specular_room"]["default"]["leaks"]


def test_paper_without_worlds_is_one_clear_error(tmp_path: Path) -> None:
    result = CliRunner().invoke(main, ["paper", "--samples", str(tmp_path), "--out", str(tmp_path)])
    assert result.exit_code == 1 and "no world files" in result.output


GOOD_MAP = {"labels": np.zeros((3, 3), np.int8), "occupancy": np.full((3, 3), 0.5, np.float32),
            "resolution_m": np.float64(0.1), "origin_m": np.array([0.0, 0.0])}


@pytest.mark.parametrize(("change", "message"), [
    ({"origin_m": np.array([0.0, 0.0, 0.0])}, "origin_m must be two finite coordinates"),
    ({"origin_m": np.array([np.inf, 0.0])}, "origin_m must be two finite coordinates"),
    ({"occupancy": np.zeros((2, 2), np.float32)}, "occupancy must be a float grid the shape"),
    ({"labels": np.zeros(3, np.int8), "occupancy": np.zeros(3, np.float32)}, "2-D integer grid"),
    ({"resolution_m": np.array([0.1, 0.1])}, "resolution_m must be one positive number"),
    ({"labels": np.full((3, 3), 7, np.int8)}, "labels hold [7]"),
    ({"origin_m": np.array([1e8, 0.0])}, "do not overlap"),
])
def test_hostile_maps_are_one_line_errors(tmp_path: Path, change, message) -> None:
    truth = tmp_path / "truth"
    truth.mkdir()
    np.savez(truth / "truth.npz", labels=np.zeros((3, 3), np.int8), labels_meaning=np.array("x"),
             resolution_m=np.float64(0.1), origin_m=np.array([0.0, 0.0]))
    (tmp_path / "map").mkdir()
    np.savez(tmp_path / "map" / "grid.npz", **{**GOOD_MAP, **change})
    result = CliRunner().invoke(main, ["score", str(tmp_path / "map"), "--truth", str(truth)])
    assert result.exit_code == 1
    assert message in result.output and result.output.count("\n") == 1


def test_a_map_is_not_taken_for_the_truth(tmp_path: Path) -> None:
    np.savez(tmp_path / "grid.npz", **GOOD_MAP)
    result = CliRunner().invoke(main, ["score", str(tmp_path), "--truth", str(tmp_path / "grid.npz")])
    assert result.exit_code == 1 and "lacks labels_meaning" in result.output


def test_paper_refuses_an_out_that_is_a_file(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    result = CliRunner().invoke(main, ["paper", "--samples", str(ROOT / "samples"), "--configs",
                                       str(ROOT / "configs"), "--out", str(blocker)])
    assert result.exit_code == 1 and "cannot write there" in result.output


def test_the_readme_shows_the_table_make_paper_wrote() -> None:
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert (ROOT / "samples" / "paper" / "table.md").read_text(encoding="utf-8") in readme


def test_distances_and_connectivity_match_brute_force_on_random_grids() -> None:
    from collections import deque

    from sonarmap.score import nearest_distance_m

    rng = np.random.default_rng(3)
    for _ in range(20):
        shape = tuple(rng.integers(1, 30, 2))
        targets = rng.random(shape) < rng.uniform(0.01, 0.3)
        points = rng.random(shape) < 0.5
        got = nearest_distance_m(points, targets, 0.1)
        t = np.argwhere(targets)
        if len(t) == 0:
            assert np.all(np.isinf(got))
            continue
        expected = [np.sqrt(((t - p) ** 2).sum(axis=1)).min() * 0.1 for p in np.argwhere(points)]
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)
        passable = rng.random(shape) < 0.6
        seeds = np.zeros(shape, dtype=bool)
        seeds[tuple(rng.integers(0, shape))] = True
        reached = np.zeros(shape, dtype=bool)
        queue = deque(map(tuple, np.argwhere(seeds & passable)))
        for cell in queue:
            reached[cell] = True
        while queue:
            j, i = queue.popleft()
            for nj in range(max(j - 1, 0), min(j + 2, shape[0])):
                for ni in range(max(i - 1, 0), min(i + 2, shape[1])):
                    if passable[nj, ni] and not reached[nj, ni]:
                        reached[nj, ni] = True
                        queue.append((nj, ni))
        np.testing.assert_array_equal(connected_to(seeds, passable), reached)


def test_with_a_visibility_mask_unseen_is_what_the_truth_says() -> None:
    """A map that leaves a visible free cell unknown is not excused for it."""
    truth = raster([[F, F, W]])
    visible = Raster(np.array([[True, True, True]]), 0.1, 0.0, 0.0)
    occupancy = np.array([[0.1, 0.5, 0.5]])
    assert score(raster([[E, K, K]]), occupancy, truth)["free_coverage"] == 1.0
    judged = score(raster([[E, K, K]]), occupancy, truth, visible)
    assert judged["free_coverage"] == 0.5
    assert judged["occupied_recall"] == 0.0  # the visible wall was not found


def test_a_wall_hides_what_lies_behind_it() -> None:
    from sonarmap.grid import GridGeometry
    from sonarmap.truth import visible_cells
    from sonarmap.world import load_world

    world_file = ROOT / "samples" / "worlds" / "specular_room.yaml"
    world = load_world(world_file)  # a 6 m x 4.5 m room with walls all round
    grid = GridGeometry(-2.0, -2.0, 0.1, 100, 85)
    seen = visible_cells(world, grid, np.array([3.0]), np.array([2.0]), 7.0)
    assert seen[grid.cell_of(3.0, 2.0)] and seen[grid.cell_of(5.9, 2.0)]
    assert seen[grid.cell_of(6.0, 2.0)]  # the wall itself
    assert not seen[grid.cell_of(6.5, 2.0)] and not seen[grid.cell_of(-1.0, 2.0)]
    near = visible_cells(world, grid, np.array([3.0]), np.array([2.0]), 1.0)
    assert near[grid.cell_of(3.9, 2.0)] and not near[grid.cell_of(4.5, 2.0)]  # the range

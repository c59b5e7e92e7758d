"""Pictures written strip by strip are the pictures drawn whole; a large map's export holds no
full-size copy; preview.png is the labels by blocks."""

from __future__ import annotations

import math
import tracemalloc
from pathlib import Path

import numpy as np
import pytest
from PIL import Image, ImageDraw

from sonarmap.batch import DoorwayReadings
from sonarmap.config import load_config
from sonarmap.decision import Label
from sonarmap.fuse import FuseResult, fuse
from sonarmap.grid import GridGeometry
from sonarmap.integrators import INTEGRATORS
from sonarmap.io.export import (
    LABEL_PGM,
    LABEL_RGB,
    PATH_RGB,
    PREVIEW_PX,
    map_image,
    map_strips,
    png_scale,
    preview_labels,
    write_map_png,
    write_map_server,
    write_preview_png,
    write_probability_png,
)
from sonarmap.tiles import TiledState

SAMPLE = Path(__file__).resolve().parents[1] / "samples" / "square_room.csv"


@pytest.fixture(scope="module")
def result() -> FuseResult:
    return fuse([SAMPLE], load_config(None, ["output.draw_path=true", "output.png_scale=4"]))


def drawn_whole(result: FuseResult) -> np.ndarray:
    """map.png as drawn before strips: the whole picture in Pillow, the path as one polyline."""
    labels = result.labels()
    rgb = np.zeros((*labels.shape, 3), dtype=np.uint8)
    for label, colour in LABEL_RGB.items():
        rgb[labels == label] = colour
    scale, grid = png_scale(result), result.grid
    image = Image.fromarray(np.ascontiguousarray(rgb[::-1]), mode="RGB")
    image = image.resize((image.width * scale, image.height * scale), Image.Resampling.NEAREST)
    draw, radius = ImageDraw.Draw(image), max(1, scale // 2)
    for path in result.path_m:
        px = (path[:, 0] - grid.origin_x_m) / grid.resolution_m * scale
        py = (grid.height - (path[:, 1] - grid.origin_y_m) / grid.resolution_m) * scale
        points = list(zip(px.tolist(), py.tolist(), strict=True))
        draw.line(points, fill=PATH_RGB, width=max(1, scale // 2))
        for x, y in points:
            draw.ellipse((x - radius, y - radius, x + radius, y + radius), fill=PATH_RGB)
    return np.asarray(image)


@pytest.mark.parametrize("rows", [1, 7, None])
def test_the_picture_does_not_depend_on_the_strips(result: FuseResult, rows: int | None) -> None:
    strips = np.concatenate([np.asarray(strip) for strip in map_strips(result, rows)])
    whole = drawn_whole(result)
    assert np.count_nonzero(np.all(whole == PATH_RGB, axis=2)) > 100  # the path is there
    np.testing.assert_array_equal(strips, whole)


@pytest.mark.parametrize(("lo", "hi"), [(-1, 5), (5, 4), (0, 10**6)])
def test_rows_outside_the_grid_are_refused(result: FuseResult, lo: int, hi: int) -> None:
    with pytest.raises(ValueError, match="not within the grid"):
        result.labels(lo, hi)


def test_a_strip_of_no_rows_is_refused(result: FuseResult) -> None:
    with pytest.raises(ValueError, match="at least one row"):
        next(result.strips(0))


def test_streamed_pngs_and_pgm_hold_the_maps_pixels(result: FuseResult, tmp_path: Path) -> None:
    write_map_png(tmp_path / "map.png", result)
    write_probability_png(tmp_path / "probability.png", result)
    write_map_server(tmp_path / "map.pgm", tmp_path / "map.yaml", result)
    np.testing.assert_array_equal(np.asarray(Image.open(tmp_path / "map.png").convert("RGB")),
                                  np.asarray(map_image(result)))
    grey = np.rint(255.0 * (1.0 - result.occupancy())).astype(np.uint8)[::-1]
    np.testing.assert_array_equal(np.asarray(Image.open(tmp_path / "probability.png")),
                                  grey.repeat(4, axis=0).repeat(4, axis=1))
    pgm = np.asarray(Image.open(tmp_path / "map.pgm"))
    labels = result.labels()[::-1]
    for label, value in LABEL_PGM.items():
        assert np.all(pgm[labels == label] == value)


def test_a_preview_pixel_is_occupied_if_any_cell_is_else_the_commoner_of_empty_and_unknown() -> None:
    U, E, X = Label.UNKNOWN, Label.EMPTY, Label.OCCUPIED  # X: occupied
    labels = np.array([[E, E, U, U, U],
                       [E, X, U, E, E],
                       [E, U, E, U, U]], dtype=np.int8)
    # blocks of 2: [[E E / E X] [U U / U E] [U / E]], [[E U] [E U] [U]]
    np.testing.assert_array_equal(preview_labels(labels, 2), [[X, U, U], [U, U, U]])
    np.testing.assert_array_equal(preview_labels(labels, 3), [[X, U]])
    # [E X] [U E] [E]: a partial block counts the cells it has; a tie is unknown
    np.testing.assert_array_equal(preview_labels(labels[1:2], 2), [[X, U, E]])
    np.testing.assert_array_equal(preview_labels(labels, 1), labels)


def sparse_result(height: int, width: int, seed: int) -> FuseResult:
    """A map of ``height`` x ``width`` cells at 0.05 m with a few random tiles observed."""
    config = load_config(None, ["grid.resolution_m=0.05", "output.png_scale=4"])
    grid = GridGeometry(0.0, 0.0, 0.05, width, height)
    state = TiledState(INTEGRATORS[config.integrator.method].initial, height, width)
    rng = np.random.default_rng(seed)
    touched = np.zeros((state.tile_rows, state.tile_cols), dtype=np.uint8)
    touched.flat[rng.choice(touched.size, 12, replace=False)] = 1
    cells = rng.normal(0.0, 3.0, (1, state.tile_rows * state.tile, state.tile_cols * state.tile))
    state.store(cells.astype(np.float32), (0, state.tile_rows, 0, state.tile_cols), touched)
    path = np.array([[1.0, 1.0], [width * 0.05 - 1, height * 0.05 - 1]])
    empty = np.empty(0)
    return FuseResult(config, grid, state, ("log_odds",), (path,), {},
                      DoorwayReadings(empty, np.empty(0, dtype=np.int64), *[empty] * 7), (0.0, 0.0))


def test_preview_png_is_the_labels_by_blocks_at_most_2048_px(tmp_path: Path) -> None:
    result = sparse_result(3000, 4500, 1)
    write_preview_png(tmp_path / "preview.png", result)
    preview = np.asarray(Image.open(tmp_path / "preview.png").convert("RGB"))
    factor = math.ceil(4500 / PREVIEW_PX)
    assert preview.shape == (math.ceil(3000 / factor), math.ceil(4500 / factor), 3)
    assert max(preview.shape) <= PREVIEW_PX
    # blocks are counted from the top-left of the picture (the grid's highest row)
    want = preview_labels(result.labels()[::-1], factor)
    assert np.count_nonzero(want == Label.OCCUPIED) > 0
    for label, colour in LABEL_RGB.items():
        assert np.all(preview[want == label] == colour)


def test_exporting_a_large_sparse_map_holds_no_full_size_copy(tmp_path: Path) -> None:
    """4096 x 4096 cells: one float64 copy is 128 MiB; the pictures and map.pgm (drawn at one
    pixel a cell, png_scale being capped) are written with a small fraction of that."""
    result = sparse_result(4096, 4096, 2)
    assert png_scale(result) == 1
    full_float64 = 4096 * 4096 * 8
    tracemalloc.start()
    try:
        for write in (write_map_png, write_probability_png, write_preview_png):
            tracemalloc.reset_peak()
            write(tmp_path / f"{write.__name__}.png", result)
            assert tracemalloc.get_traced_memory()[1] < full_float64 / 8, write.__name__
        tracemalloc.reset_peak()
        write_map_server(tmp_path / "map.pgm", tmp_path / "map.yaml", result)
        assert tracemalloc.get_traced_memory()[1] < full_float64 / 8
    finally:
        tracemalloc.stop()
    assert (tmp_path / "map.pgm").stat().st_size > 4096 * 4096  # written whole, though
    with Image.open(tmp_path / "write_map_png.png") as image:
        assert image.size == (4096, 4096)
    with Image.open(tmp_path / "write_preview_png.png") as image:
        assert image.size == (2048, 2048)

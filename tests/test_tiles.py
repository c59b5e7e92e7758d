"""Tiled grids equal dense grids, bit for bit, and hold only the tiles the beams reach."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sonarmap.batch import BeamBatch, BeamChunk, DoorwayReadings
from sonarmap.config import BeamModelName, Config, DecayKind, IntegratorName, load_config
from sonarmap.grid import GridGeometry
from sonarmap.integrate import Integration, kernel_constants
from sonarmap.integrators import INTEGRATORS
from sonarmap.sweep import build_sweep, whole_grid
from sonarmap.tiles import TILE, TiledState

RES = 0.1


def readings(rng: np.random.Generator, count: int, spots: list[tuple[float, float]],
             safety: bool) -> BeamBatch:
    """Random readings from transducers scattered around ``spots`` (metres)."""
    centre = np.array(spots)[rng.integers(0, len(spots), count)]
    sx, sy = centre[:, 0] + rng.uniform(-0.5, 0.5, count), centre[:, 1] + rng.uniform(-0.5, 0.5, count)
    echo = rng.random(count) < 0.7
    return BeamBatch(sx, sy, rng.uniform(-math.pi, math.pi, count), rng.uniform(0.1, 2.5, count),
                     np.where(echo, 1.0, 0.5), np.where(echo, 1.0, 0.0),
                     sx + rng.uniform(-0.2, 0.2, count), sy + rng.uniform(-0.2, 0.2, count),
                     rng.uniform(0.2, 2.0, count) if safety else np.full(count, np.inf))


def chunk_of(batch: BeamBatch, widths: np.ndarray) -> BeamChunk:
    empty = np.empty(0)
    return BeamChunk(batch, np.arange(len(batch), dtype=np.float64), np.zeros(len(batch), dtype=np.int64),
                     widths, DoorwayReadings(empty, np.empty(0, dtype=np.int64), *[empty] * 7))


def dense_fusion(config: Config, grid: GridGeometry, chunk: BeamChunk) -> np.ndarray:
    """The kernel on one dense grid, beam-width run by beam-width run, the reference."""
    integrator = INTEGRATORS[config.integrator.method]
    state = integrator.create(grid.height, grid.width)
    sweep = build_sweep(config.beam.model, config.integrator.method, config.safety_circle.enabled)
    cuts = [0, *(np.flatnonzero(np.diff(chunk.beam_width_rad)) + 1), len(chunk.batch)]
    for start, stop in zip(cuts[:-1], cuts[1:], strict=True):
        part = chunk.batch[start:stop]
        arrays = [getattr(part, name) for name in BeamBatch.__dataclass_fields__]
        sweep(state, grid.origin_x_m, grid.origin_y_m, grid.resolution_m, *arrays,
              *kernel_constants(config, float(chunk.beam_width_rad[start])), *whole_grid(state))
    return state


def tiled_fusion(config: Config, grid: GridGeometry, chunk: BeamChunk, *, jobs: int = 1,
                 tile_shift: int = 6, max_window_cells: int = 1 << 22) -> tuple[TiledState, Integration]:
    state = TiledState(INTEGRATORS[config.integrator.method].initial, grid.height, grid.width, tile_shift)
    integration = Integration(state, grid, config, jobs, max_window_cells=max_window_cells)
    try:
        integration.integrate(chunk)
    finally:
        integration.close()
    return state, integration


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and np.array_equal(a.view(np.uint32), b.view(np.uint32))


SAFETY = {"model": ["safety_circle.enabled=false"],
          "circle": ["safety_circle.enabled=true", "safety_circle.confine=false"],
          "confined": ["safety_circle.enabled=true", "safety_circle.confine=true"]}
DECAY = {DecayKind.NONE: [], DecayKind.CONSTANT: ["decay.kind=constant", "decay.factor=0.9"],
         DecayKind.DISTANCE: ["decay.kind=distance", "decay.sigma_m=0.3"]}


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(model=st.sampled_from(list(BeamModelName)), method=st.sampled_from(list(IntegratorName)),
       safety=st.sampled_from(list(SAFETY)), decay=st.sampled_from(list(DecayKind)),
       jobs=st.integers(1, 3), tile_shift=st.integers(1, 6), window_cells=st.sampled_from([1, 64, 1 << 22]),
       seed=st.integers(0, 2**32 - 1), count=st.integers(1, 60))
def test_a_tiled_grid_is_the_dense_grid_bit_for_bit(model: BeamModelName, method: IntegratorName,
                                                    safety: str, decay: DecayKind, jobs: int,
                                                    tile_shift: int, window_cells: int, seed: int,
                                                    count: int) -> None:
    """Every model x integrator x safety circle x decay x jobs; tiles from 2 to 64 cells a side,
    windows from one beam's to the whole grid's; two beam widths, so calls are cut too."""
    config = load_config(None, [f"beam.model={model.value}", f"integrator.method={method.value}",
                                *SAFETY[safety], *DECAY[decay]])
    rng = np.random.default_rng(seed)
    grid = GridGeometry(-0.35, -0.25, RES, 83, 61)  # not a multiple of any tile; beams leave it
    batch = readings(rng, count, [(0.5, 0.5), (7.5, 5.5), (4.0, 3.0)], config.safety_circle.enabled)
    widths = np.where(np.arange(count) < count // 2, 0.5, 0.3)
    state, integration = tiled_fusion(config, grid, chunk_of(batch, widths), jobs=jobs,
                                      tile_shift=tile_shift, max_window_cells=window_cells)
    dense = dense_fusion(config, grid, chunk_of(batch, widths))
    assert same_bits(state.dense(), dense)
    # exactly the tiles holding a changed cell, or a cell a decay may have left as it was
    changed = np.argwhere(np.any(dense != INTEGRATORS[method].create(*grid.shape), axis=0))
    assert {(int(j) >> tile_shift, int(i) >> tile_shift) for j, i in changed} <= {
        (tj, ti) for tj, ti, _ in state.tiles()}


@pytest.mark.parametrize("tile_shift", [3, 6])
def test_the_tiles_kept_are_exactly_those_the_beams_reach(tile_shift: int) -> None:
    """Decay by m = 0.5 marks every visited cell, so the visited tiles show in the dense grid;
    beams from near the corners leave the grid (197 x 149 cells, no multiple of a tile)."""
    config = load_config(None, ["beam.model=quadratic", "integrator.method=addition",
                                "safety_circle.enabled=false", "decay.kind=constant", "decay.factor=0.5"])
    grid = GridGeometry(0.0, 0.0, RES, 197, 149)
    batch = readings(np.random.default_rng(3), 120, [(3.0, 3.0), (0.4, 14.5), (19.5, 0.3), (19.4, 14.6)],
                     False)
    chunk = chunk_of(batch, np.full(len(batch), 0.5))
    # a grid that starts at 0.5 everywhere, so that a decayed visit changes every cell it touches
    state = TiledState((0.5, 0.5), grid.height, grid.width, tile_shift)
    integration = Integration(state, grid, config)
    integration.integrate(chunk)
    integration.close()
    visited = np.any(state.dense() != 0.5, axis=0)
    want = {(int(j) >> tile_shift, int(i) >> tile_shift) for j, i in np.argwhere(visited)}
    assert {(tj, ti) for tj, ti, _ in state.tiles()} == want


def test_memory_follows_the_area_observed_not_the_bounding_box() -> None:
    """Two clusters of readings 400 m apart at 0.05 m: a box of 8,000 x 8,000 cells (256 MB a
    layer), of which a few tiles are held."""
    config = load_config(None, ["grid.resolution_m=0.05"])
    grid = GridGeometry(0.0, 0.0, 0.05, 8200, 8200)
    batch = readings(np.random.default_rng(5), 400, [(5.0, 5.0), (405.0, 405.0)],
                     config.safety_circle.enabled)
    state, _ = tiled_fusion(config, grid, chunk_of(batch, np.full(len(batch), 0.5)))
    box_tiles = state.tile_rows * state.tile_cols
    # each cluster's beams reach at most 3.5 m (1 m of transducers, 2.5 m of range) around its
    # centre: 7 m = 140 cells a side, three tiles at most but for a straddled edge: 4 x 4 tiles
    assert 2 <= len(state) <= 2 * 4 * 4
    assert len(state) < box_tiles / 500
    assert state.allocated_cells == len(state) * TILE * TILE < grid.width * grid.height / 500


def test_a_call_is_cut_where_its_beams_spread_too_far() -> None:
    config = load_config()
    grid = GridGeometry(0.0, 0.0, RES, 2000, 2000)
    far = readings(np.random.default_rng(8), 6, [(5.0, 5.0), (195.0, 195.0)], True)
    state = TiledState(INTEGRATORS[config.integrator.method].initial, grid.height, grid.width)
    integration = Integration(state, grid, config, max_window_cells=64 * 64 * 16)
    runs = integration._windows(far)
    integration.close()
    jumps = [k for k in range(1, len(far)) if abs(far.sensor_x_m[k] - far.sensor_x_m[k - 1]) > 50]
    assert jumps and [first for first, _, _ in runs] == [0, *jumps]
    for _, _, (tj0, tj1, ti0, ti1) in runs:
        assert (tj1 - tj0) * (ti1 - ti0) <= 16


def test_a_window_too_small_is_grown_and_the_call_run_again(monkeypatch: pytest.MonkeyPatch) -> None:
    """The window comes from the sectors' boxes; were they ever wrong, the kernel's own marks
    would grow it, and the map would still be exact."""
    import sonarmap.integrate as integrate

    config = load_config()
    grid = GridGeometry(0.0, 0.0, RES, 300, 300)
    batch = readings(np.random.default_rng(2), 30, [(10.0, 10.0), (20.0, 20.0)], True)
    chunk = chunk_of(batch, np.full(len(batch), 0.5))
    dense = dense_fusion(config, grid, chunk)
    monkeypatch.setattr(integrate, "beam_tiles", lambda part, *_: np.zeros((4, len(part)), dtype=np.int64)
                        + np.array([[0], [1], [0], [1]]))
    monkeypatch.setattr(integrate, "call_tiles", lambda *_: (0, 1, 0, 1))
    state, _ = tiled_fusion(config, grid, chunk, tile_shift=4)
    assert same_bits(state.dense(), dense)


def test_rows_of_a_tiled_state_are_those_of_its_dense_form() -> None:
    state = TiledState((0.0, 1.0), 21, 13, 2)
    rng = np.random.default_rng(0)
    cells = rng.random((2, 24, 16)).astype(np.float32)
    touched = (rng.random((6, 4)) < 0.5).astype(np.uint8)
    state.store(cells, (0, 6, 0, 4), touched)
    dense = state.dense()
    assert len(state) == int(touched.sum())
    for tj, ti in np.argwhere(touched):
        block = np.s_[:, 4 * tj:min(21, 4 * tj + 4), 4 * ti:min(13, 4 * ti + 4)]
        np.testing.assert_array_equal(dense[block], cells[block])
    untouched = np.kron(1 - touched, np.ones((4, 4), dtype=np.uint8))[:21, :13].astype(bool)
    assert np.all(dense[0][untouched] == 0.0) and np.all(dense[1][untouched] == 1.0)
    for lo, hi in [(0, 21), (3, 9), (20, 21), (4, 8)]:
        np.testing.assert_array_equal(state.rows(lo, hi), dense[:, lo:hi])
    np.testing.assert_array_equal(state.window((1, 3, 1, 4)), np.where(
        np.kron(touched, np.ones((4, 4), dtype=np.uint8))[np.newaxis, 4:12, 4:16] == 1,
        cells[:, 4:12, 4:16], np.array([0.0, 1.0], dtype=np.float32)[:, None, None]))

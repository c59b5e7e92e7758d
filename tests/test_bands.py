"""A band of grid rows fused alone is those rows of the whole grid's fusion (the seam that
sonarmap.cluster runs on); the bands balance the kernel's work; a call's window holds its beams."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sonarmap import integrate
from sonarmap.batch import BeamBatch, beams_from_logs
from sonarmap.config import load_config
from sonarmap.fuse import first_fusion, fuse_logs
from sonarmap.gap import LANES
from sonarmap.grid import GridGeometry
from sonarmap.integrate import Integration, beam_tiles, call_tiles, row_bands, row_work
from sonarmap.integrators import INTEGRATORS
from sonarmap.io import LogOptions, read_log
from sonarmap.sector import sector_rows, sector_spans
from sonarmap.sweep import reach_m
from sonarmap.tiles import TiledState, unknown_state

LAB = Path(__file__).resolve().parents[1] / "samples" / "laboratory.csv"


@pytest.mark.parametrize("settings", [
    [], ["beam.model=quadratic", "integrator.method=addition", "decay.kind=distance"]])
def test_bands_fused_alone_put_together_are_the_whole_grid(settings: list[str]) -> None:
    config = load_config(None, settings)
    log = read_log(LAB, LogOptions(sensor_count=20))
    whole = fuse_logs([log], config)
    chunk = beams_from_logs([log], config, first_fusion([log], config))[1]
    bands = [(0, 17), (17, 18), (18, whole.grid.height)]
    initial = TiledState(INTEGRATORS[config.integrator.method].initial, *whole.grid.shape)
    joined = initial.copy()
    for lo, hi in bands:
        state = initial.copy()
        Integration(state, whole.grid, config, rows=(lo, hi)).integrate(chunk)
        outside = np.ones(whole.grid.height, dtype=bool)
        outside[lo:hi] = False
        assert np.array_equal(state.dense()[:, outside], initial.dense()[:, outside])  # only its rows
        joined.adopt_rows(state, lo, hi)
    assert np.array_equal(joined.dense(), whole.state.dense())
    assert sorted((tj, ti) for tj, ti, _ in joined.tiles()) == sorted(
        (tj, ti) for tj, ti, _ in whole.state.tiles())


def test_row_bands_within_rows_cover_those_rows_once() -> None:
    config = load_config()
    log = read_log(LAB, LogOptions(sensor_count=20))
    grid = fuse_logs([log], config).grid
    batch = beams_from_logs([log], config)[1].batch
    eps, width = config.sensors.max_error_m, config.sensors.beam_width_rad
    bands = row_bands(batch, grid, eps, width, 3, rows=(10, 40))
    assert bands[0][0] == 10 and bands[-1][1] == 40 and len(bands) == 3
    assert all(a[1] == b[0] for a, b in zip(bands, bands[1:], strict=False))
    assert row_bands(batch, grid, eps, width, 1, rows=(10, 40)) == [(10, 40)]


@pytest.mark.parametrize("world", ["laboratory", "office"])
@pytest.mark.parametrize("jobs", [2, 4])
def test_row_bands_balance_the_cells_the_kernel_updates(world: str, jobs: int) -> None:
    """Each band's cell updates, counted by the kernel, within 5% of the mean (1-4% here; the
    estimate from the sectors' circles was 11-52% off on these logs)."""
    config = load_config()
    log = read_log(LAB.with_name(f"{world}.csv"), LogOptions(sensor_count=20))
    grid = fuse_logs([log], config).grid
    chunk = beams_from_logs([log], config)[1]
    bands = row_bands(chunk.batch, grid, config.sensors.max_error_m, chunk.beam_width_rad, jobs)
    assert len(bands) == jobs
    cells = []
    for rows in bands:
        integration = Integration(unknown_state(config.integrator.method, *grid.shape), grid, config,
                                  rows=rows)
        integration.integrate(chunk)
        cells.append(integration.cells)
    assert max(cells) <= 1.05 * sum(cells) / jobs


def test_row_work_spreads_each_sector_over_the_rows_the_kernel_walks() -> None:
    """Per beam: its estimate is its sector's area ω r_max²/2 in cells, spread over the rows
    sector.sector_spans walks (each but the two end rows, where the tent may reach 0, gets a
    share); beams of every direction, echoes and no-echo readings."""
    rng = np.random.default_rng(4)
    grid = GridGeometry(-0.3, 0.2, 0.05, 400, 400)
    count, eps, width = 300, 0.1, 0.5
    echo = rng.random(count) < 0.7
    sx, sy = rng.uniform(7.0, 8.0, count), rng.uniform(7.0, 13.0, count)
    batch = BeamBatch(sx, sy, rng.uniform(-math.pi, math.pi, count), rng.uniform(0.05, 6.0, count),
                      np.ones(count), np.where(echo, 1.0, 0.0), sx, sy, np.full(count, np.inf))
    spans = np.zeros((4, grid.height + LANES), dtype=np.int64)
    touched = np.zeros((-(-grid.height // 64), -(-grid.width // 64)), dtype=np.uint8)
    for k in range(count):
        beam = batch[k:k + 1]
        work = row_work(beam, grid, eps, width, (0, grid.height))
        yaw, r_max = beam.sensor_yaw_rad[0], max(0.0, reach_m(beam.range_m[0], eps, beam.occ_weight[0]))
        ux, uy = math.cos(yaw), math.sin(yaw)
        c, s = math.cos(width / 2), math.sin(width / 2)
        lx, ly, rx, ry = ux * c - uy * s, uy * c + ux * s, ux * c + uy * s, uy * c - ux * s
        first, last = sector_rows(sy[k], r_max, uy, ly, ry, c, grid.origin_y_m, grid.resolution_m,
                                  grid.height)
        j0, j1, _ = sector_spans(spans, touched, sx[k], sy[k], r_max, lx, ly, rx, ry, first, last,
                                 grid.origin_x_m, grid.origin_y_m, grid.resolution_m, grid.width, 0,
                                 grid.height, 6, 0, 0, grid.height, grid.width)
        shared = set(np.flatnonzero(work > 1e-9).tolist())
        assert set(range(j0 + 1, j1)) <= shared <= set(range(j0, j1 + 1))
        assert np.all(work >= -1e-9)
        assert work.sum() == pytest.approx(width / 2 * (r_max / grid.resolution_m) ** 2 if j1 >= j0 else 0)


def test_a_calls_tiles_are_the_union_of_its_beams_tiles() -> None:
    rng = np.random.default_rng(6)
    grid = GridGeometry(-1.3, 0.7, 0.05, 900, 700)
    for count in (1, 2, 50):
        sx, sy = rng.uniform(-5.0, 50.0, count), rng.uniform(-5.0, 40.0, count)
        batch = BeamBatch(sx, sy, rng.uniform(-math.pi, math.pi, count), rng.uniform(0.05, 7.0, count),
                          np.ones(count), (rng.random(count) < 0.5).astype(float), sx, sy,
                          np.full(count, np.inf))
        boxes = beam_tiles(batch, grid, 0.1, 6)
        assert call_tiles(batch, grid, 0.1, 6) == (boxes[0].min(), boxes[1].max(), boxes[2].min(),
                                                   boxes[3].max())


@pytest.mark.parametrize("jobs", [2, 3])
def test_the_estimate_shared_out_among_the_threads_makes_the_map_of_one_job(
        jobs: int, monkeypatch: pytest.MonkeyPatch) -> None:
    """A call's band estimate summed in shares of the beams, one a thread (from
    SHARED_ESTIMATE readings; here from one), is the whole call's estimate but for rounding,
    and the map is one job's bit for bit, with decay too."""
    monkeypatch.setattr(integrate, "SHARED_ESTIMATE", 1)
    config = load_config(None, ["decay.kind=distance"])
    log = read_log(LAB, LogOptions(sensor_count=20))
    grid = fuse_logs([log], config).grid
    chunk = beams_from_logs([log], config)[1]
    eps, width = config.sensors.max_error_m, config.sensors.beam_width_rad
    edges = [len(chunk.batch) * share // jobs for share in range(jobs + 1)]
    shares = sum(row_work(chunk.batch[a:b], grid, eps, width, (0, grid.height))
                 for a, b in zip(edges[:-1], edges[1:], strict=True))
    np.testing.assert_allclose(shares, row_work(chunk.batch, grid, eps, width, (0, grid.height)),
                               rtol=1e-9, atol=1e-9)
    maps, cells = [], []
    for count in (1, jobs):
        integration = Integration(unknown_state(config.integrator.method, *grid.shape), grid, config,
                                  count)
        if count > 1:  # the bands the shares give are the whole estimate's
            assert integration._bands(chunk.batch, width) == row_bands(chunk.batch, grid, eps, width, count)
        integration.integrate(chunk)
        integration.close()
        maps.append(integration.state.dense())
        cells.append(integration.cells)
    np.testing.assert_array_equal(maps[1], maps[0])
    assert cells[1] == cells[0]

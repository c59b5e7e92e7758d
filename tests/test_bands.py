"""A band of grid rows fused alone is those rows of the whole grid's fusion (the seam that
sonarmap.cluster runs on)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sonarmap.batch import beams_from_logs
from sonarmap.config import load_config
from sonarmap.fuse import fuse_logs
from sonarmap.integrate import Integration, row_bands
from sonarmap.integrators import INTEGRATORS
from sonarmap.io import LogOptions, read_log
from sonarmap.tiles import TiledState

LAB = Path(__file__).resolve().parents[1] / "samples" / "laboratory.csv"


@pytest.mark.parametrize("settings", [
    [], ["beam.model=quadratic", "integrator.method=addition", "decay.kind=distance"]])
def test_bands_fused_alone_put_together_are_the_whole_grid(settings: list[str]) -> None:
    config = load_config(None, settings)
    log = read_log(LAB, LogOptions(sensor_count=20))
    whole = fuse_logs([log], config)
    chunk = beams_from_logs([log], config)[1]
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

"""The Dask bench's other scheme, each worker reading the log for its band, makes one process's map."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent / "bench"))

import dask_bench  # noqa: E402

from sonarmap.config import load_config  # noqa: E402
from sonarmap.fuse import fuse, fusions  # noqa: E402

SAMPLES = Path(__file__).resolve().parent.parent / "samples"


def test_bands_read_by_workers_put_together_are_the_one_process_map() -> None:
    config = load_config()  # the default fuses twice: the first fusion's findings reach every band
    assert fusions(config) == 2
    log = SAMPLES / "laboratory.csv"
    one = fuse([log], config)
    height = one.grid.height
    bands = [(0, height // 3), (height // 3, height)]
    state = dask_bench._placed(one.grid, config,
                               [dask_bench._band_read_by_worker(log, config, band) for band in bands])
    assert np.array_equal(state, one.state.dense())

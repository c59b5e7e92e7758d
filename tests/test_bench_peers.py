"""The peers of ``make bench-peers`` that run in pure Python/numba make the update they claim."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent / "bench"))
sys.path.insert(0, str(Path(__file__).resolve().parent / "bench" / "peers"))

from numba_bbox import bbox_sweep  # noqa: E402
from numpy_baseline import numpy_sweep  # noqa: E402
from test_numpy_baseline import ATOL, EPS, OMEGA, RES, RTOL, SHAPE, random_batch, run  # noqa: E402

from sonarmap.config import BeamModelName, IntegratorName  # noqa: E402
from sonarmap.integrators import INTEGRATORS  # noqa: E402

C = 0.95


def test_numba_bbox_loop_makes_the_numpy_baselines_grid() -> None:
    batch = random_batch(np.random.default_rng(11), 40, safety=False)
    method = IntegratorName.BAYES
    constants = (OMEGA, EPS, C, 0.0, 0.0, 1.0, 0, SHAPE[0])
    want, want_cells = run(numpy_sweep(BeamModelName.EXPONENTIAL, method), method, batch, SHAPE,
                           (0.0, 0.0, RES), constants)
    got = INTEGRATORS[method].create(*SHAPE)
    got_cells = bbox_sweep(got, 0.0, 0.0, RES, batch.sensor_x_m, batch.sensor_y_m,
                           batch.sensor_yaw_rad, batch.range_m, batch.empty_weight, batch.occ_weight,
                           OMEGA, EPS, C)
    assert want_cells > 1_000
    assert got_cells == want_cells
    np.testing.assert_allclose(got, want, rtol=RTOL, atol=ATOL)


def test_octomap_fan_spans_the_beam_one_cell_apart() -> None:
    from octomap_peer import fan

    points = fan(1.0, 2.0, 0.3, 4.0, OMEGA, 0.05)
    bearings = np.arctan2(points[:, 1] - 2.0, points[:, 0] - 1.0)
    np.testing.assert_allclose(np.hypot(points[:, 0] - 1.0, points[:, 1] - 2.0), 4.0)
    np.testing.assert_allclose([bearings.min(), bearings.max()], [0.3 - OMEGA / 2, 0.3 + OMEGA / 2])
    gaps = np.hypot(*np.diff(points[:, :2], axis=0).T)
    assert gaps.max() <= 0.05 and len(points) == math.ceil(4.0 * OMEGA / 0.05) + 1
    assert np.all(points[:, 2] == 0.0)

"""The numpy baseline of the benchmark makes the kernel's update, so its ratio is like for like."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "bench"))

from bench import room_grid, room_workload  # noqa: E402
from numpy_baseline import numpy_sweep  # noqa: E402

from sonarmap.batch import BeamBatch  # noqa: E402
from sonarmap.config import (  # noqa: E402
    BeamModelName,
    DecayConfig,
    DecayKind,
    IntegratorName,
    load_config,
)
from sonarmap.decay import decay_parameters  # noqa: E402
from sonarmap.integrate import kernel_constants  # noqa: E402
from sonarmap.integrators import INTEGRATORS, State  # noqa: E402
from sonarmap.sweep import Sweep, build_sweep, whole_grid  # noqa: E402

OMEGA = math.radians(30.0)
EPS = 0.1
C = 0.95
RES = 0.1
SHAPE = (60, 60)
DECAYS = {
    "none": DecayConfig(),
    "constant": DecayConfig(kind=DecayKind.CONSTANT, factor=0.9),
    "distance": DecayConfig(kind=DecayKind.DISTANCE, sigma_m=0.8),
}
# Both round every update to float32 from the same float64 formulas and here agree bit for bit,
# but numpy's SIMD exp, log, arctan2 and tanh need not match numba's libm to the last bit on every
# machine, and one float64 ulp can flip a float32 rounding.  A few float32 ulps over ~30 readings
# stay far below 1e-5; a wrong formula or cell set is far above it (and changes the count).
RTOL = ATOL = 1e-5


def random_batch(rng: np.random.Generator, readings: int, safety: bool) -> BeamBatch:
    """Readings from random poses over the 6 m × 6 m grid; a fifth are no-echo clears.

    With ``safety`` every reading has a safety-circle radius M, else M = inf (off).
    """
    extent_m = SHAPE[1] * RES
    echo = rng.random(readings) < 0.8
    sensor_x, sensor_y = rng.uniform(0.2, extent_m - 0.2, (2, readings))
    return BeamBatch(
        sensor_x_m=sensor_x,
        sensor_y_m=sensor_y,
        sensor_yaw_rad=rng.uniform(-math.pi, math.pi, readings),
        range_m=rng.uniform(0.3, 4.0, readings),
        empty_weight=np.where(echo, 1.0, 0.5),
        occ_weight=np.where(echo, 1.0, 0.0),
        robot_x_m=sensor_x + rng.uniform(-0.3, 0.3, readings),
        robot_y_m=sensor_y + rng.uniform(-0.3, 0.3, readings),
        safe_radius_m=rng.uniform(0.2, 2.0, readings) if safety else np.full(readings, np.inf),
    )


def run(sweep: Sweep, method: IntegratorName, batch: BeamBatch, shape: tuple[int, int],
        place: tuple[float, float, float], constants: tuple[float, ...]) -> tuple[State, int]:
    """A fresh state after ``sweep`` integrated ``batch``, and the cell count it returned."""
    state = INTEGRATORS[method].create(*shape)
    arrays = [getattr(batch, name) for name in BeamBatch.__dataclass_fields__]
    return state, int(sweep(state, *place, *arrays, *constants, *whole_grid(state)))


@pytest.mark.parametrize("safety", [False, True])
@pytest.mark.parametrize("decay", DECAYS)
@pytest.mark.parametrize("method", IntegratorName)
@pytest.mark.parametrize("model", BeamModelName)
def test_baseline_makes_the_kernels_grid(model: BeamModelName, method: IntegratorName,
                                         decay: str, safety: bool) -> None:
    batch = random_batch(np.random.default_rng(7), 30, safety)
    place = (0.0, 0.0, RES)
    constants = (OMEGA, EPS, C, *decay_parameters(DECAYS[decay]), 1.0, 0, SHAPE[0])
    want, want_cells = run(build_sweep(model, method, safety), method, batch, SHAPE, place,
                           constants)
    got, got_cells = run(numpy_sweep(model, method), method, batch, SHAPE, place, constants)
    assert want_cells > 0
    assert got_cells == want_cells
    np.testing.assert_allclose(got, want, rtol=RTOL, atol=ATOL)


def test_baseline_makes_the_kernels_grid_on_the_benchmark_room() -> None:
    config = load_config()
    batch = room_workload(60, config.sensors)
    grid = room_grid(batch, config, 0.05)
    place = (grid.origin_x_m, grid.origin_y_m, grid.resolution_m)
    constants = kernel_constants(config)
    model, method = config.beam.model, config.integrator.method
    want, want_cells = run(build_sweep(model, method), method, batch, grid.shape, place, constants)
    got, got_cells = run(numpy_sweep(model, method), method, batch, grid.shape, place, constants)
    assert got_cells == want_cells
    np.testing.assert_allclose(got, want, rtol=RTOL, atol=ATOL)


def test_room_workload_ranges_reach_the_walls() -> None:
    sensors = load_config().sensors
    batch = room_workload(2_000, sensors)
    assert len(batch) == 2_000
    hit_x = batch.sensor_x_m + batch.range_m * np.cos(batch.sensor_yaw_rad)
    hit_y = batch.sensor_y_m + batch.range_m * np.sin(batch.sensor_yaw_rad)
    on_wall = np.minimum.reduce([hit_x, 10.0 - hit_x, hit_y, 10.0 - hit_y])
    clipped = batch.range_m == sensors.max_range_m
    np.testing.assert_allclose(on_wall[~clipped], 0.0, atol=1e-9)
    assert np.all(on_wall[clipped] >= 0.0)

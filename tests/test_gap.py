"""The gap of a beam: conservative cuts, when skipping pays, the walker with it against the
reference, and leaving the gap alone against giving it the evidence of (0, 0), bit for bit."""

from __future__ import annotations

import dataclasses
import math
import sys
import zlib
from pathlib import Path

import numba
import numpy as np
import pytest
from reference import fuse_reference, random_readings
from test_sweep import DECAYS, EPS, OMEGA, C, batch_of, run_kernel

from sonarmap.batch import BeamBatch
from sonarmap.config import BeamModelName, IntegratorName, load_config
from sonarmap.decay import decay_parameters
from sonarmap.gap import LEFT_GAP_CELLS_PER_ROW, MARGIN, PLACED_GAP_CELLS_PER_ROW, gap_cuts, gap_pays
from sonarmap.integrate import kernel_constants
from sonarmap.integrators import INTEGRATORS
from sonarmap.sector import sector_bounds
from sonarmap.sweep import _FASTMATH, compose_sweep, whole_grid

sys.path.insert(0, str(Path(__file__).resolve().parent / "bench"))

import bench  # noqa: E402


def squared_distances(x0: float, dy: float, res: float, n: int) -> np.ndarray:
    """Each cell's δ² as the walker computes it (float64)."""
    dx = x0 + np.arange(n) * res
    return dx * dx + dy * dy


@pytest.mark.parametrize("seed", range(40))
def test_gap_cuts_hold_only_cells_between_the_circles_and_miss_none_beyond_the_margin(seed) -> None:
    rng = np.random.default_rng(seed)
    res = rng.choice([0.02, 0.05, 0.1])
    n = int(rng.integers(0, 300))
    x0, dy = rng.uniform(-3.0, 3.0), rng.uniform(-3.0, 3.0)
    end, gap_end = sorted(rng.uniform(-0.5, 4.0, 2))
    c0, c1, c2, c3 = gap_cuts(x0, dy, res, n, end, gap_end)
    assert 0 <= c0 <= c1 <= c2 <= c3 <= n
    dist_sq = squared_distances(x0, dy, res, n)
    in_gap = np.zeros(n, dtype=bool)
    in_gap[c0:c1] = in_gap[c2:c3] = True
    end_sq = end * end if end >= 0.0 else -1.0
    # every cell put in the gap lies beyond the empty region and within R - ε ...
    assert np.all(dist_sq[in_gap] > end_sq) and np.all(dist_sq[in_gap] <= gap_end * gap_end)
    # ... and only cells within the margin of either circle are left out of it
    surely = (dist_sq > end_sq * (1 + 2 * MARGIN)) & (dist_sq <= gap_end * gap_end * (1 - 2 * MARGIN))
    assert np.all(in_gap[surely])


def test_no_gap_without_a_confined_circle_inside_the_reading() -> None:
    assert gap_cuts(0.0, 0.0, 0.1, 50, 2.0, 2.0) == (50, 50, 50, 50)
    assert gap_cuts(0.0, 0.0, 0.1, 50, 2.0, -1.0) == (50, 50, 50, 50)
    assert gap_cuts(0.0, 5.0, 0.1, 50, 1.0, 3.0) == (50, 50, 50, 50)  # the row misses the disk
    # the row through the transducer: cells 0.05 .. 0.95 m from it lie in the empty region
    assert gap_cuts(0.05, 0.0, 0.1, 50, 0.95, 2.0) == (0, 0, 10, 20)


def test_skipping_the_gap_pays_only_for_a_wide_gap_of_many_cells_per_row() -> None:
    # 0.5·ω·(1.5² - 0.35²)/Δ² = 1,392 gap cells at 0.02 m, 55.7 at 0.1 m
    placed, left = PLACED_GAP_CELLS_PER_ROW, LEFT_GAP_CELLS_PER_ROW
    assert gap_pays(0.35, 1.5, OMEGA, 0.02, 50, placed)
    assert not gap_pays(0.35, 1.5, OMEGA, 0.1, 10, placed)
    assert gap_pays(0.35, 1.5, OMEGA, 0.1, 6, 9.0) and not gap_pays(0.35, 1.5, OMEGA, 0.1, 6, 9.5)
    assert left < placed  # leaving the gap alone costs less than placing its evidence
    assert not gap_pays(1.5, 1.5, OMEGA, 0.02, 1, left)
    assert not gap_pays(0.35, -1.0, OMEGA, 0.02, 1, left)


READINGS = [  # long beams near the x axis with a small safe radius: wide gaps, few rows
    {"sx": 0.3, "sy": 1.0, "yaw": yaw, "r": 1.6, "we": 1.0, "wo": 1.0, "rx": 0.5, "ry": 1.1,
     "m": 0.45} for yaw in (-0.1, 0.0, 0.12)
] + [{"sx": 0.35, "sy": 0.95, "yaw": 0.05, "r": 1.5, "we": 0.5, "wo": 0.0, "rx": 0.5, "ry": 1.1,
      "m": 0.4}]


@pytest.mark.parametrize("model", list(BeamModelName))
@pytest.mark.parametrize("method", list(IntegratorName))
@pytest.mark.parametrize("decay", [(0.0, 0.0), (0.3, 2.0)])
def test_kernel_skipping_the_gap_matches_the_reference(model, method, decay) -> None:
    """At 0.02 m these beams' gaps pay to skip (checked with an upper bound on their rows);
    decay still reaches every gap cell.  Same tolerance as tests/test_sweep.py."""
    res, shape = 0.02, (100, 100)
    for reading in READINGS:
        reach = reading["r"] + EPS if reading["wo"] > 0 else reading["r"] - EPS
        # the sector spans y from its right edge's end to its left edge's (|yaw| < ω/2)
        height = reach * (math.sin(reading["yaw"] + OMEGA / 2) - math.sin(reading["yaw"] - OMEGA / 2))
        rows = math.ceil(height / res) + 1
        assert gap_pays(min(reading["r"], reading["m"]) - EPS, reading["r"] - EPS, OMEGA, res, rows,
                        PLACED_GAP_CELLS_PER_ROW)
    state, cells = run_kernel(model, method, READINGS, shape, res, decay, confine=True, safety=True)
    expected = INTEGRATORS[method].create(*shape).astype(np.float64)
    expected_cells = fuse_reference(expected, 0.0, 0.0, res, READINGS, model.value, method.value,
                                    OMEGA, EPS, C, *decay, confine=True)
    assert cells == expected_cells
    np.testing.assert_allclose(state, expected, rtol=1e-5, atol=1e-5)


def zero_evidence_update(method: IntegratorName):  # type: ignore[no-untyped-def]
    """A compiled function updating every cell of a state once with the evidence of (0, 0), as
    the walker would (its flags, its inlined evidence and update); returns the evidence."""
    evidence32, update = INTEGRATORS[method].evidence32, INTEGRATORS[method].update

    @numba.njit(fastmath=_FASTMATH)
    def apply(state, confidence):  # type: ignore[no-untyped-def]
        e0, e1 = evidence32(np.float32(0.0), np.float32(0.0), confidence)
        for i in range(state.shape[2]):
            update(state, 0, i, e0, e1)
        return e0, e1
    return apply


def states_of(method: IntegratorName) -> np.ndarray:
    """Cell states an integrator holds: Bayes' any float32 log-odds, the addition's p in [0, 1];
    subnormals, the extremes and +0, and no -0 (see ``zero_evidence_is_identity``)."""
    tiny = np.float32(np.finfo(np.float32).smallest_subnormal)
    values = [0.0, tiny, 3 * tiny, np.finfo(np.float32).tiny, 1e-30, 0.5, 1.0 - 2**-24, 1.0]
    values += list(np.random.default_rng(1).uniform(0.0, 1.0, 200))
    if method == IntegratorName.BAYES:
        values += [-v for v in values[1:]] + [2.94, -2.94, 1e30, -1e30, np.finfo(np.float32).max,
                                               -np.finfo(np.float32).max]
    layers = len(INTEGRATORS[method].layers)
    return np.tile(np.array(values, dtype=np.float32), (layers, 1, 1))


@pytest.mark.parametrize("method", list(IntegratorName))
@pytest.mark.parametrize("confidence", [0.51, 0.7, 0.95, 0.99])
def test_the_evidence_of_nothing_changes_no_cell_where_the_integrator_says_so(method, confidence) -> None:
    """The walker leaves a gap alone (no decay) on the strength of ``zero_evidence_is_identity``:
    checked here on its own evidence and update, compiled with its flags."""
    integrator = INTEGRATORS[method]
    assert integrator.zero_evidence_is_identity
    state = states_of(method)
    before = state.copy()
    e0, e1 = zero_evidence_update(method)(state, np.float32(confidence))
    assert np.float32(e0).tobytes() == np.float32(e1).tobytes() == np.float32(0.0).tobytes()  # +0
    assert np.array_equal(state.view(np.uint32), before.view(np.uint32))


def run_composed(integrator, model, safety, readings_arrays, shape, origin, res, constants):
    state = integrator.create(*shape)
    cells = compose_sweep(model, integrator, safety)(state, *origin, res, *readings_arrays, *constants,
                                                     *whole_grid(state))
    return state, cells


def assert_gap_left_alone_as_if_updated(model, method, safety, arrays, shape, origin, res, constants):
    """The walker against itself with the gap's evidence placed and updated (the integrator
    told its evidence of (0, 0) may change a cell), bit for bit, and no cell -0."""
    integrator = INTEGRATORS[method]
    placing = dataclasses.replace(integrator, zero_evidence_is_identity=False)
    left, cells = run_composed(integrator, model, safety, arrays, shape, origin, res, constants)
    placed, placed_cells = run_composed(placing, model, safety, arrays, shape, origin, res, constants)
    assert cells == placed_cells
    assert np.array_equal(left.view(np.uint32), placed.view(np.uint32))
    assert np.any(left != integrator.create(*shape))
    if constants[3] == 0.0:  # no decay: no state is -0
        assert not np.any(np.signbit(left) & (left == 0.0))


def arrays_of(batch: BeamBatch) -> list[np.ndarray]:
    return [getattr(batch, name) for name in BeamBatch.__dataclass_fields__]


@pytest.mark.parametrize("model", list(BeamModelName))
@pytest.mark.parametrize("method", list(IntegratorName))
@pytest.mark.parametrize("decay", ["none", "distance"])
def test_leaving_the_gap_alone_is_updating_it_on_the_tests_cases(model, method, decay) -> None:
    a, k = decay_parameters(DECAYS[decay])
    rng = np.random.default_rng(zlib.crc32(f"{model}-{method}-{decay}".encode()))
    for readings, shape, res in ((READINGS, (100, 100), 0.02),
                                 (random_readings(rng, 25, extent_m=3.0, safety=True), (30, 30), 0.1),
                                 (random_readings(rng, 25, extent_m=3.0, safety=True), (60, 60), 0.05)):
        for confine in (0.0, 1.0):
            assert_gap_left_alone_as_if_updated(model, method, True, arrays_of(batch_of(readings)), shape,
                                                (0.0, 0.0), res, (OMEGA, EPS, C, a, k, confine, 0, shape[0]))


@pytest.mark.parametrize("method", list(IntegratorName))
@pytest.mark.parametrize("safety", [False, True])
@pytest.mark.parametrize("res", [0.1, 0.05, 0.02])
def test_leaving_the_gap_alone_is_updating_it_on_the_bench_room(method, safety, res) -> None:
    """The bench's workload (default config), 200 readings; with the circle, most of their gaps
    are wide enough to be left alone (checked with an upper bound on each beam's rows)."""
    config = load_config()
    batch = bench.room_workload(200, config.sensors)
    if safety:
        batch = bench.with_safety_circle(batch, config.sensors, config.safety_circle.window_s)
        wide = 0
        for i in range(len(batch)):
            _, _, y_lo, y_hi = sector_bounds(batch[i:i + 1], config.sensors.beam_width_rad, EPS)
            r, m = batch.range_m[i], batch.safe_radius_m[i]
            wide += gap_pays(min(r, m) - EPS, r - EPS, config.sensors.beam_width_rad, res,
                             math.ceil((y_hi - y_lo) / res) + 1, LEFT_GAP_CELLS_PER_ROW)
        assert wide >= 0.4 * len(batch)
    grid = bench.room_grid(batch, config, res)
    assert_gap_left_alone_as_if_updated(BeamModelName.EXPONENTIAL, method, safety, arrays_of(batch),
                                        (grid.height, grid.width), (grid.origin_x_m, grid.origin_y_m),
                                        res, kernel_constants(config))

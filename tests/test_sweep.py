"""The cone walker: sector geometry by hand, and the kernel against the slow reference."""

from __future__ import annotations

import math
import zlib

import numpy as np
import pytest
from reference import fuse_reference, random_readings

from sonarmap.batch import BeamBatch
from sonarmap.config import BeamModelName, DecayConfig, DecayKind, IntegratorName
from sonarmap.decay import decay_parameters
from sonarmap.gap import LANES
from sonarmap.integrators import INTEGRATORS
from sonarmap.sector import centre_span, sector_bounds, sector_interval, sector_rows, sector_spans
from sonarmap.sweep import build_sweep, whole_grid

OMEGA = math.radians(30.0)
EPS = 0.1
C = 0.95


def unit(angle: float) -> tuple[float, float]:
    return math.cos(angle), math.sin(angle)


def test_sector_interval_of_a_right_angle_beam_along_x() -> None:
    lx, ly = unit(math.radians(45))
    rx, ry = unit(math.radians(-45))
    assert sector_interval(0.0, 1.0, lx, ly, rx, ry) == pytest.approx((0.0, 1.0))
    # on y = 0.5 the left edge starts the interval at x = 0.5 and the circle ends it at sqrt(0.75)
    assert sector_interval(0.5, 1.0, lx, ly, rx, ry) == pytest.approx((0.5, math.sqrt(0.75)))
    assert sector_interval(-0.5, 1.0, lx, ly, rx, ry) == pytest.approx((0.5, math.sqrt(0.75)))
    lo, hi = sector_interval(1.5, 1.0, lx, ly, rx, ry)
    assert lo > hi  # the line misses the circle


def test_sector_interval_of_a_beam_pointing_up_and_with_a_horizontal_edge() -> None:
    lx, ly = unit(math.radians(90 + 15))
    rx, ry = unit(math.radians(90 - 15))
    lo, hi = sector_interval(2.0, 3.0, lx, ly, rx, ry)
    assert (lo, hi) == pytest.approx((-2.0 * math.tan(OMEGA / 2), 2.0 * math.tan(OMEGA / 2)))
    lo, hi = sector_interval(-1.0, 3.0, lx, ly, rx, ry)
    assert lo > hi  # behind the transducer
    # a beam from 0 to 90 degrees: its right edge is the +x axis itself
    lx, ly = unit(math.radians(90))
    lo, hi = sector_interval(0.0, 2.0, lx, ly, 1.0, 0.0)
    assert (lo, hi) == pytest.approx((0.0, 2.0))
    lo, hi = sector_interval(-0.1, 2.0, lx, ly, 1.0, 0.0)
    assert lo > hi


def test_centre_span_takes_cells_whose_centres_lie_inside_and_clips_to_the_grid() -> None:
    # cells of 0.1 m from x = 0: centres 0.05, 0.15, ...
    assert centre_span(0.05, 0.25, 0.0, 0.1, 100) == (0, 2)
    assert centre_span(0.06, 0.24, 0.0, 0.1, 100) == (1, 1)
    assert centre_span(-5.0, 0.24, 0.0, 0.1, 100) == (0, 1)
    assert centre_span(9.0, 20.0, 0.0, 0.1, 100) == (90, 99)
    first, last = centre_span(0.06, 0.14, 0.0, 0.1, 100)
    assert first > last


def batch_of(readings: list[dict]) -> BeamBatch:
    def column(key: str) -> np.ndarray:
        return np.array([r[key] for r in readings], dtype=np.float64)
    return BeamBatch(column("sx"), column("sy"), column("yaw"), column("r"), column("we"),
                     column("wo"), column("rx"), column("ry"), column("m"))


def run_kernel(model, method, readings, shape, res, decay=(0.0, 0.0), confine=False,
               safety=False, rows=None) -> tuple[np.ndarray, int]:
    state = INTEGRATORS[method].create(*shape)
    batch = batch_of(readings)
    arrays = [getattr(batch, name) for name in BeamBatch.__dataclass_fields__]
    row_lo, row_hi = (0, shape[0]) if rows is None else rows
    cells = build_sweep(model, method, safety)(state, 0.0, 0.0, res, *arrays, OMEGA, EPS, C, *decay,
                                       float(confine), row_lo, row_hi, *whole_grid(state))
    return state, cells


DECAYS = {
    "none": DecayConfig(),
    "constant": DecayConfig(kind=DecayKind.CONSTANT, factor=0.9),
    "distance": DecayConfig(kind=DecayKind.DISTANCE, sigma_m=0.3),
}


@pytest.mark.parametrize("model", list(BeamModelName))
@pytest.mark.parametrize("method", list(IntegratorName))
@pytest.mark.parametrize("decay", list(DECAYS))
@pytest.mark.parametrize("safety", ["model", "safety_circle", "safety_circle_confined"])
def test_kernel_matches_the_reference_on_random_readings(model, method, decay, safety) -> None:
    """float32 state and evidence against a float64 reference: float32 keeps 24 bits (6e-8
    relative); the evidence's float32 series are within 5e-7 (tests/test_vecmath.py) and
    its geometry comes from float64 (δ - R without cancellation), and a cell here takes at
    most a few dozen updates, so 1e-5 bounds the accumulated rounding.  (Measured over
    these cases with 25 and 60 readings: at most 1.2e-6 for Bayes, 2.7e-7 for addition, with
    the minimax polynomials and one-division 2·atanh of vecmath; 1.5e-6 and 3e-7 with the
    former Taylor series, 6e-7 and 1.1e-7 with the former float64 evidence; with 25 readings,
    9.0e-7 and 3.0e-7 with tan(θ/2) and δ - R from one division, vecmath.two_quotients32.)"""
    rng = np.random.default_rng(zlib.crc32(f"{model}-{method}-{decay}-{safety}".encode()))
    res, shape = 0.1, (30, 30)
    readings = random_readings(rng, 25, extent_m=3.0, safety=safety != "model")
    a, k = decay_parameters(DECAYS[decay])
    confine = safety == "safety_circle_confined"
    state, cells = run_kernel(model, method, readings, shape, res, (a, k), confine,
                              safety != "model")
    expected = INTEGRATORS[method].create(*shape).astype(np.float64)
    expected_cells = fuse_reference(expected, 0.0, 0.0, res, readings, model.value, method.value,
                                    OMEGA, EPS, C, a, k, confine)
    assert cells == expected_cells
    np.testing.assert_allclose(state, expected, rtol=1e-5, atol=1e-5)
    assert np.any(state != INTEGRATORS[method].create(*shape))


def test_kernel_touches_only_cells_inside_the_beam() -> None:
    """Decay marks every visited cell, even those with no evidence; none lies outside."""
    res, shape = 0.05, (80, 80)
    reading = {"sx": 2.0, "sy": 2.0, "yaw": 0.7, "r": 1.5, "we": 1.0, "wo": 1.0,
               "rx": 2.0, "ry": 2.0, "m": math.inf}
    state = np.full((2, *shape), 0.5, dtype=np.float32)  # so that decay by 0.5 shows
    batch = batch_of([reading])
    arrays = [getattr(batch, name) for name in BeamBatch.__dataclass_fields__]
    cells = build_sweep(BeamModelName.QUADRATIC, IntegratorName.ADDITION)(
        state, 0.0, 0.0, res, *arrays, OMEGA, EPS, C, 0.5, 0.0, 0.0, 0, shape[0], *whole_grid(state))
    touched = np.argwhere(np.any(state != 0.5, axis=0))
    inside = np.zeros(shape, dtype=bool)
    for j in range(shape[0]):
        for i in range(shape[1]):
            dx, dy = (i + 0.5) * res - 2.0, (j + 0.5) * res - 2.0
            bearing = math.atan2(dy, dx) - 0.7
            inside[j, i] = (math.hypot(dx, dy) <= 1.6
                            and abs(math.atan2(math.sin(bearing), math.cos(bearing))) <= OMEGA / 2)
    assert all(inside[j, i] for j, i in touched)
    assert cells == np.count_nonzero(inside) == len(touched)


def test_a_no_echo_reading_shorter_than_its_error_touches_nothing() -> None:
    for yaw in (0.0, 1.0, 2.5, -2.0):
        reading = {"sx": 1.0, "sy": 1.0, "yaw": yaw, "r": 0.05, "we": 0.5, "wo": 0.0,
                   "rx": 1.0, "ry": 1.0, "m": math.inf}
        state, cells = run_kernel(BeamModelName.QUADRATIC, IntegratorName.ADDITION, [reading],
                                  (20, 20), 0.1, (0.5, 0.0))
        assert cells == 0 and not state.any()


def test_readings_beyond_the_grid_are_clipped() -> None:
    reading = {"sx": -1.0, "sy": 0.5, "yaw": 0.0, "r": 3.0, "we": 1.0, "wo": 1.0,
               "rx": -1.0, "ry": 0.5, "m": math.inf}
    state, cells = run_kernel(BeamModelName.EXPONENTIAL, IntegratorName.BAYES, [reading],
                              (10, 10), 0.1)
    assert cells > 0
    assert np.all(np.isfinite(state))


def test_sector_bounds_contain_every_cell_a_reading_touches() -> None:
    rng = np.random.default_rng(7)
    readings = random_readings(rng, 40, extent_m=3.0)
    for reading in readings:
        state, _ = run_kernel(BeamModelName.QUADRATIC, IntegratorName.ADDITION, [reading],
                              (30, 30), 0.1)
        x0, x1, y0, y1 = sector_bounds(batch_of([reading]), OMEGA, EPS)
        for j, i in np.argwhere(state[0] + state[1] > 0):
            x, y = (i + 0.5) * 0.1, (j + 0.5) * 0.1
            assert x0 - 1e-9 <= x <= x1 + 1e-9 and y0 - 1e-9 <= y <= y1 + 1e-9


def test_sector_spans_count_each_windowed_rows_cells_and_none_past_the_window() -> None:
    """spans[3, j] is the clipped span's count of cells, the counts sum to the cells returned, and
    the padding rows the loops run into (up to LANES past the window's last row) count none."""
    rng = np.random.default_rng(11)
    height, width, res = 60, 70, 0.1
    for _ in range(200):
        sx, sy = rng.uniform(0.0, width * res), rng.uniform(0.0, height * res)
        yaw, r_max = rng.uniform(-math.pi, math.pi), rng.uniform(0.05, 4.0)
        ux, uy = unit(yaw)
        c, s = math.cos(OMEGA / 2), math.sin(OMEGA / 2)
        lx, ly, rx, ry = ux * c - uy * s, uy * c + ux * s, ux * c + uy * s, uy * c - ux * s
        first, last = sector_rows(sy, r_max, uy, ly, ry, c, 0.0, res, height)
        row_offset, col_offset = int(rng.integers(0, 20)), int(rng.integers(0, 20))
        rows = int(rng.integers(1, height - row_offset + 1))
        cols = int(rng.integers(1, width - col_offset + 1))
        spans = np.full((4, height + LANES), -7, dtype=np.int64)
        touched = np.zeros((1, 2), dtype=np.uint8)
        j0, j1, cells = sector_spans(spans, touched, sx, sy, r_max, lx, ly, rx, ry, first, last, 0.0,
                                     0.0, res, width, 0, height, 6, row_offset, col_offset, rows, cols)
        counts = spans[3, j0:j1 + 1]
        assert np.array_equal(counts, np.maximum(0, spans[1, j0:j1 + 1] - spans[0, j0:j1 + 1] + 1))
        assert counts.sum() == cells
        if j1 >= j0:  # the rows the clip's loop ran into: up to a whole vector of rows
            past = spans[3, j1 + 1:j0 + (j1 - j0 + LANES) // LANES * LANES]
            assert not past.any()


def test_walkers_of_earlier_sources_are_removed_unless_recent(tmp_path) -> None:
    import os
    import time

    from sonarmap.kernel_cache import STALE_AFTER_S, WALKER_CACHE_PREFIX, _remove_stale_walkers
    old, recent = tmp_path / f"{WALKER_CACHE_PREFIX}0001", tmp_path / f"{WALKER_CACHE_PREFIX}0002"
    other = tmp_path / "score._flood-103.py311.nbi"
    for directory in (old, recent):
        directory.mkdir()
        (directory / "sweep.nbi").write_bytes(b"index")
    other.write_bytes(b"index")
    long_ago = time.time() - 2 * STALE_AFTER_S
    os.utime(old, (long_ago, long_ago))
    _remove_stale_walkers(tmp_path)
    assert not old.exists()
    assert (recent / "sweep.nbi").exists() and other.exists()

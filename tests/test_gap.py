"""The gap of a beam: conservative cuts, when skipping pays, and the walker with it against the reference."""

from __future__ import annotations

import math

import numpy as np
import pytest
from reference import fuse_reference
from test_sweep import EPS, OMEGA, C, run_kernel

from sonarmap.config import BeamModelName, IntegratorName
from sonarmap.gap import MARGIN, gap_cuts, gap_pays
from sonarmap.integrators import INTEGRATORS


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
    # 0.5·ω·(1.5² - 0.35²)/Δ² = 1,392 gap cells at 0.02 m, 56 at 0.1 m
    assert gap_pays(0.35, 1.5, OMEGA, 0.02, 50)
    assert not gap_pays(0.35, 1.5, OMEGA, 0.1, 10)
    assert not gap_pays(1.5, 1.5, OMEGA, 0.02, 1)
    assert not gap_pays(0.35, -1.0, OMEGA, 0.02, 1)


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
        assert gap_pays(min(reading["r"], reading["m"]) - EPS, reading["r"] - EPS, OMEGA, res, rows)
    state, cells = run_kernel(model, method, READINGS, shape, res, decay, confine=True, safety=True)
    expected = INTEGRATORS[method].create(*shape).astype(np.float64)
    expected_cells = fuse_reference(expected, 0.0, 0.0, res, READINGS, model.value, method.value,
                                    OMEGA, EPS, C, *decay, confine=True)
    assert cells == expected_cells
    np.testing.assert_allclose(state, expected, rtol=1e-5, atol=1e-5)

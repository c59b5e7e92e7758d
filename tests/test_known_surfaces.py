"""Corroborated echoes (sonarmap.heuristics.known_surfaces), on hand-built first-pass maps."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sonarmap.first_pass import FirstPass
from sonarmap.grid import GridGeometry
from sonarmap.heuristics.known_surfaces import known_surface_radii, known_surface_reach_reference

RES, EPS, OMEGA = 0.1, 0.1, math.radians(30.0)
SENSOR = (1.0, 3.0)  # looking along +x, the lobe ±15°


def raised(occupied_cells: list[tuple[int, int]], range_m: float, safe_m: float = 1.0,
           echo: bool = True) -> float:
    """M after the known surfaces of a 6 m x 6 m map with the given (row, column) cells occupied."""
    occupied = np.zeros((60, 60), dtype=bool)
    for j, i in occupied_cells:
        occupied[j, i] = True
    out = known_surface_radii(np.array([SENSOR[0]]), np.array([SENSOR[1]]), np.zeros(1),
                              np.array([range_m]), np.array([OMEGA]), np.array([safe_m]),
                              np.array([echo]), occupied, 0, 0.0, 0.0, RES, EPS)
    return float(out[0])


WALL = [(j, 40) for j in range(60)]  # cells of x in [4.0, 4.1): a wall 3 m ahead


def test_an_echo_on_a_found_surface_keeps_its_emptiness_up_to_r() -> None:
    assert raised(WALL, 3.0) == 3.0  # M = 1 m raised to R: the kernel's emptiness ends at R - ε


def test_an_echo_where_no_surface_was_found_keeps_m() -> None:
    assert raised([], 3.0) == 1.0
    # a multiple reflection: 5 m, though the wall found 3 m ahead is in the lobe; its arc
    # (x = 6 m) lies on nothing found
    assert raised(WALL, 5.0) == 1.0


HALF_DIAGONAL = RES / math.sqrt(2.0)


def test_a_surface_found_in_the_lobe_ends_the_emptiness_there() -> None:
    # an occupied cell on the axis, x in [2.5, 2.6): its nearest possible point, its centre
    # (2.55, 3.05) less half its diagonal
    assert raised([*WALL, (30, 25)], 3.0) == pytest.approx(math.hypot(1.55, 0.05) - HALF_DIAGONAL)
    # the same cell off the lobe (its centre 31.5° off the axis, its corner 29°): no effect
    assert raised([*WALL, (20, 25)], 3.0) == 3.0
    # a cell whose centre is outside the lobe (16.2° off) but whose corner is inside ends it
    assert raised([*WALL, (25, 25)], 3.0) == pytest.approx(math.hypot(1.55, 0.45) - HALF_DIAGONAL)
    # a corroborated echo 5 m away, with the wall found 3 m ahead across its whole lobe:
    # the wall bounds it, whatever lies on its arc
    bounded = raised([*WALL, *[(j, 60 - 1) for j in range(60)]], 5.0 - 0.05)
    assert bounded == pytest.approx(math.hypot(3.05, 0.05) - HALF_DIAGONAL)


def test_cells_of_the_echos_own_band_do_not_end_it() -> None:
    # centres 2.85 m and 2.75 m away on the axis; the band starts R - ε - Δ/√2 = 2.829 m out
    assert raised([*WALL, (30, 38)], 3.0) == 3.0
    assert raised([*WALL, (30, 37)], 3.0) == pytest.approx(math.hypot(2.75, 0.05) - HALF_DIAGONAL)


def test_m_is_never_lowered_and_readings_without_an_echo_are_left_alone() -> None:
    assert raised([*WALL, (30, 12)], 3.0, safe_m=2.0) == 2.0  # the cell at 0.2 m: F < M
    assert raised(WALL, 3.0, safe_m=3.0) == 3.0
    assert raised(WALL, 7.0, safe_m=math.inf, echo=False) == math.inf


def test_a_band_of_rows_gives_the_whole_grids_radii_bit_for_bit() -> None:
    rng = np.random.default_rng(4)
    occupied = rng.random((60, 60)) < 0.05
    n = 200
    x, y = rng.uniform(0.5, 5.5, n), rng.uniform(2.0, 4.0, n)
    yaw, ranges = rng.uniform(-math.pi, math.pi, n), rng.uniform(0.3, 1.5, n)
    args = (x, y, yaw, ranges, np.full(n, OMEGA), np.full(n, 0.25), np.ones(n, dtype=bool))
    whole = known_surface_radii(*args, occupied, 0, 0.0, 0.0, RES, EPS)
    band = known_surface_radii(*args, occupied[3:57], 3, 0.0, 0.0, RES, EPS)  # rows 0.3..5.7 m
    assert np.array_equal(whole, band) and np.count_nonzero(whole > 0.25) > 20


def test_the_first_pass_reads_every_row_a_reading_needs_whatever_its_chunk() -> None:
    # FirstPass.raised_radii reads only the band of rows its echoes' circles reach; a reading
    # alone in its chunk must get the radius it gets from the whole grid.  With ε well under a
    # cell (0.02 m, Δ 0.25 m) a cell half a diagonal beyond R + ε/2 lies outside R + ε.
    rng = np.random.default_rng(1)
    res, eps = 0.25, 0.02
    occupied = rng.random((40, 40)) < 0.3
    first = FirstPass(GridGeometry(0.0, 0.0, res, 40, 40), lambda lo, hi: occupied[lo:hi], None)
    n = 3000
    x, y = rng.uniform(3.0, 7.0, n), rng.uniform(3.0, 7.0, n)
    yaw, ranges = -0.5 * math.pi + rng.uniform(-0.2, 0.2, n), rng.uniform(0.3, 2.5, n)
    one = np.ones(1, dtype=bool)
    alone = np.array([first.raised_radii((x[k:k + 1], y[k:k + 1], yaw[k:k + 1]), ranges[k:k + 1],
                                         OMEGA, np.full(1, 0.1), one, eps)[0] for k in range(n)])
    whole = known_surface_radii(x, y, yaw, ranges, np.full(n, OMEGA), np.full(n, 0.1),
                                np.ones(n, dtype=bool), occupied, 0, 0.0, 0.0, res, eps)
    assert np.array_equal(alone, whole) and np.count_nonzero(whole > 0.1) > 100


def fast_and_plain(x: np.ndarray, y: np.ndarray, yaw: np.ndarray, ranges: np.ndarray,
                   occupied: np.ndarray, res: float, eps: float, row_offset: int = 0
                   ) -> tuple[np.ndarray, np.ndarray]:
    """F of each reading by the compiled search and by its plain definition (M = 0: F itself)."""
    n = x.size
    fast = known_surface_radii(x, y, yaw, ranges, np.full(n, OMEGA), np.zeros(n), np.ones(n, dtype=bool),
                               occupied, row_offset, 0.0, 0.0, res, eps)
    plain = np.array([known_surface_reach_reference(x[k], y[k], yaw[k], ranges[k], 0.5 * OMEGA, eps,
                                                    occupied, row_offset, 0.0, 0.0, res)
                      for k in range(n)])
    return fast, plain


@pytest.mark.parametrize("density", [0.03, 0.3, 0.7])
def test_the_search_equals_the_plain_definition_on_random_maps(density: float) -> None:
    rng = np.random.default_rng(7)
    occupied = rng.random((50, 70)) < density
    n = 400
    x, y = rng.uniform(-0.5, 7.5, n), rng.uniform(-0.5, 5.5, n)
    yaw, ranges = rng.uniform(-math.pi, math.pi, n), rng.uniform(0.05, 3.0, n)
    fast, plain = fast_and_plain(x, y, yaw, ranges, occupied[5:45], 0.1, 0.08, row_offset=5)
    assert fast.tobytes() == plain.tobytes()
    # both answers occur, and reaches below R
    assert np.count_nonzero(plain == 0.0) > 20 and np.count_nonzero((plain > 0) & (plain < ranges)) > 20


def test_the_search_equals_the_plain_definition_on_the_lobes_edge() -> None:
    # one occupied cell (centre (3.05, 2.05)); sensors 2 m from it, their axes turned so that the
    # centre lies within a few ulps of ω/2 off the axis (where the arcsine and cosine are skipped
    # no more) and of ω/2 + asin(r/δ) (the exact test's edge), each side
    occupied = np.zeros((40, 60), dtype=bool)
    occupied[20, 30] = True
    cx, cy, delta = 3.05, 2.05, 2.0
    r = RES / math.sqrt(2.0)
    x, y, yaw = [], [], []
    for bearing in np.linspace(0.0, 2.0 * math.pi, 13)[:-1]:
        sx, sy = cx - delta * math.cos(bearing), cy - delta * math.sin(bearing)
        to_cell = math.atan2(cy - sy, cx - sx)
        for off in (0.5 * OMEGA, 0.5 * OMEGA + math.asin(r / math.hypot(cx - sx, cy - sy))):
            for side in (-1.0, 1.0):
                edge = to_cell - side * off
                for ulps in range(-4, 5):
                    x.append(sx)
                    y.append(sy)
                    yaw.append(edge + ulps * math.ulp(edge))
    n = len(x)
    fast, plain = fast_and_plain(np.array(x), np.array(y), np.array(yaw), np.full(n, delta), occupied,
                                 RES, EPS)
    assert fast.tobytes() == plain.tobytes()
    assert 0 < np.count_nonzero(plain) < n  # edges on both sides of the exact test among them


def test_the_search_equals_the_plain_definition_at_the_arcs_and_bands_ends_and_the_r_cap() -> None:
    # a cell straight ahead (δ exact: dy = 0), R a few ulps around the values that put it at the
    # arc's outer end (δ - r = R + ε/2), its inner end (δ + r = R - ε/2) and the echo's own band's
    # end (δ = R - ε - r); then with a cell 2.25 m ahead too, on the arc of the readings near the
    # band's end: F there is δ - r or R, the cap
    lone = np.zeros((20, 80), dtype=bool)
    lone[10, 30] = True  # centre (3.05, 1.05), the sensor at (1.0, 1.05)
    r = RES / math.sqrt(2.0)
    delta = 3.05 - 1.0
    ranges = np.array([end + k * math.ulp(end) for end in (delta - r - 0.5 * EPS, delta + r + 0.5 * EPS,
                                                           delta + EPS + r) for k in range(-6, 7)])
    n = ranges.size
    x, y = np.full(n, 1.0), np.full(n, 1.05)
    fast, plain = fast_and_plain(x, y, np.zeros(n), ranges, lone, RES, EPS)
    assert fast.tobytes() == plain.tobytes() and 0 < np.count_nonzero(plain) < n
    two = lone.copy()
    two[10, 32] = True
    fast, plain = fast_and_plain(x, y, np.zeros(n), ranges, two, RES, EPS)
    assert fast.tobytes() == plain.tobytes()
    assert np.any(plain == ranges) and np.any((plain > 0) & (plain < ranges))

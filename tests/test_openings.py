"""The opening of a recognised doorway and the echoes whose arcs cross it (heuristics.openings)."""

from __future__ import annotations

import math

import numpy as np

from sonarmap.batch import DoorwayReadings
from sonarmap.config import GridConfig
from sonarmap.grid import grid_for
from sonarmap.heuristics.openings import crosses_opening, opening_cells

GRID = grid_for(GridConfig(margin_m=0.0), (0.0, 10.0, 0.0, 10.0))
OMEGA, GAMMA, EPS = math.radians(30.0), math.radians(10.0), 0.1


def recognition(sensor_yaw_deg: float, distance_m: float = 1.45) -> DoorwayReadings:
    """d3 at (2.05, 4.5) through a wall y = 4.5 + distance_m (its line P2-P4 pointing west)."""
    alpha = 180.0 - sensor_yaw_deg  # from the axis counter-clockwise to the line, pointing west
    axis = math.radians(sensor_yaw_deg)
    t_b = distance_m / math.sin(axis)
    one = np.ones(1)
    return DoorwayReadings(one * 0, np.zeros(1, dtype=np.int64), one * (2.05 + t_b * math.cos(axis)),
                           one * (4.5 + distance_m), one * alpha, one * alpha, one * 0, one * math.pi,
                           one * t_b)


def cells(readings: DoorwayReadings) -> set[tuple[float, float]]:
    found = opening_cells(readings, GRID, OMEGA, GAMMA, EPS)
    return set(zip(np.round(found.x_m, 2).tolist(), np.round(found.y_m, 2).tolist(), strict=True))


def test_the_opening_is_where_rays_within_the_critical_angle_cross_the_wall_line() -> None:
    # square to the wall 1.45 m away: ±1.45 tan 10° = ±0.256 m along it, ±ε across it
    expected = {(round(x, 2), y) for x in np.arange(1.75, 2.36, 0.1) for y in (5.85, 5.95, 6.05)}
    assert cells(recognition(90.0)) == expected
    # the axis turned 12° (counter-clockwise): its lobe reaches 3° the other side of the normal
    turned = cells(recognition(102.0))
    xs = sorted({x for x, _ in turned})
    assert xs[0] == 1.75 and xs[-1] == 2.15  # 1.45 tan 10° west, 1.45 tan 3° = 0.076 m east


def test_an_unknown_distance_adds_nothing() -> None:
    unknown = recognition(90.0)
    unknown = DoorwayReadings(*[getattr(unknown, f) for f in DoorwayReadings.__dataclass_fields__][:-1],
                              np.full(1, np.nan))
    assert len(opening_cells(unknown, GRID, OMEGA, GAMMA, EPS)) == 0


def test_echoes_whose_occupancy_band_holds_an_opening_cell_cross_it() -> None:
    opening = opening_cells(recognition(90.0), GRID, OMEGA, GAMMA, EPS)
    x, y = np.full(4, 2.05), np.full(4, 4.5)
    yaw = np.radians([90.0, 90.0, 0.0, 90.0])
    ranges = np.array([1.5, 3.0, 1.45, 1.45])
    echo = np.array([True, True, True, False])
    found = crosses_opening(x, y, yaw, ranges, np.full(4, OMEGA), echo, opening, EPS)
    # its arc on the line; beyond it; looking away; no echo
    assert found.tolist() == [True, False, False, False]


def test_the_opening_has_no_gaps_across_the_wall_line_on_a_fine_grid() -> None:
    # Δ 0.02 m: ±ε across the line is 10 rows of cells; every one of them is in the opening
    fine = grid_for(GridConfig(resolution_m=0.02, margin_m=0.0), (0.0, 10.0, 0.0, 10.0))
    found = opening_cells(recognition(90.0), fine, OMEGA, GAMMA, EPS)
    rows = set(np.floor(found.y_m / 0.02).astype(int).tolist())
    assert rows == set(range(int(math.floor(5.85 / 0.02 + 1e-9)), int(math.floor(6.05 / 0.02)) + 1))


def test_a_critical_angle_wider_than_the_half_lobe_still_bounds_the_opening() -> None:
    # γ 20° > ω/2: the axis turned 12° west, its lobe reaches 27° west of the normal, so the
    # rays within γ reach 1.45 tan 20° = 0.528 m west (x 1.522 m, the cell of centre 1.55)
    found = opening_cells(recognition(102.0), GRID, OMEGA, math.radians(20.0), EPS)
    xs = sorted(set(np.round(found.x_m, 2).tolist()))
    assert xs[0] == 1.55 and xs[-1] == 2.15


def _crosses_every_cell(x, y, yaw, ranges, width, echo, opening, eps) -> list[bool]:
    """The definition, echo by echo and cell by cell."""
    found = []
    for k in range(ranges.size):
        dx, dy = opening.x_m - x[k], opening.y_m - y[k]
        delta = np.hypot(dx, dy)
        inside = (np.abs(delta - ranges[k]) <= eps) & (
            math.cos(yaw[k]) * dx + math.sin(yaw[k]) * dy > delta * math.cos(width[k] / 2))
        found.append(bool(echo[k] and inside.any()))
    return found


def test_binned_crossing_equals_every_echo_against_every_cell() -> None:
    """Openings spread over a site (cells filed in bins of 1 m, and of more where they spread
    over more than 1,024 bins) and echoes of every direction, near them and far."""
    from sonarmap.heuristics.openings import Openings

    rng = np.random.default_rng(11)
    for extent in (3.0, 60.0, 3000.0):
        centres = rng.uniform(0.0, extent, (12, 2))
        offsets = rng.uniform(-0.5, 0.5, (12, 40, 2))
        cells_xy = (centres[:, None, :] + offsets).reshape(-1, 2)
        opening = Openings(cells_xy[:, 0].copy(), cells_xy[:, 1].copy())
        n = 3000
        near = centres[rng.integers(0, 12, n)] + rng.uniform(-7.0, 7.0, (n, 2))
        x, y = near[:, 0].copy(), near[:, 1].copy()
        yaw = rng.uniform(-math.pi, math.pi, n)
        ranges = rng.uniform(0.05, 7.0, n)
        width = rng.choice([OMEGA, math.radians(60.0), math.radians(170.0)], n)
        echo = rng.random(n) < 0.9
        found = crosses_opening(x, y, yaw, ranges, width, echo, opening, EPS)
        expected = _crosses_every_cell(x, y, yaw, ranges, width, echo, opening, EPS)
        assert found.tolist() == expected
        assert 0 < sum(expected) < n

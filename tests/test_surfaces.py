"""The surface bound W (sonarmap.heuristics.surfaces), on hand-computed scans."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sonarmap.heuristics.safety_circle import safe_radii
from sonarmap.heuristics.surfaces import echo_normals, family_bound, surface_safe_radii

HALF = math.radians(15.0)
CRITICAL = math.radians(15.0)


def wall_range(yaw_deg: float, distance_m: float, normal_deg: float) -> float:
    """The first echo of a 30° lobe at the origin from the plane distance_m along normal_deg."""
    off = abs((yaw_deg - normal_deg + 180.0) % 360.0 - 180.0)
    nearest = max(0.0, math.radians(off) - HALF)
    return distance_m / math.cos(nearest) if nearest < math.pi / 2 else math.inf


def bounds(yaw_deg: list[float], ranges: list[float]) -> np.ndarray:
    """M = min(R, W) of one scan from the origin, the readings in ring order."""
    n = len(ranges)
    return surface_safe_radii(np.zeros(n), np.arange(n, dtype=np.int64), n, np.zeros(n), np.zeros(n),
                          np.radians(yaw_deg), np.asarray(ranges, dtype=float), 0.2, 7.0,
                          2 * HALF, 1.0, CRITICAL, 0.1)


def test_a_lobe_meets_a_plane_beyond_the_critical_angle_at_its_ray_nearest_the_normal() -> None:
    def bound(axis_deg: float, eps: float = 0.0) -> float:
        # the plane 2 m along 0° that reading 0 saw square; reading 1 looks along axis_deg
        yaw = np.radians([0.0, axis_deg])
        return family_bound(0, 0.0, 0.0, 1, np.zeros(2), np.zeros(2), yaw, np.array([2.0, 7.0]),
                            np.full(2, HALF), CRITICAL, eps)

    assert bound(0.0) == math.inf  # square to the plane: it would have echoed
    assert bound(29.0) == math.inf  # its nearest ray at 14°, within the critical angle
    assert bound(45.0) == pytest.approx(2.0 / math.cos(math.radians(30.0)))
    assert bound(-45.0) == pytest.approx(2.0 / math.cos(math.radians(30.0)))
    assert bound(100.0) == pytest.approx(2.0 / math.cos(math.radians(85.0)))
    assert bound(106.0) == math.inf  # every ray runs away from the plane
    # known to within ε: the plane brought ε nearer, so emptiness (to M - ε) stops ε short of it
    assert bound(45.0, 0.1) == pytest.approx(1.9 / math.cos(math.radians(30.0)) + 0.1)


RING = [18.0 * k for k in range(20)]


def near(distance_m: float, incidence_rad: float, eps: float = 0.1) -> float:
    """The bound of a plane distance_m away met at incidence_rad: (h - ε) / cos φ + ε."""
    return (distance_m - eps) / math.cos(incidence_rad) + eps


def test_a_mirrored_reading_is_bounded_where_its_lobe_crosses_the_wall_seen_square() -> None:
    # a wall 1 m away along +y (90°) seen by the whole ring; the reading at 36° is mirrored (5 m)
    ranges = [wall_range(yaw, 1.0, 90.0) for yaw in RING]
    ranges = [r if r < 7.0 else math.inf for r in ranges]
    ranges[2] = 5.0
    w = bounds(RING, ranges)
    # the 72° and 90° echoes come from one plane whose normal lies inside one of their lobes
    # (57°..105°) and is known to within ε of range; the worst of those planes for the
    # mirrored reading has its normal just beyond ω/2 + γ = 30° from its axis (66°), where its
    # ray nearest that normal meets it just beyond γ: near R_72 / cos γ
    assert w[2] == pytest.approx(near(ranges[4], CRITICAL))
    circle = safe_radii(np.zeros(20), np.arange(20, dtype=np.int64), np.zeros(20), np.zeros(20),
                        np.radians(RING), np.asarray(ranges), 0.2, 7.0, 2 * HALF, 1.0)
    assert 1.0 - 1e-9 <= circle[2] < w[2]  # the circle's M: the nearest arc, 1 m


def test_a_wall_along_the_beam_bounds_it_far_less_than_the_circle_does() -> None:
    # a side wall 2 m to the west (normal 180°), a far wall 5 m north that the north reading sees
    ranges = [min(wall_range(yaw, 2.0, 180.0), wall_range(yaw, 5.0, 90.0)) for yaw in RING]
    ranges = [r if r < 7.0 else math.inf for r in ranges]
    north = RING.index(90.0)
    assert ranges[north] == pytest.approx(5.0)
    n = len(RING)
    circle = safe_radii(np.zeros(n), np.arange(n, dtype=np.int64), np.zeros(n), np.zeros(n),
                        np.radians(RING), np.asarray(ranges), 0.2, 7.0, 2 * HALF, 1.0)
    assert circle[north] < 2.2  # the side wall's echoes 72° away bound it to ~2.1 m
    # The 144° echo (2.14 m) may be a smooth plane with its normal anywhere in its lobe but in
    # the 126° lobe, which reads further (2.57 m): 141°..159°.  The worst for the north lobe,
    # normal 141° (51° off its axis), meets its nearest ray at 36°: near 2.14 / cos 36°.
    assert bounds(RING, ranges)[north] == pytest.approx(near(ranges[RING.index(144.0)],
                                                             math.radians(36.0)))

def test_a_smooth_plane_is_only_where_its_echo_reaches_no_further_neighbour() -> None:
    yaw, half = np.radians([72.0, 90.0, 108.0]), np.full(3, HALF)
    def normals(ranges: list[float]) -> tuple[float, float]:
        lo, hi = echo_normals(1, 0, 2, yaw, np.asarray(ranges), half, 0.1)
        return math.degrees(lo), math.degrees(hi)

    assert normals([1.0, 1.0, 1.05]) == pytest.approx((75.0, 105.0))  # the whole lobe
    assert normals([1.5, 1.0, 1.05]) == pytest.approx((87.0, 105.0))  # not in the 72° lobe
    assert normals([1.5, 1.0, 1.5]) == pytest.approx((87.0, 93.0))  # between the neighbours'
    assert normals([math.inf, 1.0, 1.0]) == pytest.approx((75.0, 105.0))  # a dropout: no proof


def test_a_lone_echo_bounds_its_neighbours_by_its_worst_plane() -> None:
    # two readings, too few for a plane: the echo at 0° is some plane touching its arc; the
    # worst one for the reading at 36° is met just beyond the critical angle, near 1/cos 15°
    w = bounds([0.0, 36.0], [1.0, 5.0])
    assert w[1] == pytest.approx(near(1.0, CRITICAL))
    assert w[0] == 1.0  # the 5 m echo bounds the 1 m reading only far beyond its own range


def test_no_echo_bounds_nothing_and_the_other_half_of_the_scan_is_ignored() -> None:
    assert bounds([0.0, 36.0], [math.inf, 5.0])[1] == 5.0  # its own range
    assert bounds([0.0, 180.0], [1.0, 5.0])[1] == 5.0
    assert bounds([0.0, 180.0], [math.inf, 5.0])[0] == 7.0  # the maximum range
    assert bounds([0.0, 18.0], [2.0, -math.inf])[0] == pytest.approx(near(0.2, CRITICAL))


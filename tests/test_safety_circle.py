"""The safety circle (§4): M, the minimum range over the half-scan, by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sonarmap.beams import quadratic_emptiness, safety_emptiness
from sonarmap.heuristics.safety_circle import arc_distance, safe_radii

OMEGA = math.radians(30.0)
COS_HALF, SIN_HALF = math.cos(OMEGA / 2), math.sin(OMEGA / 2)


def radii(yaw_deg, ranges, x=None, y=None, time=None, window_s=1.0):
    n = len(ranges)
    return safe_radii(np.zeros(n) if time is None else np.asarray(time, dtype=float),
                      np.arange(n, dtype=np.int64),
                      np.zeros(n) if x is None else np.asarray(x, dtype=float),
                      np.zeros(n) if y is None else np.asarray(y, dtype=float),
                      np.radians(yaw_deg), np.asarray(ranges, dtype=float), 0.2, 7.0, OMEGA,
                      window_s)


def test_arc_distance_by_hand() -> None:
    # arc of radius 2 about the origin, facing +x: from its centre every point is 2 away
    assert arc_distance(0.0, 0.0, 0.0, 0.0, 2.0, 1.0, 0.0, COS_HALF, SIN_HALF) == 2.0
    # a point on the axis at 0.5: 1.5 to the arc; beyond it at 3: 1
    assert arc_distance(0.5, 0.0, 0.0, 0.0, 2.0, 1.0, 0.0, COS_HALF, SIN_HALF) == pytest.approx(1.5)
    assert arc_distance(3.0, 0.0, 0.0, 0.0, 2.0, 1.0, 0.0, COS_HALF, SIN_HALF) == pytest.approx(1.0)
    # a point straight up at (0, 1) is outside the lobe: nearest is the arc's end at 15 degrees
    end = (2 * COS_HALF, 2 * SIN_HALF)
    assert arc_distance(0.0, 1.0, 0.0, 0.0, 2.0, 1.0, 0.0, COS_HALF, SIN_HALF) == pytest.approx(
        math.hypot(end[0], end[1] - 1.0))


def test_the_half_scan_takes_directions_within_90_degrees() -> None:
    # one round from one place: 0 deg at 3 m, 72 deg at 1 m, 90 deg at 0.5 m, 180 deg at 0.3 m
    m = radii([0, 72, 90, 180], [3.0, 1.0, 0.5, 0.3])
    assert m[0] == 1.0  # 72 deg; 90 deg is exactly 90 deg away: outside (-90, 90)
    assert m[1] == 0.5  # 0, 90 (18 deg away) and itself; 180 is 108 deg away
    assert m[2] == 0.5  # itself and 72
    assert m[3] == 0.3  # only itself
    # a reading at 36 deg sees 0, 72 and 90 (54 deg away): 0.5
    assert radii([0, 72, 90, 180, 36], [3.0, 1.0, 0.5, 0.3, 4.0])[4] == 0.5


def test_no_echo_bounds_nothing_and_too_close_counts_as_the_minimum_range() -> None:
    assert radii([0, 18, 36], [math.inf, 8.0, 2.0]).tolist() == [2.0, 2.0, 2.0]
    assert radii([0, 180], [math.inf, 2.0]).tolist() == [7.0, 2.0]  # unbounded: max range
    assert radii([0, 18], [2.0, -math.inf]).tolist() == [0.2, 0.2]
    assert radii([0, 18], [2.0, math.nan]).tolist() == [2.0, 2.0]  # erroneous: ignored


def test_old_readings_leave_the_current_scan() -> None:
    assert radii([0, 18], [1.0, 3.0], time=[0.0, 2.0], window_s=1.0).tolist() == [1.0, 3.0]
    assert radii([0, 18], [1.0, 3.0], time=[0.0, 0.5], window_s=1.0).tolist() == [1.0, 1.0]
    # the scan reaches forward in time too: a later transducer of the same round counts
    assert radii([18, 0], [3.0, 1.0], time=[0.0, 0.0]).tolist() == [1.0, 1.0]


def test_readings_from_another_position_are_measured_from_the_current_one() -> None:
    # 1 m ahead, facing +x, the first transducer saw 2 m: its arc is 1 m from the new position
    m = radii([0, 0], [2.0, 3.0], x=[0.0, 1.0], time=[0.0, 0.1])
    assert m[1] == pytest.approx(1.0)


def test_the_safety_model_confines_emptiness_to_the_circle() -> None:
    """A multiple reflection (R = 6 m) with a half-scan minimum of 1 m (the paper's soft circle)."""
    r, eps = 6.0, 0.1
    assert safety_emptiness(0.0, r, eps, 1.0, False) == 1.0
    assert safety_emptiness(1.0, r, eps, 1.0, False) == pytest.approx(math.exp(-1.0))
    assert safety_emptiness(3.0, r, eps, 1.0, False) == pytest.approx(math.exp(-3.0))
    assert safety_emptiness(5.95, r, eps, 1.0, False) == 0.0
    # the quadratic model would call the whole beam empty, through the wall 1 m away
    assert quadratic_emptiness(3.0, r, eps) > 0.7
    assert safety_emptiness(3.0, r, eps, 1.0, False) < 0.07 * quadratic_emptiness(3.0, r, eps)
    # with no nearer reading (M = R) emptiness spreads over the whole beam
    assert safety_emptiness(3.0, r, eps, r, False) == pytest.approx(math.exp(-0.5))
    # confined, it ends at the circle: the paper's soft e^(-δ/M) past M is cut off
    assert safety_emptiness(0.85, r, eps, 1.0, True) == pytest.approx(math.exp(-0.85))
    assert safety_emptiness(0.95, r, eps, 1.0, True) == 0.0
    assert safety_emptiness(3.0, r, eps, r, True) == safety_emptiness(3.0, r, eps, r, False)


def test_multiple_reflections_break_the_wall_only_without_the_safety_circle(tmp_path) -> None:
    """A wall at y = 1.45 seen by the transducer facing it; the one at 72° gets a multiple
    reflection (4 m, through the wall) at every position — the too-long ranges of §4."""
    from sonarmap.config import load_config
    from sonarmap.decision import Label
    from sonarmap.fuse import fuse

    rows = ["time,x,y,theta,sensor,range"]
    for n in range(101):
        x = 1.0 + 0.04 * n
        rows.append(f"{n * 0.1:.1f},{x:.2f},0,0,5,1.25")  # 90°: the wall, perpendicular
        rows.append(f"{n * 0.1 + 0.05:.2f},{x:.2f},0,0,4,4.0")  # 72°: mirrored far beyond
    log = tmp_path / "wall.csv"
    log.write_text("\n".join(rows) + "\n")

    def empty_behind_wall(config) -> int:
        result = fuse([log], config)
        j = np.indices(result.labels().shape)[0]
        y = result.grid.origin_y_m + (j + 0.5) * result.grid.resolution_m
        return int(np.count_nonzero((result.labels() == Label.EMPTY) & (y > 1.6)))

    assert empty_behind_wall(load_config(None, ["beam.model=quadratic",
                                                "safety_circle.enabled=false"])) > 20
    assert empty_behind_wall(load_config(None, ["beam.model=quadratic"])) == 0
    assert empty_behind_wall(load_config()) == 0
    # the paper's soft circle, e^(-δ/M) up to R - ε, lets the reflections' weak emptiness
    # add up behind the wall over a hundred positions: why the default confines it
    assert empty_behind_wall(load_config(None, ["safety_circle.confine=false"])) > 20

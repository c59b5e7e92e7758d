"""The simulator: echoes from hand-built geometry, firing order, noise, determinism, ground truth.

Worlds are built in code, so every expected range follows from the geometry
stated beside it.  A one-transducer "ring" at the robot's centre, looking along
the robot's heading, keeps the geometry obvious where the default ring is not
the point of the test.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sonarmap.config import Firing, SensorConfig
from sonarmap.grid import GridGeometry
from sonarmap.scans import group_scans
from sonarmap.simulate import simulate
from sonarmap.truth import TruthLabel, truth_raster
from sonarmap.world import (
    DEFAULT_SURFACES,
    Noise,
    Point,
    Stop,
    Surface,
    SurfaceKind,
    Trajectory,
    Wall,
    World,
)

EXACT = Noise(range_sigma_m=0.0, quantum_m=0.0)
ONE = SensorConfig(count=1, radius_m=0.0, firing=Firing.SEQUENTIAL)  # looks along +x from (x, y)
SMOOTH_15 = Surface("smooth", SurfaceKind.SPECULAR, 15.0)


def world(walls: list[tuple[list[Point], str]], *, stops: list[Stop] | None = None,
          waypoints: list[Point] | None = None, noise: Noise = EXACT, seed: int = 0,
          obstacles: list[list[Point]] | None = None,
          free: list[list[Point]] | None = None) -> World:
    trajectory = Trajectory(waypoints_m=tuple(waypoints or ()),
                            stops=tuple(stops or ()) if waypoints is None else ())
    return World(
        source="test",
        walls=tuple(Wall(tuple(points), surface) for points, surface in walls),
        obstacles=tuple(Wall(tuple(points), "rough") for points in obstacles or []),
        surfaces=DEFAULT_SURFACES,
        doorways_m=(),
        free_m=tuple(tuple(polygon) for polygon in free or []),
        trajectory=trajectory,
        noise=noise,
        seed=seed,
    )


AT_ORIGIN = [Stop(0.0, 0.0, 0.0)]
BOX = [(-3.0, -3.0), (4.0, -3.0), (4.0, 3.0), (-3.0, 3.0), (-3.0, -3.0)]  # a closed rough room


def single_range(w: World, sensors: SensorConfig = ONE) -> float:
    log = simulate(w, sensors).log
    assert len(log) == 1
    return float(log.range_m[0])


def test_a_diffuse_wall_at_normal_incidence_returns_the_true_range() -> None:
    wall = ([(3.0, -5.0), (3.0, 5.0)], "rough")
    assert single_range(world([wall], stops=AT_ORIGIN)) == 3.0
    quantised = world([wall], stops=[Stop(0.0, 0.0, 0.0)], noise=Noise(0.0, 0.07))
    assert single_range(quantised) == pytest.approx(3.01)  # 3.0 m is nearest 43 quanta of 7 cm
    log = simulate(world([wall], stops=AT_ORIGIN), SensorConfig()).log
    # the default ring: transducer 0 sits 0.2 m ahead of the centre, looking along +x
    assert log.sensor[0] == 0 and log.range_m[0] == pytest.approx(2.8, abs=1e-12)


def test_a_smooth_wall_at_normal_incidence_echoes_too() -> None:
    assert single_range(world([([(3.0, -5.0), (3.0, 5.0)], "smooth")], stops=AT_ORIGIN)) == 3.0


def test_a_smooth_wall_at_45_degrees_returns_nothing_or_a_longer_range_via_a_second_wall() -> None:
    # The wall x + y = 2 meets the axis at (2, 0) at 45° incidence; its ends (1, 1) and (3, -1)
    # lie outside the ±15° lobe.  Every ray of the lobe meets it 30° to 60° off its normal,
    # beyond the 15° critical angle, and is mirrored: the axis ray turns to -y.
    slanted = ([(1.0, 1.0), (3.0, -1.0)], "smooth")
    assert single_range(world([slanted], stops=AT_ORIGIN)) == math.inf
    # A rough floor wall y = -2 catches the mirrored rays: 2 m out, 2 m down, about 4 m,
    # twice the true distance to the first wall (a multiple reflection, §4).
    floor = ([(0.0, -2.0), (4.0, -2.0)], "rough")
    via_floor = single_range(world([slanted, floor], stops=AT_ORIGIN))
    assert 3.5 < via_floor < 4.0 + 1e-9
    # The same slanted wall, rough: the nearest point inside the lobe, on the 15° ray.
    diffuse = single_range(world([([(1.0, 1.0), (3.0, -1.0)], "rough")], stops=AT_ORIGIN))
    assert diffuse == pytest.approx(2 / (math.cos(math.radians(15)) + math.sin(math.radians(15))))


def test_reflections_stop_after_three_mirrorings() -> None:
    # A pencil beam climbing at 30° between smooth walls y = ±0.25 meets them 60° off their
    # normal at x = 0.433, 1.299, 2.165, 3.031, ... and zigzags on; a rough end wall at x = 2.5
    # is reached after three mirrorings, one at x = 3.5 only after four.
    pencil = SensorConfig(count=1, radius_m=0.0, beam_width_deg=0.001, firing=Firing.SEQUENTIAL)
    climbing = [Stop(0.0, 0.0, math.radians(30.0))]

    def corridor(end_x: float) -> World:
        return world([([(-1.0, 0.25), (end_x, 0.25)], "smooth"),
                      ([(-1.0, -0.25), (end_x, -0.25)], "smooth"),
                      ([(end_x, -0.25), (end_x, 0.25)], "rough")], stops=climbing)

    assert single_range(corridor(2.5), pencil) == pytest.approx(2.5 / math.cos(math.radians(30)),
                                                                abs=1e-4)
    assert single_range(corridor(3.5), pencil) == math.inf


def test_a_wall_end_inside_the_lobe_echoes_but_a_straight_junction_does_not() -> None:
    # A smooth wall at 45° starting at (1, 0.15), 8.5° off the axis: its mirrored rays
    # never return, but its end is an edge (§4: every visible edge is detectable).
    wall = ([(1.0, 0.15), (5.0, 4.15)], "smooth")
    assert single_range(world([wall], stops=AT_ORIGIN)) == pytest.approx(math.hypot(1.0, 0.15))
    # Two pieces of one straight wall (x + y = 2, meeting on the axis) make no edge.
    pieces = [([(1.0, 1.0), (2.0, 0.0)], "smooth"), ([(2.0, 0.0), (3.0, -1.0)], "smooth")]
    assert single_range(world(pieces, stops=AT_ORIGIN)) == math.inf


def test_a_convex_edge_is_heard_within_a_range_falling_with_the_beam_pattern() -> None:
    """A diffracting wall end: heard within 3 m on the axis, 3 m · b(θ) off it (1.52 m at
    8.5°), while a concave corner (a retroreflector) is heard anywhere in the lobe."""
    from sonarmap.simulate import EDGE_RANGE_M, beam_pattern

    def end_at(distance: float, off_deg: float) -> World:
        off = math.radians(off_deg)
        x, y = distance * math.cos(off), distance * math.sin(off)
        return world([([(x, y), (x + 4.0, y + 4.0)], "smooth")], stops=AT_ORIGIN)

    reach = EDGE_RANGE_M * float(beam_pattern(np.radians([8.5]), math.radians(15.0))[0])
    assert reach == pytest.approx(1.52, abs=0.01)
    assert single_range(end_at(reach - 0.05, 8.5)) == pytest.approx(reach - 0.05, abs=1e-6)
    assert single_range(end_at(reach + 0.05, 8.5)) == math.inf
    assert single_range(end_at(2.9, 0.0)) == pytest.approx(2.9, abs=1e-6)
    assert single_range(end_at(3.1, 0.0)) == math.inf
    assert single_range(end_at(0.5, 14.0)) == math.inf  # near the lobe's null
    # a concave corner of two smooth walls 5 m away, 12° off the axis, seen from inside
    cx, cy = 5.0 * math.cos(math.radians(12.0)), 5.0 * math.sin(math.radians(12.0))
    corner = world([([(cx - 3.0, cy + 3.0), (cx, cy), (cx - 3.0, cy - 3.0)], "smooth")],
                   stops=AT_ORIGIN)
    assert single_range(corner) == pytest.approx(5.0, abs=1e-6)


def test_an_edge_behind_a_wall_is_not_seen() -> None:
    near = ([(1.0, -5.0), (1.0, 5.0)], "smooth")  # in front, seen at normal incidence
    behind = ([(2.0, 0.1), (6.0, 4.1)], "rough")
    assert single_range(world([near, behind], stops=AT_ORIGIN)) == 1.0


def test_min_range_clamps_and_max_range_means_no_echo() -> None:
    near = ([(0.1, -5.0), (0.1, 5.0)], "rough")
    assert single_range(world([near], stops=AT_ORIGIN)) == ONE.min_range_m
    far = ([(7.5, -5.0), (7.5, 5.0)], "rough")
    assert single_range(world([far], stops=AT_ORIGIN)) == math.inf
    just_in = ([(6.9, -5.0), (6.9, 5.0)], "rough")
    assert single_range(world([just_in], stops=AT_ORIGIN)) == pytest.approx(6.9)


def test_interlaced_firing_order_times_and_scans() -> None:
    ring = SensorConfig()
    log = simulate(world([(BOX, "rough")], waypoints=[(0.0, 0.0), (1.0, 0.0)]), ring).log
    rounds = 1 + math.floor(1.0 / 0.2 * 2.5)  # 1 m at 0.2 m/s, 2.5 rounds a second
    assert len(log) == 10 * rounds
    even, odd = list(range(0, 20, 2)), list(range(1, 20, 2))
    assert log.sensor.tolist() == (even + odd) * (rounds // 2) + even * (rounds % 2)
    times = log.time_s.reshape(rounds, 10)
    assert np.all(times == times[:, :1]) and np.allclose(times[:, 0], np.arange(rounds) * 0.4)
    assert log.robot_x_m.reshape(rounds, 10)[:, 0].tolist() == pytest.approx(
        [0.08 * k for k in range(rounds)])
    assert group_scans(log.sensor, Firing.INTERLACED).tolist() == np.repeat(np.arange(rounds), 10).tolist()
    sequential = simulate(world([(BOX, "rough")], waypoints=[(0.0, 0.0), (1.0, 0.0)]),
                          SensorConfig(firing=Firing.SEQUENTIAL)).log
    assert sequential.sensor.tolist() == list(range(20)) * rounds


def test_each_stop_fires_one_full_interlaced_cycle() -> None:
    stops = [Stop(0.0, 0.0, 0.0), Stop(0.6, 0.0, math.pi / 2)]
    sim = simulate(world([(BOX, "rough")], stops=stops), SensorConfig())
    log = sim.log
    assert log.sensor.tolist() == (list(range(0, 20, 2)) + list(range(1, 20, 2))) * 2
    assert np.unique(log.time_s).tolist() == pytest.approx([0.0, 0.4, 3.8, 4.2])  # 0.6 m at 0.2 m/s
    assert log.robot_theta_rad[-1] == pytest.approx(round(math.pi / 2, 4))
    assert len(sim.true_poses) == 4


def test_waypoints_turn_at_corners_with_the_heading_along_each_leg() -> None:
    sim = simulate(world([(BOX, "rough")], waypoints=[(0.0, 0.0), (0.4, 0.0), (0.4, 0.4)]),
                   SensorConfig())
    poses = sim.true_poses
    assert poses.x_m.tolist() == pytest.approx([0.0, 0.08, 0.16, 0.24, 0.32, 0.4, 0.4, 0.4, 0.4,
                                                0.4, 0.4])
    assert poses.theta_rad[:5].tolist() == [0.0] * 5
    assert poses.theta_rad[5:].tolist() == pytest.approx([math.pi / 2] * 6)


def test_the_same_seed_gives_the_same_log_and_another_seed_another() -> None:
    noisy = Noise(range_sigma_m=0.02, quantum_m=0.01, dropout=0.1, odometry_xy_sigma_m=0.01,
                  odometry_theta_sigma_deg=0.5)
    w = world([(BOX, "smooth")], waypoints=[(0.0, 0.0), (2.0, 1.0)], noise=noisy, seed=4)
    first, again = simulate(w, SensorConfig()), simulate(w, SensorConfig())
    for name in ("time_s", "robot_x_m", "robot_y_m", "robot_theta_rad", "sensor", "range_m"):
        assert np.array_equal(getattr(first.log, name), getattr(again.log, name)), name
    other = simulate(w, SensorConfig(), seed=5)
    assert not np.array_equal(first.log.range_m, other.log.range_m)
    assert not np.array_equal(first.log.robot_x_m, other.log.robot_x_m)
    assert np.array_equal(first.true_poses.x_m, other.true_poses.x_m)  # noise never moves the robot
    assert first.seed == 4 and other.seed == 5


def test_dropout_fraction_is_roughly_as_configured() -> None:
    w = world([(BOX, "rough")], waypoints=[(-2.0, 0.0), (3.0, 0.0)],
              noise=Noise(range_sigma_m=0.0, quantum_m=0.0, dropout=0.25), seed=1)
    log = simulate(w, SensorConfig()).log
    assert np.isfinite(simulate(world([(BOX, "rough")], waypoints=[(-2.0, 0.0), (3.0, 0.0)]),
                                SensorConfig()).log.range_m).all()  # without dropout: every echo
    fraction = float(np.mean(np.isinf(log.range_m)))
    assert len(log) == 630 and abs(fraction - 0.25) < 0.05


def test_odometry_drifts_the_logged_pose_only_and_grows_with_distance() -> None:
    w = world([([(-1.0, -30.0), (-1.0, 30.0)], "rough")], waypoints=[(0.0, 0.0), (20.0, 0.0)],
              noise=Noise(odometry_xy_sigma_m=0.02, odometry_theta_sigma_deg=1.0), seed=3)
    sim = simulate(w, ONE)
    drift = np.hypot(sim.log.robot_x_m - sim.true_poses.x_m, sim.log.robot_y_m - sim.true_poses.y_m)
    assert drift[0] == 0.0 and drift[-1] > 0.02
    assert drift[-50:].mean() > drift[:50].mean()
    exact = simulate(world([([(-1.0, -30.0), (-1.0, 30.0)], "rough")],
                           waypoints=[(0.0, 0.0), (20.0, 0.0)]), ONE)
    assert np.array_equal(exact.log.robot_x_m, np.round(exact.true_poses.x_m, 3))
    assert np.array_equal(exact.log.robot_theta_rad, np.zeros(len(exact.log)))
    # the echoes come from the true pose: the wall 1 m behind the start, seen by nobody ahead
    assert np.all(np.isinf(sim.log.range_m)) and np.all(np.isinf(exact.log.range_m))


def test_noise_is_gaussian_with_the_configured_sigma() -> None:
    wall = ([(3.0, -5.0), (3.0, 5.0)], "rough")
    stops = [Stop(0.0, 0.0, 0.0)] * 2000
    log = simulate(world([wall], stops=stops, noise=Noise(range_sigma_m=0.05, quantum_m=0.0),
                         seed=2), ONE).log
    assert abs(log.range_m.mean() - 3.0) < 0.005 and abs(log.range_m.std() - 0.05) < 0.005


def test_the_truth_raster_of_a_3x3_world_is_exactly_known() -> None:
    # Cells of 1 m, origin (0, 0), row 0 at the bottom.  Free space: x in [0, 2], y in [0, 3]
    # (columns 0 and 1).  A wall across the top row from x = 0.2 to 1.5 (cells (2, 0), (2, 1));
    # an obstacle in cell (0, 2), outside the free space; cell (1, 2) neither: unreachable.
    grid = GridGeometry(0.0, 0.0, 1.0, 3, 3)
    w = world([([(0.2, 2.5), (1.5, 2.5)], "rough")], stops=[Stop(0.5, 0.5, 0.0)],
              obstacles=[[(2.2, 0.2), (2.8, 0.2), (2.8, 0.8), (2.2, 0.8)]],
              free=[[(0.0, 0.0), (2.0, 0.0), (2.0, 3.0), (0.0, 3.0)]])
    free, occ, unreachable = TruthLabel.FREE, TruthLabel.OCCUPIED, TruthLabel.UNREACHABLE
    expected = np.array([[free, free, occ],               # row 0: y in [0, 1)
                         [free, free, unreachable],       # row 1
                         [occ, occ, unreachable]],        # row 2: the wall
                        dtype=np.int8)
    labels = truth_raster(w, grid)
    assert labels.dtype == np.int8
    assert np.array_equal(labels, expected)


def test_truth_walls_mark_every_cell_they_touch() -> None:
    # A wall along the grid line y = 1 touches rows 0 and 1, whatever the origin's rounding;
    # a diagonal through the corner (1, 1) touches the four cells meeting there.
    grid = GridGeometry(0.0, 0.0, 1.0, 3, 3)
    along = truth_raster(world([([(0.0, 1.0), (0.5, 1.0)], "rough")], stops=AT_ORIGIN), grid)
    assert np.argwhere(along == TruthLabel.OCCUPIED).tolist() == [[0, 0], [1, 0]]
    diagonal = truth_raster(world([([(0.5, 0.5), (1.5, 1.5)], "rough")], stops=AT_ORIGIN), grid)
    assert np.argwhere(diagonal == TruthLabel.OCCUPIED).tolist() == [[0, 0], [0, 1], [1, 0], [1, 1]]
    shifted = GridGeometry(-4.8, -4.8, 0.1, 100, 100)  # grid lines at y = 0 up to rounding
    wall = truth_raster(world([([(-1.0, 0.0), (1.0, 0.0)], "rough")], stops=AT_ORIGIN), shifted)
    assert sorted(set(np.argwhere(wall == TruthLabel.OCCUPIED)[:, 0].tolist())) == [47, 48]
    long_wall = truth_raster(world([([(-5.0, 2.5), (5.0, 2.5)], "rough")], stops=AT_ORIGIN), grid)
    assert np.argwhere(long_wall == TruthLabel.OCCUPIED).tolist() == [[2, 0], [2, 1], [2, 2]]

"""Doorway features (§5) for hand-computed five-reading geometries."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sonarmap.config import DoorwayConfig
from sonarmap.heuristics.doorway import doorway_candidates, doorway_features

YAWS = np.radians([-36.0, -18.0, 0.0, 18.0, 36.0])  # d1..d5, clockwise to counter-clockwise


def points(ranges, yaws=YAWS):
    ranges = np.asarray(ranges, dtype=float)
    return ranges * np.cos(yaws), ranges * np.sin(yaws)


def features(ranges):
    px, py = points(ranges)
    return doorway_features(px, py, 0.0, 0.0, 1.0, 0.0)


def square_wall(distance, yaws=YAWS):
    """The ranges along each axis to the wall x = distance (a pencil beam)."""
    return distance / np.cos(yaws)


HALF = math.radians(15.0)  # the paper's 30° lobe


def lobe_wall(distance, tilt_deg=0.0, yaws=YAWS):
    """First-echo ranges of ±15° lobes from the origin to a wall ``distance`` away along the
    normal at ``tilt_deg``: the nearest point of the wall inside each lobe."""
    off = np.abs(yaws - math.radians(tilt_deg))
    return distance / np.cos(np.maximum(off - HALF, 0.0))


def test_echoes_placed_on_their_arcs_put_a_flat_wall_where_it_is() -> None:
    """On the axis, the lobe's first echoes bend a square wall towards the robot (d = -0.086 ×
    its distance); placed where the wall touches their arcs, they lie on it, at any tilt."""
    n = 5
    for distance, tilt in ((2.0, 0.0), (3.0, 0.0), (2.0, 8.0), (2.5, -12.0)):
        ranges = lobe_wall(distance, tilt)
        ranges[2] = 6.0  # d3 through a doorway
        axis = doorway_candidates(np.zeros(n), np.arange(n), n, np.zeros(n), np.zeros(n), YAWS,
                                  ranges, 7.0, 0.0, 1.0, 0.5)
        arcs = doorway_candidates(np.zeros(n), np.arange(n), n, np.zeros(n), np.zeros(n), YAWS,
                                  ranges, 7.0, 2 * HALF, 1.0, 0.5)
        if tilt == 0.0:
            assert axis.d_m[2] == pytest.approx(-0.0857 * distance, abs=0.001)
        assert arcs.d_m[2] == pytest.approx(0.0, abs=1e-6)
        assert arcs.alpha_deg[2] == pytest.approx(90.0 + tilt, abs=1e-6)
        assert arcs.beta_deg[2] == pytest.approx(90.0 + tilt, abs=1e-6)
        # B is where the wall crosses the main axis
        assert arcs.point_x_m[2] == pytest.approx(distance / math.cos(math.radians(tilt)))


def test_a_flat_wall_square_to_the_main_axis() -> None:
    alpha, beta, d, t_b = features(square_wall(2.0))
    assert alpha == pytest.approx(90.0) and beta == pytest.approx(90.0)
    assert d == pytest.approx(0.0, abs=1e-12) and t_b == pytest.approx(2.0)


def test_a_wall_at_an_angle() -> None:
    """The wall x = 2 + y·tan(10°): 10° off square, farther away on the left."""
    tilt = math.radians(10.0)
    ranges = [2.0 / (math.cos(t) - math.sin(t) * math.tan(tilt)) for t in YAWS]
    alpha, beta, d, t_b = features(ranges)
    assert alpha == pytest.approx(80.0) and beta == pytest.approx(80.0)
    assert d == pytest.approx(0.0, abs=1e-12) and t_b == pytest.approx(2.0)


def test_a_doorway_and_the_depth_condition() -> None:
    ranges = square_wall(2.0)
    ranges[2] = 4.0  # d3 through the door
    alpha, beta, d, t_b = features(ranges)  # d3 does not enter the features
    assert (alpha, beta, d) == pytest.approx((90.0, 90.0, 0.0), abs=1e-9)
    n = 5
    found = doorway_candidates(np.zeros(n), np.arange(n), n, np.zeros(n), np.zeros(n), YAWS,
                               ranges, 7.0, 0.0, 1.0, 0.5)
    assert found.detected(DoorwayConfig()).tolist() == [False, False, True, False, False]
    assert (found.point_x_m[2], found.point_y_m[2]) == pytest.approx((2.0, 0.0))
    assert found.wall_yaw_rad[2] == pytest.approx(math.pi / 2)
    wall = doorway_candidates(np.zeros(n), np.arange(n), n, np.zeros(n), np.zeros(n), YAWS,
                              square_wall(2.0), 7.0, 0.0, 1.0, 0.5)
    assert not wall.detected(DoorwayConfig()).any()  # a plain wall is no doorway
    for lost in (math.inf, 7.0):  # no echo, or at max range: a dropout is no doorway
        no_echo = ranges.copy()
        no_echo[2] = lost
        dropout = doorway_candidates(np.zeros(n), np.arange(n), n, np.zeros(n), np.zeros(n),
                                     YAWS, no_echo, 7.0, 0.0, 1.0, 0.5)
        assert dropout.valid[2] and not dropout.deeper[2]
        assert not dropout.detected(DoorwayConfig()).any()


def test_a_corner() -> None:
    """P1, P2 on the wall y = -1, P3..P5 on the wall x = 2: the lines disagree."""
    ranges = [min(-1.0 / math.sin(t) if t < 0 else math.inf, 2.0 / math.cos(t)) for t in YAWS]
    alpha, beta, d, _ = features(ranges)
    px, py = points(ranges)
    expected_alpha = math.degrees(math.atan2(py[3] - py[1], px[3] - px[1])) % 180
    expected_beta = math.degrees(math.atan2(py[4] - py[0], px[4] - px[0])) % 180
    assert alpha == pytest.approx(expected_alpha) and beta == pytest.approx(expected_beta)
    assert abs(alpha - 90.0) > 10.0 or abs(beta - alpha) > 10.0  # no doorway here


def test_the_scan_takes_each_neighbours_reading_nearest_in_time() -> None:
    """Interlaced: d1, d3, d5 in one round, d2, d4 in the next; a stale d2 is too old."""
    order = np.array([0, 2, 4, 1, 3])
    time = np.array([0.0, 0.0, 0.0, 0.2, 0.2])
    ranges = square_wall(2.0)[order]
    ranges[1] = 4.0  # d3 (position 2) through a door
    found = doorway_candidates(time, order, 5, np.zeros(5), np.zeros(5), YAWS[order], ranges,
                               7.0, 0.0, 1.0, 0.5)
    assert found.detected(DoorwayConfig()).tolist() == [False, True, False, False, False]
    stale = doorway_candidates(time * 10, order, 5, np.zeros(5), np.zeros(5), YAWS[order], ranges,
                               7.0, 0.0, 1.0, 0.5)
    assert not stale.valid[1]  # d2 and d4 are 2 s away: not in d3's scan


def test_a_neighbour_without_an_echo_gives_way_to_its_next_reading() -> None:
    """d2's reading in d3's round is lost; its reading of the next round, 0.4 s on, stands in,
    and one 2 s on is out of the scan."""
    ranges = square_wall(2.0)
    ranges[2] = 4.0
    order = np.array([0, 1, 2, 3, 4, 1])
    for later, found in ((0.4, True), (2.0, False)):
        time = np.array([0.0, 0.0, 0.0, 0.0, 0.0, later])
        scan = np.append(ranges, ranges[1])
        scan[1] = math.inf
        got = doorway_candidates(time, order, 5, np.zeros(6), np.zeros(6), YAWS[order], scan, 7.0,
                                 0.0, 1.0, 0.5)
        assert got.valid[2] == found and got.detected(DoorwayConfig())[2] == found
        if found:
            assert (got.alpha_deg[2], got.d_m[2]) == pytest.approx((90.0, 0.0), abs=1e-9)


def test_each_reading_is_d3_of_the_scans_before_and_after_it() -> None:
    """Interlaced: d1, d3, d5 at 0.4 s; d2, d4 at 0.0 s and 0.8 s (a table in front of d2)."""
    from sonarmap.heuristics.doorway import doorway_windows

    order = np.array([1, 3, 0, 2, 4, 1, 3])
    time = np.array([0.0, 0.0, 0.4, 0.4, 0.4, 0.8, 0.8])
    ranges = square_wall(2.0)[order]
    ranges[3] = 4.0  # d3 through a door
    ranges[5] = 1.2  # d2 at 0.8 s hears a table: the wall line is off
    windows = doorway_windows(time, order, 5, np.zeros(7), np.zeros(7), YAWS[order], ranges, 7.0,
                              0.0, 1.0, 0.5)
    thresholds = DoorwayConfig(max_angle_deg=10.0, max_dist_m=0.15)
    assert not windows.nearest.detected(thresholds)[3]  # equally near: the round after
    assert windows.other_side.detected(thresholds)[3]
    found, features = windows.recognised(thresholds)
    assert found.tolist() == [False, False, False, True, False, False, False]
    assert (features.alpha_deg[3], features.d_m[3]) == pytest.approx((90.0, 0.0), abs=1e-9)
    # every reading of one round stamped alike: the two windows are the same
    same = doorway_windows(np.zeros(5), np.arange(5), 5, np.zeros(5), np.zeros(5), YAWS,
                           square_wall(2.0), 7.0, 0.0, 1.0, 0.5)
    np.testing.assert_array_equal(same.nearest.alpha_deg, same.other_side.alpha_deg)


def test_the_exemption_opens_a_recognised_doorway(tmp_path) -> None:
    """A wall 2 m ahead with a door in front of the middle transducer (d3 sees 4 m)."""
    from sonarmap.config import load_config
    from sonarmap.fuse import fuse

    ranges = lobe_wall(2.0)
    ranges[2] = 4.0
    rows = ["time,x,y,theta,sensor,range,sensor_x,sensor_y,sensor_yaw"]
    for n in range(10):
        rows += [f"{n * 0.1:.1f},0,0,0,{k},{r:.4f},0,0,{YAWS[k]:.6f}" for k, r in enumerate(ranges)]
    log = tmp_path / "door.csv"
    log.write_text("\n".join(rows) + "\n")
    opened = fuse([log], load_config())
    closed = fuse([log], load_config(None, ["doorway.exemption=false"]))
    j, i = opened.grid.cell_of(2.6, 0.0)  # in the doorway, beyond the wall line
    assert opened.occupancy()[j, i] < closed.occupancy()[j, i] - 0.05
    assert closed.occupancy()[j, i] == pytest.approx(0.5)  # the circle (M = 2 m) stops short


def test_ring_positions_follow_the_mounts_counter_clockwise() -> None:
    from sonarmap.batch import _ring_positions

    sensor = np.array([7, 3, 9, 3, 7])
    yaw = np.radians([-10.0, 90.0, 180.0, 90.0, -10.0])  # 7 at 350°, 3 at 90°, 9 at 180°
    position, count = _ring_positions(sensor, yaw)
    assert count == 3 and position.tolist() == [2, 0, 1, 0, 2]


def test_recognitions_of_one_doorway_cluster_into_one() -> None:
    from sonarmap.batch import DoorwayReadings
    from sonarmap.doorways import cluster_doorways

    x = np.array([2.0, 2.2, 2.45, 8.0])
    y = np.array([6.0, 6.0, 6.01, 3.0])
    readings = DoorwayReadings(np.arange(4.0), np.zeros(4, dtype=np.int64), x, y, np.full(4, 90.0),
                               np.full(4, 90.0), np.zeros(4), np.array([0.0, 0.0, 0.0, 1.5708]),
                               np.full(4, 2.0))
    index, doorways = cluster_doorways(readings, radius_m=0.3)
    assert index.tolist() == [0, 0, 0, 1]
    assert [d.count for d in doorways] == [3, 1]
    assert (doorways[0].x_m, doorways[0].y_m) == pytest.approx((2.2167, 6.0033), abs=1e-3)
    assert doorways[0].start_m[0] == pytest.approx(2.0, abs=0.01)
    assert doorways[0].end_m[0] == pytest.approx(2.45, abs=0.01)
    index, doorways = cluster_doorways(readings, radius_m=0.3, min_sightings=2)
    assert index.tolist() == [0, 0, 0, -1] and [d.count for d in doorways] == [3]


def test_detect_doors_finds_the_laboratorys_two_doorways(tmp_path) -> None:
    import csv
    from pathlib import Path

    from click.testing import CliRunner

    from sonarmap.cli import main

    sample = Path(__file__).resolve().parents[1] / "samples" / "laboratory.csv"
    out = tmp_path / "doors"
    result = CliRunner().invoke(main, ["detect-doors", str(sample), "--out", str(out)])
    assert result.exit_code == 0, result.output
    assert sorted(p.name for p in out.iterdir()) == ["doors.csv", "doors.png", "doorways.csv"]
    with open(out / "doorways.csv", newline="") as handle:
        found = [(float(row["x_m"]), float(row["y_m"])) for row in csv.DictReader(handle)]
    # the world's doorways: north [1.6, 2.5] x {6}, east {8} x [2.6, 3.5]; nothing else
    assert len(found) == 2, found
    for x, y in ((2.05, 6.0), (8.0, 3.05)):
        assert any(math.hypot(fx - x, fy - y) < 0.5 for fx, fy in found), (x, y, found)
    again = CliRunner().invoke(main, ["detect-doors", str(sample), "--out", str(out)])
    assert again.exit_code == 1 and "--overwrite" in again.output


def test_train_writes_a_thresholds_file_that_fuse_and_detect_doors_accept(tmp_path) -> None:
    import re
    from pathlib import Path

    import yaml
    from click.testing import CliRunner

    from sonarmap.cli import main
    from sonarmap.config import load_config

    root = Path(__file__).resolve().parents[1]
    world = root / "samples" / "worlds" / "laboratory.yaml"
    thresholds = tmp_path / "thresholds.yaml"
    runner = CliRunner()
    result = runner.invoke(main, ["detect-doors", "train", str(world), "--out", str(thresholds),
                                  "--seeds", "3", "--held-out", "1"])
    assert result.exit_code == 0, result.output
    found = re.search(r"held out, overall, doorways: precision \S+, recall (\S+) \((\d+) found",
                      result.output)
    assert found is not None and int(found.group(2)) >= 1, result.output
    learned = yaml.safe_load(thresholds.read_text())["doorway"]
    assert 1 <= learned["max_angle_deg"] <= 45 and 0.02 <= learned["max_dist_m"] <= 1.0
    config = load_config(None, [], thresholds)
    assert config.doorway.max_angle_deg == learned["max_angle_deg"]
    assert load_config(None, ["doorway.max_dist_m=0.5"], thresholds).doorway.max_dist_m == 0.5
    sample = str(root / "samples" / "laboratory.csv")
    for command in (["fuse"], ["detect-doors"]):
        done = runner.invoke(main, [*command, sample, "-o", str(tmp_path / command[0]), "-q"
                                    if command == ["fuse"] else "--overwrite",
                                    "--thresholds", str(thresholds)])
        assert done.exit_code == 0, done.output
    again = runner.invoke(main, ["detect-doors", "train", str(world), "--out", str(thresholds)])
    assert again.exit_code == 1 and "--overwrite" in again.output


def test_a_thresholds_file_holds_only_a_doorway_section(tmp_path) -> None:
    from sonarmap.config import load_config
    from sonarmap.errors import ConfigError

    path = tmp_path / "t.yaml"
    path.write_text("doorway:\n  max_angle_deg: 12\ngrid:\n  resolution_m: 0.2\n")
    with pytest.raises(ConfigError, match="doorway: section and nothing else"):
        load_config(None, [], path)
    path.write_text("doorway:\n  max_angel_deg: 12\n")
    with pytest.raises(ConfigError, match="t.yaml:2: doorway.max_angel_deg: unknown key"):
        load_config(None, [], path)


def test_train_refuses_worlds_without_a_doorway(tmp_path) -> None:
    from pathlib import Path

    from click.testing import CliRunner

    from sonarmap.cli import main

    world = Path(__file__).resolve().parents[1] / "samples" / "worlds" / "specular_room.yaml"
    result = CliRunner().invoke(main, ["detect-doors", "train", str(world), "--out",
                                       str(tmp_path / "t.yaml"), "--seeds", "2", "--held-out", "1"])
    assert result.exit_code == 1 and "no labelled doorway" in result.output
    assert not (tmp_path / "t.yaml").exists()


def test_unevenly_spaced_transducers_are_not_consecutive() -> None:
    ranges = square_wall(2.0)
    ranges[2] = 4.0
    gap = np.radians([-54.0, -18.0, 0.0, 18.0, 36.0])  # d1 is 36° from d2: one is missing
    found = doorway_candidates(np.zeros(5), np.arange(5), 5, np.zeros(5), np.zeros(5), gap,
                               ranges, 7.0, 0.0, 1.0, 0.5)
    assert not found.valid[2]
    wide = np.radians([-120.0, -60.0, 0.0, 60.0, 120.0])  # five spanning two thirds of a turn
    found = doorway_candidates(np.zeros(5), np.arange(5), 5, np.zeros(5), np.zeros(5), wide,
                               ranges, 7.0, 0.0, 1.0, 0.5)
    assert not found.valid.any()


def test_the_labels_point_through_and_look_through_a_doorway() -> None:
    from sonarmap.heuristics.doorway_training import crossing_m

    door = ((2.0, -0.45), (2.0, 0.45))
    sx, sy = np.zeros(4), np.array([0.0, 0.0, 0.3, 0.6])
    ux, uy = np.ones(4), np.zeros(4)
    t = crossing_m(sx, sy, ux, uy, door)
    assert t[:3].tolist() == pytest.approx([2.0, 2.0, 2.0]) and t[3] == math.inf  # 0.6: beside it
    assert crossing_m(sx[:1], sy[:1], -ux[:1], uy[:1], door)[0] == math.inf  # behind the sensor


def test_bench_reports_trained_and_configured_thresholds_per_world(tmp_path) -> None:
    """A small `detect-doors bench`: the laboratory, 3 seeds, 1 held out."""
    import re
    from pathlib import Path

    from click.testing import CliRunner

    from sonarmap.cli import main

    world = Path(__file__).resolve().parents[1] / "samples" / "worlds" / "laboratory.yaml"
    result = CliRunner().invoke(main, ["detect-doors", "bench", str(world), "--seeds", "3",
                                       "--held-out", "1"])
    assert result.exit_code == 0, result.output
    rows = re.findall(r"held out, (\S+), (doorways|readings): precision (\S+), recall (\S+) "
                      r"\((\d+) found, (\d+) false, (\d+) missed\)", result.output)
    assert len(rows) == 8, result.output  # (laboratory, overall) x (doorways, readings) x 2
    for _name, _unit, precision, recall, found, false, missed in rows:
        found, false, missed = int(found), int(false), int(missed)
        if found + false:
            assert float(precision) == pytest.approx(found / (found + false), abs=5e-4)
        if found + missed:
            assert float(recall) == pytest.approx(found / (found + missed), abs=5e-4)
    # the held-out laboratory run has two doorways to find; the shipped thresholds find both
    configured = result.output.split("configured:")[1]
    assert re.search(r"laboratory.yaml, doorways: precision 1.000, recall 1.000 \(2 found, 0 false",
                     configured), result.output


def test_the_exemption_and_the_cleared_opening_open_the_laboratorys_doorways() -> None:
    """Labels across both doorways' openings (0.15 m off each jamb, 7 cells): the two rows of
    cells on the wall line (truth marks both rows of a wall on a grid line; in a doorway both
    are free) and the room beyond, 0.25 m past the line."""
    from pathlib import Path

    from sonarmap.config import load_config
    from sonarmap.decision import Label
    from sonarmap.fuse import fuse

    sample = Path(__file__).resolve().parents[1] / "samples" / "laboratory.csv"

    def empty_in_openings(overrides: list[str]) -> dict[str, int]:
        result = fuse([sample], load_config(None, overrides))
        labels, grid, across = result.labels(), result.grid, np.linspace(0.15, 0.75, 40)
        rows = {"north 5.95": [(1.6 + a, 5.95) for a in across],  # the wall y = 6, x 1.6..2.5
                "north 6.05": [(1.6 + a, 6.05) for a in across],
                "north beyond": [(1.6 + a, 6.25) for a in across],
                "east 7.95": [(7.95, 2.6 + a) for a in across],  # the wall x = 8, y 2.6..3.5
                "east 8.05": [(8.05, 2.6 + a) for a in across],
                "east beyond": [(8.25, 2.6 + a) for a in across]}
        return {name: sum(int(labels[j, i] == Label.EMPTY)
                          for j, i in {grid.cell_of(float(x), float(y)) for x, y in points})
                for name, points in rows.items()}

    opened = empty_in_openings([])
    # the paper's plain circle (§4, M the half-scan's nearest echo) and nothing beyond the paper
    plain = empty_in_openings(["doorway.exemption=false", "doorway.clear_opening=false",
                               "safety_circle.bound=circle", "safety_circle.known_surfaces=false"])
    assert all(count >= 6 for count in opened.values()), opened
    assert all(count <= 1 for count in plain.values()), plain
    # which part does what: without the cleared opening the arcs of the echoes from beside the
    # doors keep the wall line occupied; without the exemption the rooms beyond stay unknown
    kept = empty_in_openings(["doorway.clear_opening=false"])
    assert kept["north 6.05"] <= 1 and kept["east 8.05"] <= 1 and kept["north beyond"] >= 6, kept
    closed = empty_in_openings(["doorway.exemption=false"])
    assert closed["north beyond"] <= 1 and closed["east beyond"] <= 1, closed


def test_a_cluster_finds_a_doorway_only_if_it_points_through_it() -> None:
    """Two scans recognise an opening at (2, 0); a doorway segment through it is found, one
    0.35 m beside it (within the 0.5 m match, but no recognition points through it) is not."""
    from sonarmap.heuristics.doorway import doorway_windows
    from sonarmap.heuristics.doorway_training import Examples, evaluate_doorways

    ranges = np.tile(square_wall(2.0), 2)
    ranges[[2, 7]] = 4.0
    time = np.repeat([0.0, 5.0], 5)
    windows = doorway_windows(time, np.tile(np.arange(5), 2), 5, np.zeros(10), np.zeros(10),
                              np.tile(YAWS, 2), ranges, 7.0, 0.0, 1.0, 0.5)
    through = np.isin(np.arange(10), [2, 7])
    for segment, found in ((((2.0, -0.45), (2.0, 0.45)), True),
                           (((2.0, 0.35), (2.0, 1.25)), False)):
        pointed = np.where(through & found, 0, -1)
        run = Examples(windows, pointed >= 0, pointed, through & found, (segment,),
                       np.array([True]))
        counts = evaluate_doorways([run], DoorwayConfig())
        assert (counts.true_positives, counts.false_positives) == ((1, 0) if found else (0, 1))


@pytest.mark.parametrize("settings", [[], ["doorway.max_angle_deg=60", "doorway.max_dist_m=1.0",
                                           "doorway.min_depth_m=0.05"]])
@pytest.mark.parametrize("name", ["laboratory.csv", "office.mcap", "square_room.csv"])
def test_recognised_doorways_are_those_both_windows_find_bit_for_bit(settings, name) -> None:
    """The compiled pass that fuse takes gives what doorway_windows().recognised gives, for the
    readings taken as d3 (the permissive thresholds recognise hundreds; walls with gaps too)."""
    from pathlib import Path

    from sonarmap.batch import transducer_poses
    from sonarmap.config import load_config
    from sonarmap.heuristics.doorway import doorway_windows, recognised_doorways
    from sonarmap.io import log_options, read_log

    config = load_config(None, settings)
    log = read_log(Path(__file__).resolve().parents[1] / "samples" / name, log_options(config))
    x, y, yaw, position, count = transducer_poses(log, config.sensors)
    sensors = config.sensors
    args = (log.time_s, position, count, x, y, yaw, log.range_m, sensors.max_range_m,
            sensors.beam_width_rad, config.safety_circle.window_s)
    door, features = doorway_windows(*args, config.doorway.min_depth_m).recognised(config.doorway)
    d3 = slice(len(log) // 3, len(log) - 100)
    inside = np.zeros(len(log), dtype=bool)
    inside[d3] = True
    for among, expected in ((slice(None), door), (d3, door & inside)):
        found, got = recognised_doorways(*args, config.doorway, among)
        np.testing.assert_array_equal(found, expected)
        for name_ in ("alpha_deg", "beta_deg", "d_m", "point_x_m", "point_y_m", "wall_yaw_rad",
                      "distance_m"):
            assert getattr(got, name_).tobytes() == getattr(features, name_)[expected].tobytes()
    assert np.count_nonzero(door & ~inside) > 0 or not settings
    assert np.count_nonzero(door) > (100 if settings else 0) or (name == "square_room.csv"
                                                                 and not settings)

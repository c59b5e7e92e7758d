"""From logged readings to world-frame beams: REP 103 frames, REP 117 ranges, no-echo policy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sonarmap.batch import beams_from_logs, robot_path
from sonarmap.config import Firing, NoEcho, load_config
from sonarmap.readings import RangeKind, SonarLog, classify_ranges
from sonarmap.ring import ring_mounts
from sonarmap.scans import group_scans

SENSORS = load_config().sensors
CONFIG = load_config()


def sonar_log(sensor, range_m, x=0.0, y=0.0, theta=0.0, **extra) -> SonarLog:
    n = len(sensor)
    full = lambda v: np.full(n, v, dtype=np.float64)  # noqa: E731
    return SonarLog("test", np.arange(n, dtype=np.float64), full(x), full(y), full(theta),
                    np.asarray(sensor, dtype=np.int64), np.asarray(range_m, dtype=np.float64),
                    **extra)


def test_ranges_are_classified_as_rep117_says() -> None:
    kinds = classify_ranges(np.array([1.0, 7.0, 9.0, math.inf, -math.inf, math.nan, 0.1]),
                            0.2, 7.0)
    assert kinds.tolist() == [RangeKind.ECHO, RangeKind.NO_ECHO, RangeKind.NO_ECHO,
                              RangeKind.NO_ECHO, RangeKind.TOO_CLOSE, RangeKind.ERRONEOUS,
                              RangeKind.BELOW_MIN_RANGE]


def test_the_default_ring_is_the_papers() -> None:
    x, y, yaw = ring_mounts(SENSORS)
    assert len(yaw) == 20
    assert np.degrees(yaw[5]) == pytest.approx(90.0)  # 18 degrees apart, counter-clockwise
    assert (x[5], y[5]) == pytest.approx((0.0, 0.2))


def test_transducers_are_placed_in_the_world_by_the_robot_pose() -> None:
    # robot at (1, 2) facing +y: transducer 0 (forward) sits 0.2 m ahead, looking +y
    _, beams = beams_from_logs([sonar_log([0, 5], [1.5, 2.0], x=1.0, y=2.0, theta=math.pi / 2)],
                               CONFIG)
    batch = beams.batch
    assert batch.sensor_x_m == pytest.approx([1.0, 0.8])
    assert batch.sensor_y_m == pytest.approx([2.2, 2.0])
    assert batch.sensor_yaw_rad == pytest.approx([math.pi / 2, math.pi])
    assert batch.range_m.tolist() == [1.5, 2.0]
    # the robot, not the transducer, is the d = 0 of distance decay (§2.1)
    assert batch.robot_x_m.tolist() == [1.0, 1.0] and batch.robot_y_m.tolist() == [2.0, 2.0]


def test_logged_mounts_override_the_ring() -> None:
    log = sonar_log([3], [1.0], theta=math.pi, mount_x_m=np.array([0.5]),
                    mount_y_m=np.array([0.0]), mount_yaw_rad=np.array([0.25]))
    batch = beams_from_logs([log], CONFIG)[1].batch
    assert (batch.sensor_x_m[0], batch.sensor_y_m[0]) == pytest.approx((-0.5, 0.0))
    assert batch.sensor_yaw_rad[0] == pytest.approx(math.pi + 0.25)


def test_unusable_readings_are_counted_by_reason() -> None:
    ranges = [1.0, math.inf, 7.5, -math.inf, math.nan, 0.05]
    [facts], beams = beams_from_logs([sonar_log([0, 1, 2, 3, 4, 5], ranges)], CONFIG)
    assert facts.read == 6 and len(beams.batch) == 1
    assert facts.skipped == {"no_echo": 2, "too_close": 1, "erroneous": 1, "below_min_range": 1}
    assert facts.cleared == 0


def test_no_echo_can_clear_the_beam_with_reduced_weight() -> None:
    config = load_config(None, ["sensors.no_echo=clear", "sensors.no_echo_weight=0.3"])
    assert config.sensors.no_echo is NoEcho.CLEAR
    [facts], beams = beams_from_logs([sonar_log([0, 1], [1.0, math.inf])], config)
    batch = beams.batch
    assert batch.range_m.tolist() == [1.0, 7.0]
    assert batch.empty_weight.tolist() == [1.0, 0.3]
    assert batch.occ_weight.tolist() == [1.0, 0.0]
    assert facts.cleared == 1 and facts.skipped == {}


def test_interlaced_firing_groups_rounds_of_even_then_odd_transducers() -> None:
    sensor = np.array([0, 2, 4, 1, 3, 5, 0, 2, 2, 4])
    assert group_scans(sensor, Firing.INTERLACED).tolist() == [0, 0, 0, 1, 1, 1, 2, 2, 3, 3]
    assert group_scans(sensor, Firing.SEQUENTIAL).tolist() == [0, 0, 0, 0, 0, 0, 1, 1, 2, 2]


def test_scans_are_counted_from_the_log_or_the_firing_scheme() -> None:
    assert beams_from_logs([sonar_log([0, 2, 1, 3], [1.0] * 4)], CONFIG)[0][0].scans == 2
    logged = sonar_log([0, 2, 1, 3], [1.0] * 4, scan=np.array([4, 4, 4, 9]))
    assert beams_from_logs([logged], CONFIG)[0][0].scans == 2


def test_the_path_keeps_distinct_positions_only() -> None:
    log = SonarLog("t", np.zeros(4), np.array([0.0, 0.0, 1.0, 1.0]), np.zeros(4), np.zeros(4),
                   np.zeros(4, dtype=np.int64), np.ones(4))
    assert robot_path(log).tolist() == [[0.0, 0.0], [1.0, 0.0]]

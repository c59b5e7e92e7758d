"""The synthetic warehouse log of ``make bench``'s scale rows: ranges, path and file."""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent / "bench"))

import site_log  # noqa: E402

from sonarmap.config import load_config  # noqa: E402
from sonarmap.io import LogOptions, read_log  # noqa: E402


def test_cast_stops_at_the_first_occupied_cell_or_gives_inf() -> None:
    occupied = np.zeros((100, 100), dtype=np.bool_)
    occupied[:, 70] = True  # a wall at x in [7.0, 7.1) with 0.1 m cells
    ox, oy = np.array([2.05, 2.05, 2.05, 7.5]), np.array([5.0, 5.0, 5.0, 5.0])
    yaw = np.array([0.0, math.pi / 4, math.pi, 0.0])
    got = site_log.cast(occupied, 0.1, ox, oy, yaw, 7.5)
    np.testing.assert_allclose(got[:2], [4.95, 4.95 * math.sqrt(2)], atol=1e-9)
    assert got[2] == np.inf and got[3] == np.inf  # 2.05 m to the edge; the wall behind


def test_the_drive_is_continuous_and_stays_in_the_site() -> None:
    sensors = load_config().sensors
    scans = np.arange(0, site_log.FULL_READINGS // sensors.count, 97)
    x, y, _ = site_log.robot_poses(scans, sensors)
    step = np.hypot(np.diff(x), np.diff(y))
    assert step.max() <= 97 * site_log.path_length_m() / scans[-1] * 1.001
    assert x.min() >= site_log.EDGE_M - 1e-9 and x.max() <= site_log.SITE_M - site_log.EDGE_M + 1e-9
    assert y.max() > site_log.SITE_M - 2 * site_log.LANE_SPACING_M  # the whole site is driven
    occupied = site_log.site_raster()
    cells = np.floor(np.column_stack([y, x]) / site_log.RASTER_M).astype(int)
    assert not occupied[cells[:, 0], cells[:, 1]].any()


def test_site_logs_are_prefixes_of_one_drive_in_the_csv_contract(tmp_path: Path) -> None:
    sensors = load_config().sensors
    paths = {300: tmp_path / "short.csv", 2_000: tmp_path / "long.csv"}
    site_log.write_site_logs(paths, sensors)
    options = LogOptions(sensor_count=sensors.count)
    short, long = read_log(paths[300], options), read_log(paths[2_000], options)
    assert (len(short), len(long)) == (300, 2_000)
    np.testing.assert_array_equal(short.range_m, long.range_m[:300])
    echoes = np.isfinite(long.range_m)
    assert 0.3 < echoes.mean() < 1.0
    assert np.all(long.range_m[echoes] < sensors.max_range_m)


def test_cast_gives_inf_beyond_the_maximum_range() -> None:
    occupied = np.zeros((100, 100), dtype=np.bool_)
    occupied[:, 70] = True
    got = site_log.cast(occupied, 0.1, np.array([2.05]), np.array([5.0]), np.array([math.pi / 4]), 7.0)
    assert got[0] == np.inf  # the wall is 7.0004 m away along the diagonal

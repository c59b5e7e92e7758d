"""A straight wall seen from many positions fuses, with every shipped config, into the right map.

The log is computed here from geometry, not simulated.  The wall is the plane
y = WALL_Y and the robot drives parallel to it along y = 0 with the paper's
ring.  A sonar sees a smooth plane only when the plane's normal lies inside its
lobe, and then returns the perpendicular distance (the "region of constant depth"
of Leonard & Durrant-Whyte, Directed Sonar Sensing, 1992); every other transducer
gets no echo.  The assertions are made cell by cell.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sonarmap.config import load_config
from sonarmap.decision import Label
from sonarmap.fuse import fuse

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROOT / "configs").glob("*.yaml"))
WALL_Y = 1.45  # a row of cell centres of any grid aligned on multiples of 0.1 m
START_X, END_X, STEP_M = 1.0, 5.0, 0.02


def wall_log(path: Path) -> None:
    config = load_config()
    ring = config.sensors
    half = ring.beam_width_rad / 2
    rows = ["time,x,y,theta,sensor,range"]
    for n in range(round((END_X - START_X) / STEP_M) + 1):
        x = START_X + n * STEP_M
        for sensor in range(n % 2, ring.count, 2):  # interlaced: even round, odd round, ...
            yaw = ring.first_angle_rad + sensor * ring.spacing_rad
            off_normal = math.remainder(yaw - math.pi / 2, 2 * math.pi)
            sensor_y = ring.radius_m * math.sin(yaw)
            r = f"{WALL_Y - sensor_y:.6f}" if abs(off_normal) < half else ""
            rows.append(f"{n * 0.05:.2f},{x:.3f},0.0,0.0,{sensor},{r}")
    path.write_text("\n".join(rows) + "\n", encoding="utf-8")


@pytest.mark.parametrize("config_path", CONFIGS, ids=[p.stem for p in CONFIGS])
def test_straight_wall(config_path: Path, tmp_path: Path) -> None:
    log = tmp_path / "wall.csv"
    wall_log(log)
    config = load_config(config_path)
    result = fuse([log], config)
    grid, labels = result.grid, result.labels()
    res, eps = grid.resolution_m, config.sensors.max_error_m
    ring_y = config.sensors.radius_m
    j, i = np.indices(labels.shape)
    x = grid.origin_x_m + (i + 0.5) * res
    y = grid.origin_y_m + (j + 0.5) * res

    occupied = labels == Label.OCCUPIED
    assert occupied.any()
    assert np.all(np.abs(y[occupied] - WALL_Y) <= res + 1e-9), "occupied cells off the wall"

    # Cells seen across the whole beam width: away from the path's ends by the beam's
    # half-width at the wall.
    inset = (WALL_Y - ring_y) * math.tan(config.sensors.beam_width_rad / 2)
    seen = (x >= START_X + inset) & (x <= END_X - inset)
    on_wall = seen & (np.abs(y - WALL_Y) < res / 2)
    assert np.all(labels[on_wall] == Label.OCCUPIED), "the wall has gaps"
    # Between the ring and the wall.  Every model's emptiness falls to 0 at δ = R - ε,
    # so the last cell before R - ε may stay unknown.
    between = seen & (y > ring_y + res) & (y < WALL_Y - eps - res)
    assert between.sum() >= 8 * on_wall.sum()
    assert np.all(labels[between] == Label.EMPTY), "cells between robot and wall not empty"
    behind = y > WALL_Y + res / 2
    assert not np.any(labels[behind] == Label.EMPTY), "emptiness behind the wall"

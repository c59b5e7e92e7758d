"""A synthetic warehouse log for the scale rows of ``make bench``, generated fast.

A 200 m × 200 m site: perimeter walls and rows of shelves (0.5 m deep, 6 m long,
2 m gaps) between lanes 4 m apart, plus a pillar every 20 m along each lane's far
side.  The robot drives a lawnmower path — along a lane, over to the next at the
site's edge, back along it — at a constant speed chosen so that
:data:`FULL_READINGS` readings cover the whole site once; a scan of the default
ring every 0.1 s, all transducers together.  Ranges are cast through a 0.05 m
raster of the site (Amanatides-Woo traversal, numba), with 1 cm of Gaussian
noise; no return within the maximum range is a no-echo reading (``inf``).  A
shorter log is the same drive's first readings.

The log is a CSV file in the project's contract (with a ``scan`` column): CSV is
the contract every reader starts from, it is read faster than sonarmap's native
MCAP (one JSON message a reading), and it can be written a chunk at a time with
one bulk ``%`` format per chunk — about a million rows a second — where the MCAP
writer encodes a message per reading.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator
from pathlib import Path

import numba
import numpy as np
import numpy.typing as npt

from sonarmap.config import SensorConfig
from sonarmap.ring import ring_mounts

SITE_M = 200.0
RASTER_M = 0.05
LANE_SPACING_M = 4.0
EDGE_M = 3.0  # lanes run from EDGE_M to SITE_M - EDGE_M; turns are made there
SCAN_S = 0.1
FULL_READINGS = 10_000_000
NOISE_M = 0.01
CHUNK_SCANS = 50_000
HEADER = "time,x,y,theta,sensor,range,scan\n"
ROW = "%.1f,%.3f,%.3f,%.4f,%d,%.3f,%d\n"


def site_raster() -> npt.NDArray[np.bool_]:
    """Occupied cells of the site, [row (y), column (x)] at :data:`RASTER_M`."""
    cells = round(SITE_M / RASTER_M)
    occupied = np.zeros((cells, cells), dtype=np.bool_)
    wall = round(0.2 / RASTER_M)
    occupied[:wall], occupied[-wall:], occupied[:, :wall], occupied[:, -wall:] = True, True, True, True

    def box(x0: float, x1: float, y0: float, y1: float) -> None:
        occupied[round(y0 / RASTER_M):round(y1 / RASTER_M), round(x0 / RASTER_M):round(x1 / RASTER_M)] = True

    for lane in lane_ys()[:-1]:
        middle = lane + LANE_SPACING_M / 2
        for x0 in np.arange(EDGE_M + 3.0, SITE_M - EDGE_M - 9.0, 8.0):
            box(x0, x0 + 6.0, middle - 0.25, middle + 0.25)
        for x0 in np.arange(EDGE_M + 10.0, SITE_M - EDGE_M - 3.0, 20.0):
            box(x0, x0 + 0.4, lane + 1.3, lane + 1.7)
    return occupied


def lane_ys() -> npt.NDArray[np.float64]:
    return np.arange(EDGE_M, SITE_M - EDGE_M + 1e-9, LANE_SPACING_M)


def path_length_m() -> float:
    lanes = lane_ys()
    return len(lanes) * (SITE_M - 2 * EDGE_M) + (len(lanes) - 1) * LANE_SPACING_M


def robot_poses(scans: npt.NDArray[np.int64], sensors: SensorConfig
                ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """x, y, heading at each scan index on the lawnmower path."""
    step_m = path_length_m() / (FULL_READINGS / sensors.count)
    s = scans * step_m
    lane_m = SITE_M - 2 * EDGE_M
    period = lane_m + LANE_SPACING_M
    lane = np.minimum(s // period, len(lane_ys()) - 1)
    along = s - lane * period
    on_lane = along <= lane_m
    forward = lane % 2 == 0
    x_on = np.where(forward, EDGE_M + along, SITE_M - EDGE_M - along)
    x = np.where(on_lane, x_on, np.where(forward, SITE_M - EDGE_M, EDGE_M))
    y = EDGE_M + lane * LANE_SPACING_M + np.where(on_lane, 0.0, along - lane_m)
    theta = np.where(on_lane, np.where(forward, 0.0, math.pi), math.pi / 2)
    return x, y, theta


@numba.njit(cache=True)
def cast(occupied: npt.NDArray[np.bool_], cell_m: float, ox: npt.NDArray[np.float64],
         oy: npt.NDArray[np.float64], yaw: npt.NDArray[np.float64], max_m: float
         ) -> npt.NDArray[np.float64]:
    """Distance from each origin along its yaw to the first occupied cell, inf if beyond max_m."""
    out = np.full(ox.size, np.inf)
    rows, cols = occupied.shape
    for k in range(ox.size):
        dx, dy = math.cos(yaw[k]), math.sin(yaw[k])
        i, j = int(ox[k] / cell_m), int(oy[k] / cell_m)
        step_i = 1 if dx > 0 else -1
        step_j = 1 if dy > 0 else -1
        t_di = cell_m / abs(dx) if dx != 0 else np.inf
        t_dj = cell_m / abs(dy) if dy != 0 else np.inf
        t_i = ((i + (step_i > 0)) * cell_m - ox[k]) / dx if dx != 0 else np.inf
        t_j = ((j + (step_j > 0)) * cell_m - oy[k]) / dy if dy != 0 else np.inf
        t = 0.0
        while t <= max_m:
            if not (0 <= i < cols and 0 <= j < rows):
                break
            if occupied[j, i]:
                out[k] = t
                break
            if t_i < t_j:
                t, i, t_i = t_i, i + step_i, t_i + t_di
            else:
                t, j, t_j = t_j, j + step_j, t_j + t_dj
    return out


def chunks(readings: int, sensors: SensorConfig, seed: int = 0
           ) -> Iterator[npt.NDArray[np.float64]]:
    """The log's rows as (n, 7) float arrays in the CSV's column order, a chunk at a time."""
    occupied = site_raster()
    mount_x, mount_y, mount_yaw = ring_mounts(sensors)
    rng = np.random.default_rng(seed)
    scans_total = math.ceil(readings / sensors.count)
    for first in range(0, scans_total, CHUNK_SCANS):
        scans = np.arange(first, min(first + CHUNK_SCANS, scans_total))
        x, y, theta = (column[:, None] for column in robot_poses(scans, sensors))
        cos_t, sin_t = np.cos(theta), np.sin(theta)
        sensor_x = x + cos_t * mount_x - sin_t * mount_y
        sensor_y = y + sin_t * mount_x + cos_t * mount_y
        yaw = theta + mount_yaw
        hit = cast(occupied, RASTER_M, sensor_x.ravel(), sensor_y.ravel(), yaw.ravel(),
                   sensors.max_range_m)
        noisy = hit + rng.normal(0.0, NOISE_M, hit.size)
        range_m = np.where(noisy >= sensors.max_range_m, np.inf,
                           np.maximum(noisy, sensors.min_range_m))
        shape = sensor_x.shape
        rows = np.column_stack([np.broadcast_to(scans[:, None] * SCAN_S, shape).ravel(),
                                np.broadcast_to(x, shape).ravel(), np.broadcast_to(y, shape).ravel(),
                                np.broadcast_to(theta, shape).ravel(),
                                np.broadcast_to(np.arange(sensors.count), shape).ravel(), range_m,
                                np.broadcast_to(scans[:, None], shape).ravel()])
        yield rows[:max(0, readings - first * sensors.count)]


def write_site_logs(paths: dict[int, Path], sensors: SensorConfig) -> None:
    """Write the drive's first ``n`` readings to ``paths[n]`` for every n, in one pass."""
    with contextlib.ExitStack() as stack:
        handles = {n: stack.enter_context(open(path, "w", encoding="utf-8", newline="\n"))
                   for n, path in paths.items()}
        for handle in handles.values():
            handle.write(HEADER)
        written = 0
        for rows in chunks(max(paths), sensors):
            for n, handle in handles.items():
                part = rows[:max(0, n - written)]
                if len(part):
                    handle.write((ROW * len(part)) % tuple(part.ravel().tolist()))
            written += len(rows)

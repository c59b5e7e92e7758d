"""Ground truth of a simulated world: every cell free, occupied or unreachable.

What :mod:`sonarmap.score` compares a fused map with; ``sonarmap simulate --truth``
writes it as truth.npz.
"""

from __future__ import annotations

import enum
import math

import numpy as np
import numpy.typing as npt

from sonarmap.grid import GridGeometry
from sonarmap.world import Point, World

FloatArray = npt.NDArray[np.float64]


class TruthLabel(enum.IntEnum):
    """Ground-truth cell labels of :func:`truth_raster`."""

    FREE = 0
    OCCUPIED = 1
    UNREACHABLE = 2


def truth_raster(world: World, grid: GridGeometry) -> npt.NDArray[np.int8]:
    """Ground truth on ``grid`` (row 0 = lowest y), as :class:`TruthLabel` values.

    OCCUPIED: cells whose square a wall segment or obstacle edge passes through
    or touches, and cells whose centre is inside an obstacle.  FREE: other cells
    whose centre is inside a ``free`` polygon.  UNREACHABLE: everything else.
    """
    res = grid.resolution_m
    cx = (grid.origin_x_m + (np.arange(grid.width, dtype=np.float64) + 0.5) * res)[None, :]
    cy = (grid.origin_y_m + (np.arange(grid.height, dtype=np.float64) + 0.5) * res)[:, None]
    free = np.zeros(grid.shape, dtype=bool)
    for polygon in world.free_m:
        free |= _inside(polygon, cx, cy)
    occupied = np.zeros(grid.shape, dtype=bool)
    for obstacle in world.obstacles:
        occupied |= _inside(obstacle.points_m, cx, cy)
    for (a, b), _ in world.segments():
        _mark_segment(occupied, grid, a, b)
    labels = np.full(grid.shape, TruthLabel.UNREACHABLE, dtype=np.int8)
    labels[free] = TruthLabel.FREE
    labels[occupied] = TruthLabel.OCCUPIED
    return labels


def _inside(polygon: tuple[Point, ...], x: FloatArray, y: FloatArray) -> npt.NDArray[np.bool_]:
    """Even-odd rule: whether each point (x, y) is inside the closed polygon (x, y broadcast)."""
    inside = np.zeros(np.broadcast_shapes(x.shape, y.shape), dtype=bool)
    for (x0, y0), (x1, y1) in zip(polygon, (*polygon[1:], polygon[0]), strict=True):
        crosses = (y0 > y) != (y1 > y)
        with np.errstate(divide="ignore", invalid="ignore"):
            x_cross = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
        inside ^= crosses & (x < x_cross)
    return inside


def _mark_segment(cells: npt.NDArray[np.bool_], grid: GridGeometry, a: Point, b: Point) -> None:
    """Set every cell the segment a-b passes through or touches.

    Between consecutive crossings of grid lines the segment stays in one cell,
    so the cells of its ends, of every crossing point and of the midpoints
    between crossings are exactly the cells it passes through.  A point on a
    grid line (to 1e-7 cell) touches the cells on both sides: a wall lying along
    a grid line marks both rows, whatever the rounding of the grid's origin.
    """
    res = grid.resolution_m
    params = [np.array([0.0, 1.0])]
    for p, q, origin in ((a[0], b[0], grid.origin_x_m), (a[1], b[1], grid.origin_y_m)):
        if p != q:
            lo, hi = min(p, q), max(p, q)
            lines = origin + res * np.arange(math.ceil((lo - origin) / res),
                                             math.floor((hi - origin) / res) + 1)
            params.append((lines - p) / (q - p))
    ts = np.unique(np.clip(np.concatenate(params), 0.0, 1.0))
    ts = np.concatenate([ts, (ts[:-1] + ts[1:]) / 2])
    u = (a[0] + ts * (b[0] - a[0]) - grid.origin_x_m) / res
    v = (a[1] + ts * (b[1] - a[1]) - grid.origin_y_m) / res
    for du in (-1e-7, 1e-7):
        for dv in (-1e-7, 1e-7):
            col = np.floor(u + du).astype(np.int64)
            row = np.floor(v + dv).astype(np.int64)
            ok = (row >= 0) & (row < grid.height) & (col >= 0) & (col < grid.width)
            cells[row[ok], col[ok]] = True


VISIBILITY_RAYS = 720  # 0.5° apart: at 7 m, 6 cm between rays, under a 0.1 m cell


def visible_cells(world: World, grid: GridGeometry, x_m: FloatArray, y_m: FloatArray,
                  max_range_m: float) -> npt.NDArray[np.bool_]:
    """Cells in line of sight within ``max_range_m`` of any of the positions (x, y).

    From each distinct position, rays every 0.5° run until the first wall or
    obstacle edge (or the range); every cell they cross is visible, and so is the
    cell of the wall point they stop at.  This is what a sensor on that path
    could observe at all, whatever a map made of it: the fair denominator for
    recall and coverage (:mod:`sonarmap.score`).
    """
    segments = np.array([(a[0], a[1], b[0], b[1]) for (a, b), _ in world.segments()],
                        dtype=np.float64).reshape(-1, 4)
    angles = np.linspace(0.0, 2.0 * math.pi, VISIBILITY_RAYS, endpoint=False)
    dx, dy = np.cos(angles), np.sin(angles)
    steps = np.arange(0.0, max_range_m, 0.5 * grid.resolution_m)
    visible = np.zeros(grid.shape, dtype=bool)
    for x, y in sorted(set(zip(np.round(x_m, 3).tolist(), np.round(y_m, 3).tolist(), strict=True))):
        reach = np.minimum(_first_hit(segments, x, y, dx, dy), max_range_m)
        t = np.minimum(steps[None, :], reach[:, None])  # points along each ray, the last on the wall
        t = np.concatenate([t, reach[:, None]], axis=1)
        col = np.floor((x + t * dx[:, None] - grid.origin_x_m) / grid.resolution_m).astype(np.int64)
        row = np.floor((y + t * dy[:, None] - grid.origin_y_m) / grid.resolution_m).astype(np.int64)
        ok = (row >= 0) & (row < grid.height) & (col >= 0) & (col < grid.width)
        visible[row[ok], col[ok]] = True
    return visible


def _first_hit(segments: npt.NDArray[np.float64], x: float, y: float, dx: FloatArray,
               dy: FloatArray) -> FloatArray:
    """Distance along each ray from (x, y) to the nearest segment (inf where none)."""
    if len(segments) == 0:
        return np.full(dx.shape, np.inf)
    ax, ay = segments[:, 0][None, :], segments[:, 1][None, :]
    ex, ey = (segments[:, 2] - segments[:, 0])[None, :], (segments[:, 3] - segments[:, 1])[None, :]
    rx, ry = dx[:, None], dy[:, None]
    denominator = rx * ey - ry * ex
    with np.errstate(divide="ignore", invalid="ignore"):  # parallel rays: no hit
        t = ((ax - x) * ey - (ay - y) * ex) / denominator
        u = ((ax - x) * ry - (ay - y) * rx) / denominator
    hit = (np.abs(denominator) > 1e-12) & (t > 1e-9) & (u >= 0.0) & (u <= 1.0)
    distances: FloatArray = np.where(hit, t, np.inf).min(axis=1)
    return distances

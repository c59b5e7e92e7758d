"""The opening of a recognised doorway, and the echoes whose arcs cross it (beyond the paper).

§5 exempts a doorway reading d3 from the safety circle, so its emptiness reaches
through the doorway; but the cells on the wall line itself stay occupied.  A
sonar's echo is placed on an arc across its whole 30° lobe (§3), so every echo
from the wall beside the door, taken from near enough that its arc sweeps over
the gap, puts occupancy into the opening too, and those arcs outnumber the few
recognitions.  Where the opening is known, that occupancy is known to be wrong:

* **The opening.**  Of d3's lobe, the rays within the critical angle γ
  (``safety_circle.critical_angle_deg``) of the wall line's normal meet the wall
  line squarely enough that any surface there, smooth or rough, would have
  echoed (:mod:`sonarmap.heuristics.surfaces`); d3 echoed at least
  ``doorway.min_depth_m`` beyond the line (or not at all), so nothing is there.
  The opening is where those rays cross the wall line, ±ε across it: the wall
  line through B along the wall's direction, at the normal's foot F
  (distance h from the transducer) plus h·tan(i) along it for incidences i within
  ±γ and inside the lobe.  Only recognitions of doorways seen at least
  ``doorway.min_sightings`` times count (:mod:`sonarmap.doorways`).
* **The echoes.**  An echo whose occupancy band (|δ - R| <= ε, inside its lobe,
  as the cone walker fills it) holds an opening cell's centre came from
  somewhere else on its arc: it puts no occupancy (its emptiness stays).

It fails where a recognition is false (a dropout in front of a wall twice in one
place): the wall's cells there lose the occupancy of the arcs that cross them,
and with emptiness reaching them they open.  d3's axis comes from the wall's
direction and α (the line P2-P4 is α counter-clockwise from the axis, §5).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numba
import numpy as np
import numpy.typing as npt

from sonarmap.grid import GridGeometry

if TYPE_CHECKING:
    from sonarmap.batch import DoorwayReadings

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class Openings:
    """The centres of the cells of every recognised doorway's opening, world frame."""

    x_m: FloatArray
    y_m: FloatArray

    def __len__(self) -> int:
        return int(self.x_m.size)


def opening_cells(readings: DoorwayReadings, grid: GridGeometry, beam_width_rad: float,
                  critical_angle_rad: float, max_error_m: float) -> Openings:
    """The openings of ``readings`` (recognitions of doorways seen often enough), see the module
    docstring; a recognition whose distance to B is not known adds nothing."""
    res = grid.resolution_m
    cells: set[tuple[int, int]] = set()
    for k in np.flatnonzero(np.isfinite(readings.distance_m)):
        wall = float(readings.wall_yaw_rad[k])
        axis = wall - math.radians(float(readings.alpha_deg[k]))
        t_b = float(readings.distance_m[k])
        sx = float(readings.point_x_m[k]) - t_b * math.cos(axis)
        sy = float(readings.point_y_m[k]) - t_b * math.sin(axis)
        normal = wall - 0.5 * math.pi  # the wall's normal facing away from the transducer
        h = t_b * math.sin(math.radians(float(readings.alpha_deg[k])))
        off = (axis - normal + math.pi) % (2.0 * math.pi) - math.pi  # the axis off the normal
        lo = max(-critical_angle_rad, off - 0.5 * beam_width_rad)  # within γ and inside the lobe
        hi = min(critical_angle_rad, off + 0.5 * beam_width_rad)
        if h <= 0.0 or lo > hi:
            continue
        first, last = h * math.tan(lo), h * math.tan(hi)
        along = np.linspace(first, last, int(math.ceil((last - first) / (0.25 * res))) + 1)
        across = np.linspace(-max_error_m, max_error_m,
                             int(math.ceil(2.0 * max_error_m / (0.25 * res))) + 1)
        fx = sx + h * math.cos(normal) + across[:, None] * math.cos(normal)
        fy = sy + h * math.sin(normal) + across[:, None] * math.sin(normal)
        x = fx + along[None, :] * math.cos(wall)
        y = fy + along[None, :] * math.sin(wall)
        cells.update(zip(np.floor((y.ravel() - grid.origin_y_m) / res).astype(int).tolist(),
                         np.floor((x.ravel() - grid.origin_x_m) / res).astype(int).tolist(),
                         strict=True))
    rows, cols = (np.array(sorted(cells), dtype=np.int64).reshape(-1, 2).T if cells
                  else (np.empty(0, np.int64), np.empty(0, np.int64)))
    return Openings(grid.origin_x_m + (cols + 0.5).astype(np.float64) * res,
                    grid.origin_y_m + (rows + 0.5).astype(np.float64) * res)


BIN_M = 1.0
"""Side of the square bins the opening cells are filed in, so that an echo is tested against the
cells near its arc only (every cell against every echo grew with the log's length squared)."""
MAX_BINS_A_SIDE = 1024


def crosses_opening(sensor_x_m: FloatArray, sensor_y_m: FloatArray, sensor_yaw_rad: FloatArray,
                    range_m: FloatArray, beam_width_rad: FloatArray, echo: npt.NDArray[np.bool_],
                    openings: Openings, max_error_m: float) -> npt.NDArray[np.bool_]:
    """Which echoes' occupancy bands (|δ - R| <= ε inside the lobe) hold an opening cell's centre.

    The cells are filed in bins of :data:`BIN_M` (larger where the openings spread over more
    than :data:`MAX_BINS_A_SIDE` of them); an echo is tested against the cells of the bins its
    band's bounding box meets, so the cost grows with the echoes, not with echoes × cells.
    """
    out = np.zeros(range_m.shape, dtype=bool)
    if len(openings):
        x0, y0 = float(openings.x_m.min()), float(openings.y_m.min())
        extent = max(float(openings.x_m.max()) - x0, float(openings.y_m.max()) - y0)
        side = max(BIN_M, extent / (MAX_BINS_A_SIDE - 1))
        bx = np.floor((openings.x_m - x0) / side).astype(np.int64)
        by = np.floor((openings.y_m - y0) / side).astype(np.int64)
        nbx, nby = int(bx.max()) + 1, int(by.max()) + 1
        ids = by * nbx + bx
        order = np.argsort(ids, kind="stable")
        starts = np.searchsorted(ids[order], np.arange(nbx * nby + 1))
        _crossing(sensor_x_m, sensor_y_m, sensor_yaw_rad, np.where(echo, range_m, np.nan),
                  0.5 * beam_width_rad, openings.x_m[order], openings.y_m[order], x0, y0, side,
                  nbx, nby, starts, max_error_m, out)
    return out


@numba.njit(cache=True, nogil=True)
def _crossing(sensor_x, sensor_y, yaw, range_m, half_width, cell_x, cell_y, x0, y0, side, nbx,  # type: ignore[no-untyped-def]
              nby, starts, max_error, out):
    """out[k]: some cell centre lies within ε of R_k and inside k's lobe (NaN R_k: none); the
    cells sorted by bin, those of bin b at starts[b]..starts[b + 1]."""
    margin = 1e-6  # the box is grown by far more than its rounding
    for k in range(range_m.size):
        r = range_m[k]
        if math.isnan(r):
            continue
        ux, uy = math.cos(yaw[k]), math.sin(yaw[k])
        # the band's bounding box: its four corners and the outer arc's poles inside the lobe
        outer, inner = r + max_error, max(r - max_error, 0.0)
        lo_x = hi_x = sensor_x[k] + inner * ux
        lo_y = hi_y = sensor_y[k] + inner * uy
        for edge in (-half_width[k], half_width[k]):
            ex, ey = math.cos(yaw[k] + edge), math.sin(yaw[k] + edge)
            for radius in (inner, outer):
                lo_x, hi_x = min(lo_x, sensor_x[k] + radius * ex), max(hi_x, sensor_x[k] + radius * ex)
                lo_y, hi_y = min(lo_y, sensor_y[k] + radius * ey), max(hi_y, sensor_y[k] + radius * ey)
        cos_half = math.cos(half_width[k])
        if ux >= cos_half - 1e-12:
            hi_x = sensor_x[k] + outer
        if -ux >= cos_half - 1e-12:
            lo_x = sensor_x[k] - outer
        if uy >= cos_half - 1e-12:
            hi_y = sensor_y[k] + outer
        if -uy >= cos_half - 1e-12:
            lo_y = sensor_y[k] - outer
        i0 = max(int(math.floor((lo_x - margin - x0) / side)), 0)
        i1 = min(int(math.floor((hi_x + margin - x0) / side)), nbx - 1)
        j0 = max(int(math.floor((lo_y - margin - y0) / side)), 0)
        j1 = min(int(math.floor((hi_y + margin - y0) / side)), nby - 1)
        for j in range(j0, j1 + 1):
            for i in range(i0, i1 + 1):
                b = j * nbx + i
                for c in range(starts[b], starts[b + 1]):
                    dx, dy = cell_x[c] - sensor_x[k], cell_y[c] - sensor_y[k]
                    delta = math.sqrt(dx * dx + dy * dy)
                    if abs(delta - r) <= max_error and ux * dx + uy * dy > delta * cos_half:
                        out[k] = True
                        break
                if out[k]:
                    break
            if out[k]:
                break

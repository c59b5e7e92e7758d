"""Grid geometry (§2.1): M×N square cells of side Δ, world <-> cell.

Cell (j, i) (row j, column i) covers x in [x0 + iΔ, x0 + (i+1)Δ) and
y in [y0 + jΔ, y0 + (j+1)Δ); row 0 is the bottom (lowest y), as in ROS
``nav_msgs/OccupancyGrid`` whose origin is the pose of cell (0, 0)'s corner.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sonarmap.config import Extent, GridConfig
from sonarmap.errors import InputError


@dataclass(frozen=True)
class GridGeometry:
    """Where the grid lies in the world frame."""

    origin_x_m: float
    origin_y_m: float
    resolution_m: float
    width: int
    height: int

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, columns), the shape of every grid layer."""
        return self.height, self.width

    def cell_centre(self, j: int, i: int) -> tuple[float, float]:
        """World x, y of the centre of cell (j, i)."""
        return (self.origin_x_m + (i + 0.5) * self.resolution_m,
                self.origin_y_m + (j + 0.5) * self.resolution_m)

    def cell_of(self, x_m: float, y_m: float) -> tuple[int, int]:
        """(j, i) of the cell containing world point (x, y); may lie outside the grid."""
        return (math.floor((y_m - self.origin_y_m) / self.resolution_m),
                math.floor((x_m - self.origin_x_m) / self.resolution_m))


def grid_for(
    config: GridConfig, bounds_m: tuple[float, float, float, float]
) -> GridGeometry:
    """The grid a run uses: fixed by the config, or fitted to ``bounds_m``.

    ``bounds_m`` is (x_min, x_max, y_min, y_max) of everything the beams can touch.
    A fitted grid gets ``margin_m`` on each side and its corner on a multiple of
    the resolution, so maps of the same place from different runs align cell for cell.
    """
    res = config.resolution_m
    if config.extent is Extent.FIXED:
        x0, y0 = config.origin_m
        _check_addressable((x0, y0, x0 + config.size_m[0], y0 + config.size_m[1]), res, "grid")
        # a size within a nanometre of a whole number of cells is that number
        width = max(1, math.ceil(config.size_m[0] / res - 1e-9 / res))
        height = max(1, math.ceil(config.size_m[1] / res - 1e-9 / res))
    else:
        m = config.margin_m
        x_min, x_max, y_min, y_max = bounds_m
        _check_addressable((x_min - m, y_min - m, x_max + m, y_max + m), res, "the logs' beams")
        # rounded so that the corner prints as the multiple of Δ that it is
        x0 = round(math.floor((x_min - m) / res) * res, 9)
        y0 = round(math.floor((y_min - m) / res) * res, 9)
        width = max(1, math.ceil((x_max + m - x0) / res))
        height = max(1, math.ceil((y_max + m - y0) / res))
    if width * height > config.max_cells:
        raise InputError(
            f"the grid would have {width} x {height} = {width * height:,} cells, above "
            f"grid.max_cells = {config.max_cells:,}; check the poses in the logs, use a coarser "
            f"grid.resolution_m, a fixed grid.extent, or raise grid.max_cells",
        )
    return GridGeometry(x0, y0, res, width, height)


MAX_CELL_INDEX = 2**40
"""Coordinates beyond this many cells from 0 lose the resolution in float64 (2^52 ulps)."""


def _check_addressable(corners_m: tuple[float, ...], resolution_m: float, what: str) -> None:
    if not all(math.isfinite(c) and abs(c) / resolution_m < MAX_CELL_INDEX for c in corners_m):
        worst = max(corners_m, key=lambda c: abs(c) if math.isfinite(c) else math.inf)
        raise InputError(
            f"{what} reach {worst:g} m, beyond what a grid of {resolution_m:g} m cells can "
            f"address (2^40 cells from the origin); check the poses' units and the config")

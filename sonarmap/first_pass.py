"""What a first fusion found, for the second (``safety_circle.known_surfaces``, ``doorway.clear_opening``).

:func:`sonarmap.fuse.fuse_sources` fuses the logs once, then again with each
chunk's readings adjusted by what the first fusion found: corroborated echoes'
safety radii raised to the surfaces it labels occupied
(:mod:`sonarmap.heuristics.known_surfaces`), and the echoes whose arcs cross the
openings of the doorways it recognised stripped of their occupancy
(:mod:`sonarmap.heuristics.openings`).  Both are beyond the paper: §4's circle
and §5's exemption see one scan; the second fusion sees the map of them all.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from sonarmap.grid import GridGeometry
from sonarmap.heuristics.known_surfaces import known_surface_radii
from sonarmap.heuristics.openings import Openings, crosses_opening

FloatArray = npt.NDArray[np.float64]
Poses = tuple[FloatArray, FloatArray, FloatArray]  # world x, y, yaw of each reading's transducer


@dataclass(frozen=True)
class FirstPass:
    """A first fusion's findings."""

    grid: GridGeometry
    occupied_rows: Callable[[int, int], npt.NDArray[np.bool_]]
    """``occupied_rows(lo, hi)``: the cells of rows lo <= j < hi labelled occupied."""
    openings: Openings | None
    """The openings of the doorways it recognised, for ``doorway.clear_opening``."""

    def raised_radii(self, poses: Poses, range_m: FloatArray, beam_width_rad: float | FloatArray,
                     safe_radius_m: FloatArray, echo: npt.NDArray[np.bool_], max_error_m: float
                     ) -> FloatArray:
        """The safety radii, those of the ``echo`` readings raised to the surfaces found (read
        from the band of rows the echoes' circles reach)."""
        if not echo.any():
            return safe_radius_m
        grid = self.grid
        reach = np.where(echo, range_m, 0.0)
        # the rows known_surface_reach scans: the arc's outer edge R + ε/2, and the cells
        # whose centres lie within half a diagonal (< Δ) of it
        pad = 0.5 * max_error_m + grid.resolution_m
        y0 = float(np.min((poses[1] - reach - pad)[echo]))
        y1 = float(np.max((poses[1] + reach + pad)[echo]))
        lo = int(np.clip(np.floor((y0 - grid.origin_y_m) / grid.resolution_m), 0, grid.height))
        hi = int(np.clip(np.floor((y1 - grid.origin_y_m) / grid.resolution_m) + 1, lo, grid.height))
        return known_surface_radii(*poses, reach, _per_reading(beam_width_rad, range_m.shape),
                                   safe_radius_m, echo, self.occupied_rows(lo, hi), lo,
                                   grid.origin_x_m, grid.origin_y_m, grid.resolution_m, max_error_m)

    def crossing_openings(self, poses: Poses, range_m: FloatArray,
                          beam_width_rad: float | FloatArray, echo: npt.NDArray[np.bool_],
                          max_error_m: float) -> npt.NDArray[np.bool_]:
        """Which ``echo`` readings' arcs cross an opening found (none without openings)."""
        if self.openings is None:
            return np.zeros(range_m.shape, dtype=bool)
        return crosses_opening(*poses, range_m, _per_reading(beam_width_rad, range_m.shape), echo,
                               self.openings, max_error_m)


def _per_reading(value: float | FloatArray, shape: tuple[int, ...]) -> FloatArray:
    return np.ascontiguousarray(np.broadcast_to(np.asarray(value, dtype=np.float64), shape))

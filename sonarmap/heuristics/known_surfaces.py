"""Corroborated echoes: surfaces a first pass found bound emptiness instead of M (beyond the paper).

The safety circle (§4) and the surface bound (:mod:`sonarmap.heuristics.surfaces`)
end a reading's emptiness at M because the scan alone cannot tell a straight
echo from a multiple reflection: a smooth surface met beyond its critical
angle somewhere in the lobe, nearer than R, mirrors the sound on and returns
it late, and emptiness past that surface lies behind a wall.  M is the worst
case over the surfaces the scan allows.  Once the whole log has been fused
(with that bound, so that the first pass's emptiness never reaches behind a
wall), the map itself says where surfaces are, and a second pass can use it:

* **Corroborated.**  Reading k's echo arc (distance R ± ε/2 across its lobe)
  meets a cell the first pass labels occupied: a surface found there, from
  other positions and angles too, explains the echo as a straight one.  A
  multiple reflection's arc lies where its virtual image is, behind the mirror,
  where the direct readings find no surface.
* **Bounded by the known surfaces.**  Its emptiness then ends ε short of the
  nearest cell labelled occupied anywhere in its lobe, cells of its own echo
  band aside (centre nearer than R - ε - Δ/√2, Δ the cell side), and never
  beyond R: M' = max(M, min(R, F)), F the distance along the lobe to that cell.
  Sound mirrored by a surface the map knows, in any part of the lobe, is so
  stopped at that surface, exactly where the circle's worst case would stop it
  at the latest.

Why it is sound: a reading's emptiness is wrong only past a surface in its
lobe, nearer than R, that the sound did not go straight through.  Where the
first pass found such a surface, F stops there.  Where it found none, the
reading's echo must still coincide with a surface found elsewhere.  It fails
where both happen: a smooth surface that no reading ever found (beyond the
critical angle from every position, so also missing from the map) mirrors the
beam and the mirrored path's length happens to land the arc on a surface found
behind it (another room's wall, or a ghost: occupancy that mirrored readings
themselves leave at their virtual images; confinement removes the emptiness,
not the occupancy, of the first pass).  Cells the first pass labels occupied
in free space (the arc of a 30° lobe smears an echo across it) only make F
shorter: the safe direction, and what limits the gain.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import numpy.typing as npt
from numba.extending import register_jitable

FloatArray = npt.NDArray[np.float64]
BoolGrid = npt.NDArray[np.bool_]

STEP_CELLS = 0.5
"""Rays across the lobe and samples along them are half a cell apart at the arc: every cell
a lobe covers is sampled."""


@register_jitable
def _occupied_at(occupied: BoolGrid, x: float, y: float, origin_x: float, origin_y: float,
                 resolution: float) -> bool:
    i = int(math.floor((x - origin_x) / resolution))
    j = int(math.floor((y - origin_y) / resolution))
    return 0 <= j < occupied.shape[0] and 0 <= i < occupied.shape[1] and bool(occupied[j, i])


@register_jitable
def known_surface_reach(sx: float, sy: float, yaw: float, range_m: float, half_width: float,
                        max_error: float, occupied: BoolGrid, origin_x: float, origin_y: float,
                        resolution: float) -> float:
    """F of one reading if its echo is corroborated, else 0 (see the module docstring).

    ``occupied``: cells labelled occupied by the first pass, row 0 at ``origin_y``.
    """
    step = STEP_CELLS * resolution
    rays = max(3, int(math.ceil(2.0 * half_width * range_m / step)) + 1)
    own_band = range_m - max_error - resolution / math.sqrt(2.0)
    corroborated = False
    reach = range_m
    for n in range(rays):
        bearing = yaw - half_width + 2.0 * half_width * n / (rays - 1)
        ux, uy = math.cos(bearing), math.sin(bearing)
        for offset in (-0.5 * max_error, 0.0, 0.5 * max_error):
            corroborated |= _occupied_at(occupied, sx + (range_m + offset) * ux,
                                         sy + (range_m + offset) * uy, origin_x, origin_y,
                                         resolution)
        d = step
        while d < reach:
            x, y = sx + d * ux, sy + d * uy
            if _occupied_at(occupied, x, y, origin_x, origin_y, resolution):
                cx = origin_x + (math.floor((x - origin_x) / resolution) + 0.5) * resolution
                cy = origin_y + (math.floor((y - origin_y) / resolution) + 0.5) * resolution
                if math.hypot(cx - sx, cy - sy) < own_band:
                    reach = d
                    break
            d += step
    return reach if corroborated else 0.0


@numba.njit(cache=True, nogil=True)
def _known_radii(sensor_x, sensor_y, yaw, range_m, half_width, safe, occupied, origin_x,  # type: ignore[no-untyped-def]
                 origin_y, resolution, max_error):
    """max(M, F) for every reading whose M is below R; the others' M as it is."""
    out = safe.copy()
    for k in range(range_m.size):
        if safe[k] < range_m[k]:
            out[k] = max(safe[k], known_surface_reach(
                sensor_x[k], sensor_y[k], yaw[k], range_m[k], half_width[k], max_error, occupied,
                origin_x, origin_y, resolution))
    return out


def known_surface_radii(sensor_x_m: FloatArray, sensor_y_m: FloatArray, sensor_yaw_rad: FloatArray,
                        range_m: FloatArray, beam_width_rad: FloatArray, safe_radius_m: FloatArray,
                        echo: npt.NDArray[np.bool_], occupied: BoolGrid, origin_x_m: float,
                        origin_y_m: float, resolution_m: float, max_error_m: float) -> FloatArray:
    """Each reading's safety radius M raised to max(M, F) where its echo is corroborated.

    One entry per reading (world frame); ``echo`` marks the readings with an echo (the
    others keep M: a reading without an echo has no arc to corroborate); ``occupied`` is
    the first pass's occupied cells, its row 0 and column 0 the cell at
    (``origin_x_m``, ``origin_y_m``).
    """
    safe = np.where(echo, safe_radius_m, np.inf)
    raised: FloatArray = _known_radii(
        sensor_x_m, sensor_y_m, sensor_yaw_rad, range_m, 0.5 * beam_width_rad, safe,
        np.ascontiguousarray(occupied), origin_x_m, origin_y_m, resolution_m, max_error_m)
    return np.where(echo, raised, safe_radius_m)

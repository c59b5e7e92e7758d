"""A plain numba loop over each cone's bounding box: the "first numba version" peer.

What one writes first with numba: per reading, every cell of the sector's
bounding box (:func:`numpy_baseline.sector_box`), a float64 ``atan2`` and ``sqrt``
per cell to test it against the sector (δ <= r_max, |θ| <= ω/2), then the
exponential beam model (§3.2) and the Bayes log-odds update (§2.2) with ``exp``
and ``log`` per cell.  No scan-line spans, no float32, no vectorised math: the
gap between this and :mod:`sonarmap.sweep` is what those buy.  It makes the
update of ``numpy_sweep(EXPONENTIAL, BAYES)`` without heuristics or decay
(``tests/test_bench_peers.py`` checks that), so their readings/s compare like for like.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


@numba.njit(cache=True)
def _sector_box(sx: float, sy: float, yaw: float, r_max: float, half: float
                ) -> tuple[float, float, float, float]:
    """(x_lo, x_hi, y_lo, y_hi): the apex, the edges' ends and the arc's poles within it."""
    x_lo = x_hi = sx
    y_lo = y_hi = sy
    for k in range(6):
        if k < 2:
            a = yaw - half if k == 0 else yaw + half
        else:
            a = (k - 2) * math.pi / 2
            if math.cos(a - yaw) < math.cos(half):
                continue
        x, y = sx + r_max * math.cos(a), sy + r_max * math.sin(a)
        x_lo, x_hi = min(x_lo, x), max(x_hi, x)
        y_lo, y_hi = min(y_lo, y), max(y_hi, y)
    return x_lo, x_hi, y_lo, y_hi


@numba.njit(cache=True)
def bbox_sweep(state: npt.NDArray[np.float32], origin_x_m: float, origin_y_m: float,
               resolution_m: float, sensor_x_m: FloatArray, sensor_y_m: FloatArray,
               sensor_yaw_rad: FloatArray, range_m: FloatArray, empty_weight: FloatArray,
               occ_weight: FloatArray, beam_width_rad: float, max_error_m: float,
               max_confidence: float) -> int:
    """Integrate every reading into the log-odds layer ``state[0]``; the cells updated."""
    height, width = state.shape[1], state.shape[2]
    half = 0.5 * beam_width_rad
    cells = 0
    for k in range(range_m.size):
        sx, sy, yaw, r = sensor_x_m[k], sensor_y_m[k], sensor_yaw_rad[k], range_m[k]
        r_max = r + max_error_m if occ_weight[k] > 0.0 else r - max_error_m
        x_lo, x_hi, y_lo, y_hi = _sector_box(sx, sy, yaw, r_max, half)
        i_lo = max(math.floor((x_lo - origin_x_m) / resolution_m), 0)
        i_hi = min(math.floor((x_hi - origin_x_m) / resolution_m), width - 1)
        j_lo = max(math.floor((y_lo - origin_y_m) / resolution_m), 0)
        j_hi = min(math.floor((y_hi - origin_y_m) / resolution_m), height - 1)
        ux, uy = math.cos(yaw), math.sin(yaw)
        reach = r - max_error_m
        floor = math.exp(-reach) if reach > 0.0 else 0.0
        for j in range(j_lo, j_hi + 1):
            dy = origin_y_m + (j + 0.5) * resolution_m - sy
            for i in range(i_lo, i_hi + 1):
                dx = origin_x_m + (i + 0.5) * resolution_m - sx
                delta = math.sqrt(dx * dx + dy * dy)
                theta = math.atan2(ux * dy - uy * dx, ux * dx + uy * dy)
                if delta > r_max or abs(theta) > half:
                    continue
                t = 2.0 * theta / beam_width_rad
                an = max(0.0, 1.0 - t * t)
                emptiness = 0.0
                if reach > 0.0 and delta <= reach:
                    emptiness = (math.exp(-delta) - floor) / (1.0 - floor)
                u = (delta - r) / max_error_m
                occupancy = max(0.0, 1.0 - u * u) / (r + 1.0)
                p = 0.5 + (max_confidence - 0.5) * (occ_weight[k] * an * occupancy
                                                    - empty_weight[k] * an * emptiness)
                state[0, j, i] = np.float32(np.float64(state[0, j, i]) + math.log(p / (1.0 - p)))
                cells += 1
    return cells

"""The safety circle (§4): the minimum range M over the half-scan bounds emptiness.

"The minimal measured distance defines a safe area where any obstacle cannot
exist" (§4): a reading of R from transducer j means no obstacle nearer than R
inside j's lobe, so the nearest possible obstacle lies on j's echo arc (the
points at distance R from j within ±ω/2 of its axis).  For reading k, M is the
distance from k's transducer to the nearest point of the echo arcs of the
readings in its half-scan, i.e. those whose directions lie within (-90°, 90°)
of k's direction (§4, last paragraph); k's own reading gives M <= R.  With
M, the emptiness becomes E_r(δ) = e^{-δ/M} on [0, R - ε] (see
:func:`sonarmap.beams.safety_emptiness`); occupancy is unchanged.

"The current scan" for a moving robot with interlaced firing: for each
transducer, its last reading before k and its first reading after k, each at
most ``window_s`` from k in time (k itself included), each in the world frame
where it was taken.  Taking both sides keeps the whole firing round (and its
interlaced partner) in k's scan, whatever order the round logged its
transducers in; more readings can only make M smaller, the safe direction.
Measuring M to those readings' arcs from k's own position transforms them to
the current sonar position exactly, whatever the robot did in between, and
works when every reading has its own pose.  A reading closer than the sensor
can measure (REP 117 -inf) counts as the minimum range; a reading without an
echo (+inf) bounds nothing, and where nothing does (a no-echo reading whose
half-scan saw nothing either) M is the maximum range: the sensor proves no
larger circle.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
import numpy.typing as npt
from numba.extending import register_jitable

FloatArray = npt.NDArray[np.float64]


@register_jitable
def arc_distance(px: float, py: float, cx: float, cy: float, radius_m: float, ux: float,
                 uy: float, cos_half: float, sin_half: float) -> float:
    """Distance from point p to the arc of ``radius_m`` about c within the lobe around (ux, uy).

    (ux, uy) is the unit axis; the arc spans the axis ± the half width, whose cosine
    and sine are given.
    """
    vx, vy = px - cx, py - cy
    d = math.sqrt(vx * vx + vy * vy)
    if d < 1e-12:
        return radius_m
    # p's bearing is inside the lobe iff its cosine to the axis is at least cos(ω/2)
    if ux * vx + uy * vy >= d * cos_half:
        return abs(d - radius_m)
    best = math.inf
    for side in (-1.0, 1.0):  # the arc's two ends, axis rotated by ∓ω/2
        ex = cx + radius_m * (ux * cos_half - side * uy * sin_half) - px
        ey = cy + radius_m * (uy * cos_half + side * ux * sin_half) - py
        best = min(best, math.sqrt(ex * ex + ey * ey))
    return best


@numba.njit(cache=True, nogil=True)
def _half_scan_minimum(time_s, transducer, sensor_x_m, sensor_y_m, sensor_yaw_rad,  # type: ignore[no-untyped-def]
                       bound_m, half_width_rad, window_s):
    """M of every reading: two sweeps, over each transducer's reading before and after it.

    ``half_width_rad`` is each reading's ω/2.
    """
    count = transducer.max() + 1
    ux, uy = np.cos(sensor_yaw_rad), np.sin(sensor_yaw_rad)
    cos_half, sin_half = np.cos(half_width_rad), np.sin(half_width_rad)
    radius = np.full(time_s.size, math.inf)
    n = time_s.size
    for backward in (False, True):
        latest = np.full(count, -1, dtype=np.int64)  # per transducer, the last one swept
        for step in range(n):
            k = n - 1 - step if backward else step
            latest[transducer[k]] = k
            radius[k] = min(radius[k], _nearest_arc(k, latest, time_s, sensor_x_m, sensor_y_m,
                                                    ux, uy, bound_m, cos_half, sin_half, window_s))
    return radius


@register_jitable
def _nearest_arc(k: int, latest: Any, time_s: Any, sensor_x_m: Any, sensor_y_m: Any, ux: Any,
                 uy: Any, bound_m: Any, cos_half: Any, sin_half: Any, window_s: float) -> float:
    """Distance from reading k's transducer to the nearest echo arc of its half-scan in ``latest``."""
    nearest = math.inf
    for j in latest:
        if j < 0 or abs(time_s[k] - time_s[j]) > window_s or not math.isfinite(bound_m[j]):
            continue
        if ux[j] * ux[k] + uy[j] * uy[k] <= 1e-9:  # outside (-90°, 90°); 1e-9: at ±90° exactly
            continue
        nearest = min(nearest, arc_distance(sensor_x_m[k], sensor_y_m[k], sensor_x_m[j],
                                            sensor_y_m[j], bound_m[j], ux[j], uy[j],
                                            cos_half[j], sin_half[j]))
    return nearest


def safe_radii(time_s: FloatArray, transducer: npt.NDArray[np.int64], sensor_x_m: FloatArray,
               sensor_y_m: FloatArray, sensor_yaw_rad: FloatArray, range_m: FloatArray,
               min_range_m: float | FloatArray, max_range_m: float | FloatArray,
               beam_width_rad: float | FloatArray, window_s: float) -> FloatArray:
    """M for every reading of one log, in log order (world-frame transducer poses).

    ``range_m`` are the raw ranges (REP 117 values included); the limits and the
    beam width ω are one for all readings or one per reading.
    """
    if time_s.size == 0:
        return np.empty(0)
    bound = np.where(range_m >= max_range_m, np.inf, range_m)
    bound = np.where((bound < min_range_m) | (bound == -np.inf), min_range_m, bound)
    dense = np.unique(transducer, return_inverse=True)[1].astype(np.int64)
    half = np.broadcast_to(0.5 * np.asarray(beam_width_rad, dtype=np.float64), time_s.shape)
    radius: FloatArray = _half_scan_minimum(time_s, dense, sensor_x_m, sensor_y_m, sensor_yaw_rad,
                                            bound, np.ascontiguousarray(half), window_s)
    return np.minimum(radius, max_range_m)

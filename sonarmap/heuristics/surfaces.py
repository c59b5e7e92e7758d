"""Where a reading may have been mirrored: the smooth planes its scan allows (beyond the paper).

The safety circle (§4) ends reading k's emptiness at M, the nearest echo arc of
its half-scan, in whatever direction that arc lies.  That is the bound for the
reading that *is* a multiple reflection, and far tighter than needed for the
others: a robot 2 m from a side wall confines every forward reading to about
2 m, though its beam need never meet that wall.  This module bounds each
reading only by the smooth planes its scan allows across its beam, and only
where the beam would be mirrored by them.

The physics.  A smooth (specular) plane returns an echo to a transducer only
along its normal: the echo comes from the plane's point nearest the
transducer, and only when that normal lies inside the lobe (Leonard &
Durrant-Whyte, *Directed Sonar Sensing*, 1992; Kuc & Siegel 1987).  Sound meeting
the plane more obliquely than the critical angle γ is mirrored on; a rough
(diffuse) surface scatters and does not mirror (§4, Fig. 4).  So a too-long
reading needs a smooth plane that every ray of its lobe meets beyond γ.

The planes.  An echo R_j may come from a smooth plane touching j's arc: normal
ψ inside j's lobe, the plane R_j away along ψ.  ψ cannot lie inside the lobe
of a ring neighbour that read further than R_j + ε: the plane's nearest point
(the echo point) would be in that lobe too, seen square, and would have given
the neighbour an echo at R_j (a neighbour without an echo proves nothing: a
dropout).  Those are all the smooth planes the scan allows for that echo; which
one it is the readings cannot tell, so the worst one bounds.

The bound.  For reading k and each echo j of its half-scan (the readings of the
safety circle's current scan, :mod:`sonarmap.heuristics.safety_circle`, each
placed where it was taken), of the allowed planes that k's lobe meets with every
ray beyond γ (normal more than ω/2 + γ from k's axis), the nearest meeting:
(h - ε) / cos φ + ε, h the plane's distance from k's transducer and φ the
incidence of k's ray nearest the normal (the plane brought ε nearer along its
normal, as it is known to within ε; the kernel's emptiness ends ε short of M).
W_k is the least over j, and the safety radius M = min(R_k, W_k): the
emptiness e^{-δ/M} of §4 on [0, M - ε] with ``safety_circle.confine``.
Where j's allowed planes are its whole lobe, the worst is met just beyond γ,
about R_j / cos γ away: the circle again, 1/cos γ wider;
where j's neighbours read further, its planes face j's own axis and the
bound recedes (R_j / cos(Δ - ω/2 - 3°) for a reading Δ away on the paper's ring).
``critical_angle_deg`` is the γ assumed: a smaller γ only confines more, so it
should be no larger than the smallest critical angle of the surfaces expected.
"""

from __future__ import annotations

import math
from typing import Any

import numba
import numpy as np
import numpy.typing as npt
from numba.extending import register_jitable

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]



@register_jitable
def _wrap(angle: float) -> float:
    """The angle in [-π, π)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@register_jitable
def echo_normals(j: int, before: int, after: int, yaw: Any, bound_m: Any, half: Any,
                 max_error: float) -> tuple[float, float]:
    """[lo, hi]: the normals a smooth plane giving reading j's echo can have (lo > hi: none).

    Inside j's lobe, but not inside the lobe of a neighbour (``before``, ``after``: the
    readings of the transducers either side, -1 if none) that reads further than R_j + ε:
    the plane's nearest point, j's echo, would lie in that lobe too and meet it square, and
    return the neighbour an echo at R_j.  A neighbour without an echo excludes nothing: its
    echo may have been lost (a dropout).
    """
    lo, hi = yaw[j] - half[j], yaw[j] + half[j]
    for m, side in ((before, -1.0), (after, 1.0)):
        if m < 0 or not math.isfinite(bound_m[m]) or bound_m[m] <= bound_m[j] + max_error:
            continue
        edge = yaw[j] + _wrap(yaw[m] - yaw[j]) - side * half[m]  # m's lobe edge nearer j's axis
        if side < 0.0:
            lo = max(lo, edge)
        else:
            hi = min(hi, edge)
    return lo, hi


@register_jitable
def family_bound(j: int, lo: float, hi: float, k: int, sensor_x: Any, sensor_y: Any, yaw: Any,
                 bound_m: Any, half: Any, critical: float, max_error: float) -> float:
    """The nearest that reading k's lobe meets, every ray beyond ``critical``, a smooth plane
    giving j's echo with its normal in [lo, hi] (inside j's lobe; world angles, lo <= hi).

    Such a plane lies R_j from j's transducer along its normal ψ; k meets it wholly beyond
    the critical angle when ψ is more than ω/2 + γ from k's axis, first by the ray nearest ψ.
    The bound falls as ψ turns towards k's axis, so it is taken at the normals of [lo, hi]
    nearest the axis that k meets so: an end of the interval, or ω/2 + γ off the axis.
    The plane is known to within ε of range, along its normal: the bound is where k's ray
    meets it brought ε nearer, plus ε (the kernel's emptiness ends ε short of M), so that
    emptiness stops ε short of the plane however obliquely the ray meets it.
    """
    reach = half[k] + critical
    first, last = _wrap(lo - yaw[k]), _wrap(lo - yaw[k]) + (hi - lo)  # off k's axis, signed
    best = math.inf
    for off in (first, last, reach + 1e-9, -reach - 1e-9):
        if off < first or off > last or abs(off) <= reach or abs(off) - half[k] >= 0.5 * math.pi:
            continue
        normal = yaw[k] + off
        nx, ny = math.cos(normal), math.sin(normal)
        h = bound_m[j] + (sensor_x[j] - sensor_x[k]) * nx + (sensor_y[j] - sensor_y[k]) * ny
        if h > 0.0:
            best = min(best, max(h - max_error, 0.0) / math.cos(abs(off) - half[k]) + max_error)
    return best


@numba.njit(cache=True, nogil=True)
def _safe_radii(time_s, ring_position, count, sensor_x, sensor_y, yaw, bound_m, half, limit,  # type: ignore[no-untyped-def]
                window_s, critical, max_error):
    """M of every reading: two sweeps over each transducer's reading before and after it.

    An echo j bounds k by at least R_j less the distance between their transducers, so j
    is passed over when that is no nearer than the bound so far (at first k's ``limit``).
    """
    n = time_s.size
    out = limit.copy()
    cos_yaw, sin_yaw = np.empty(n), np.empty(n)  # once a reading, not once a pair
    for k in range(n):
        cos_yaw[k], sin_yaw[k] = math.cos(yaw[k]), math.sin(yaw[k])
    for backward in (False, True):
        latest = np.full(count, -1, dtype=np.int64)
        for step in range(n):
            k = n - 1 - step if backward else step
            latest[ring_position[k]] = k
            ux, uy = cos_yaw[k], sin_yaw[k]
            for p in range(count):  # the half-scan's echoes within the window, k itself aside
                j = latest[p]
                if j < 0 or j == k or not math.isfinite(bound_m[j]) \
                        or abs(time_s[k] - time_s[j]) > window_s \
                        or ux * cos_yaw[j] + uy * sin_yaw[j] <= 1e-9:
                    continue
                apart = math.hypot(sensor_x[j] - sensor_x[k], sensor_y[j] - sensor_y[k])
                if bound_m[j] - apart >= out[k]:
                    continue
                before, after = -1, -1
                if count >= 3:  # ring neighbours of the current scan, if they are neighbours
                    before, after = latest[(p - 1) % count], latest[(p + 1) % count]
                    if before >= 0 and (abs(time_s[k] - time_s[before]) > window_s
                                        or not 0.0 < _wrap(yaw[j] - yaw[before]) < 0.5 * math.pi):
                        before = -1
                    if after >= 0 and (abs(time_s[k] - time_s[after]) > window_s
                                       or not 0.0 < _wrap(yaw[after] - yaw[j]) < 0.5 * math.pi):
                        after = -1
                lo, hi = echo_normals(j, before, after, yaw, bound_m, half, max_error)
                if lo <= hi:
                    out[k] = min(out[k], family_bound(j, lo, hi, k, sensor_x, sensor_y, yaw,
                                                      bound_m, half, critical, max_error))
    return out


def surface_safe_radii(time_s: FloatArray, ring_position: IntArray, count: int,
                       sensor_x_m: FloatArray, sensor_y_m: FloatArray, sensor_yaw_rad: FloatArray,
                       range_m: FloatArray, min_range_m: float | FloatArray,
                       max_range_m: float | FloatArray, beam_width_rad: float | FloatArray,
                       window_s: float, critical_angle_rad: float, max_error_m: float
                       ) -> FloatArray:
    """M = min(R, W, max range) for every reading of one log, in log order (world-frame
    transducer poses; see the module docstring).

    ``ring_position`` is each reading's place in the ring's angular order; ``range_m`` the
    raw ranges (REP 117 values: -inf counts as the minimum range, +inf and NaN bound
    nothing); the limits and ω one for all readings or one per reading.
    """
    if time_s.size == 0:
        return np.empty(0)
    bound = np.where(range_m >= max_range_m, np.inf, range_m)
    bound = np.where((bound < min_range_m) | (bound == -np.inf), min_range_m, bound)
    half = np.ascontiguousarray(np.broadcast_to(0.5 * np.asarray(beam_width_rad, dtype=np.float64),
                                                time_s.shape))
    limit = np.minimum(np.where(np.isnan(bound), np.inf, bound),
                       np.broadcast_to(np.asarray(max_range_m, dtype=np.float64), time_s.shape))
    result: FloatArray = _safe_radii(time_s, ring_position, count, sensor_x_m, sensor_y_m,
                                     sensor_yaw_rad, bound, half, limit, window_s,
                                     critical_angle_rad, max_error_m)
    return result

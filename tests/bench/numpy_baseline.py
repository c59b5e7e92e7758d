"""A vectorised-numpy cone update: the speed baseline for the compiled walker.

``numpy_sweep(model, method)`` returns a function with the argument list of the
kernel of :func:`sonarmap.sweep.build_sweep` that makes exactly the same update
the way one would write it without numba: a Python loop over readings, and for
each reading numpy arrays over the cells of the sector's bounding box.  A cell
takes part when its centre lies in the sector (δ <= r_max and |θ| <= ω/2); each
takes part once per reading, so a fancy-index assignment per reading is exact.
The per-reading order is the kernel's: decay (§2.1, §2.2), then the evidence of
the beam model (§3.1, §3.2) integrated by addition (§2.1) or Bayes (§2.2).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import numpy.typing as npt

from sonarmap.config import BeamModelName, IntegratorName

FloatArray = npt.NDArray[np.float64]
State = npt.NDArray[np.float32]
Radial = Callable[[FloatArray, float, float], FloatArray]
Update = Callable[[State, npt.NDArray[np.intp], npt.NDArray[np.intp], FloatArray, FloatArray,
                   FloatArray | None, float], None]
Sweep = Callable[..., int]


def angular(theta_rad: FloatArray, beam_width_rad: float) -> FloatArray:
    """An(θ) = 1 - (2θ/ω)² for |θ| <= ω/2, else 0 (§3.1)."""
    t = 2.0 * theta_rad / beam_width_rad
    return np.maximum(0.0, 1.0 - t * t)


def quadratic_emptiness(delta_m: FloatArray, range_m: float, max_error_m: float) -> FloatArray:
    """E_r(δ) = 1 - (δ/(R-ε))² for δ in [0, R-ε], else 0 (§3.1)."""
    reach = range_m - max_error_m
    if reach <= 0.0:
        return np.zeros_like(delta_m)
    t = delta_m / reach
    return np.where(delta_m > reach, 0.0, 1.0 - t * t)


def exponential_emptiness(delta_m: FloatArray, range_m: float, max_error_m: float) -> FloatArray:
    """E_r(δ) = (e^{-δ} - e^{ε-R}) / (1 - e^{ε-R}) for δ in [0, R-ε], else 0 (§3.2)."""
    reach = range_m - max_error_m
    if reach <= 0.0:
        return np.zeros_like(delta_m)
    floor = math.exp(-reach)
    return np.where(delta_m > reach, 0.0, (np.exp(-delta_m) - floor) / (1.0 - floor))


def simplified_emptiness(delta_m: FloatArray, range_m: float, max_error_m: float) -> FloatArray:
    """E_rs(δ) = e^{-δ} for δ in [0, R-ε], else 0 (§3.2)."""
    return np.where(delta_m > range_m - max_error_m, 0.0, np.exp(-delta_m))


def quadratic_occupancy(delta_m: FloatArray, range_m: float, max_error_m: float) -> FloatArray:
    """O_r(δ) = 1 - ((δ-R)/ε)² for δ in [R-ε, R+ε], else 0 (§3.1)."""
    t = (delta_m - range_m) / max_error_m
    return np.maximum(0.0, 1.0 - t * t)


def exponential_occupancy(delta_m: FloatArray, range_m: float, max_error_m: float) -> FloatArray:
    """O_r(δ) = 1/(R+1) · (1 - ((δ-R)/ε)²) for δ in [R-ε, R+ε], else 0 (§3.2)."""
    return quadratic_occupancy(delta_m, range_m, max_error_m) / (range_m + 1.0)


MODELS: dict[BeamModelName, tuple[Radial, Radial]] = {
    BeamModelName.QUADRATIC: (quadratic_emptiness, quadratic_occupancy),
    BeamModelName.EXPONENTIAL: (exponential_emptiness, exponential_occupancy),
    BeamModelName.EXPONENTIAL_SIMPLIFIED: (simplified_emptiness, exponential_occupancy),
}


def bayes_update(state: State, jj: npt.NDArray[np.intp], ii: npt.NDArray[np.intp],
                 f_empty: FloatArray, f_occ: FloatArray, m: FloatArray | None, c: float) -> None:
    """Bayes in log-odds (§2.2): decay, then L += logit P(R|Oc), P(R|Oc) = 0.5 + (c-0.5)(f_O-f_E).

    Decay is L = 2·atanh(m·tanh(L/2)), applied where m < 1 as the kernel does.
    """
    if m is not None:
        old = state[0, jj, ii].astype(np.float64)
        state[0, jj, ii] = np.where(m < 1.0, 2.0 * np.arctanh(m * np.tanh(0.5 * old)), old)
    p = 0.5 + (c - 0.5) * (f_occ - f_empty)
    state[0, jj, ii] = state[0, jj, ii].astype(np.float64) + np.log(p / (1.0 - p))


def addition_update(state: State, jj: npt.NDArray[np.intp], ii: npt.NDArray[np.intp],
                    f_empty: FloatArray, f_occ: FloatArray, m: FloatArray | None, c: float) -> None:
    """Decay p_E, p_O by m, then p = p + r - p·r with r = c·f, as p + r·(1 - p) (§2.1)."""
    for layer, f in ((0, f_empty), (1, f_occ)):
        if m is not None:
            state[layer, jj, ii] = state[layer, jj, ii].astype(np.float64) * m
        p = state[layer, jj, ii].astype(np.float64)
        state[layer, jj, ii] = p + c * f * (1.0 - p)


UPDATES: dict[IntegratorName, Update] = {
    IntegratorName.BAYES: bayes_update,
    IntegratorName.ADDITION: addition_update,
}


def sector_box(sx: float, sy: float, yaw: float, r_max: float, half_width_rad: float
               ) -> tuple[float, float, float, float]:
    """(x_lo, x_hi, y_lo, y_hi) of the sector: its apex, edge ends and the arc's poles within it."""
    angles = [yaw - half_width_rad, yaw + half_width_rad]
    angles += [k * math.pi / 2 for k in range(4)
               if math.cos(k * math.pi / 2 - yaw) >= math.cos(half_width_rad)]
    xs = [sx] + [sx + r_max * math.cos(a) for a in angles]
    ys = [sy] + [sy + r_max * math.sin(a) for a in angles]
    return min(xs), max(xs), min(ys), max(ys)


def cell_indices(lo_m: float, hi_m: float, origin_m: float, resolution_m: float, count: int
                 ) -> npt.NDArray[np.intp]:
    """Indices of the cells overlapping [lo, hi], clipped to the grid: a superset of the centres."""
    first = max(math.floor((lo_m - origin_m) / resolution_m), 0)
    last = min(math.floor((hi_m - origin_m) / resolution_m), count - 1)
    return np.arange(first, last + 1)


def numpy_sweep(model: BeamModelName, method: IntegratorName) -> Sweep:
    """The numpy cone update for one beam model and one integrator (same call as the kernel)."""
    emptiness, occupancy = MODELS[model]
    update = UPDATES[method]

    def sweep(state: State, origin_x_m: float, origin_y_m: float, resolution_m: float,
              sensor_x_m: FloatArray, sensor_y_m: FloatArray, sensor_yaw_rad: FloatArray,
              range_m: FloatArray, empty_weight: FloatArray, occ_weight: FloatArray,
              robot_x_m: FloatArray, robot_y_m: FloatArray, safe_radius_m: FloatArray,
              beam_width_rad: float,
              max_error_m: float, max_confidence: float, decay_amplitude: float,
              decay_inv_two_sigma_sq: float, confine_to_safety_circle: float,
              row_lo: int, row_hi: int, row_offset: int, col_offset: int, height: int, width: int,
              touched: npt.NDArray[np.uint8], tile_shift: int) -> int:
        # a dense grid only (the bench's): the window is the whole grid, touched is not marked
        assert (row_offset, col_offset, height, width) == (0, 0, *state.shape[1:])
        half = 0.5 * beam_width_rad
        cells = 0
        for k in range(range_m.size):
            sx, sy, yaw, r = sensor_x_m[k], sensor_y_m[k], sensor_yaw_rad[k], range_m[k]
            r_max = r + max_error_m if occ_weight[k] > 0.0 else r - max_error_m
            x_lo, x_hi, y_lo, y_hi = sector_box(sx, sy, yaw, r_max, half)
            cols = cell_indices(x_lo, x_hi, origin_x_m, resolution_m, width)
            rows = cell_indices(y_lo, y_hi, origin_y_m, resolution_m, height)
            rows = rows[(rows >= row_lo) & (rows < row_hi)]
            dx = (origin_x_m + (cols + 0.5) * resolution_m - sx)[np.newaxis, :]
            dy = (origin_y_m + (rows + 0.5) * resolution_m - sy)[:, np.newaxis]
            delta = np.sqrt(dx * dx + dy * dy)
            ux, uy = math.cos(yaw), math.sin(yaw)
            theta = np.arctan2(ux * dy - uy * dx, ux * dx + uy * dy)
            inside = (delta <= r_max) & (np.abs(theta) <= half)
            jj, ii = np.nonzero(inside)
            delta, theta = delta[jj, ii], theta[jj, ii]
            an = angular(theta, beam_width_rad)
            if math.isfinite(safe_radius_m[k]):  # the safety circle's emptiness (§4)
                end = min(r, safe_radius_m[k]) if confine_to_safety_circle else r
                radial = np.where(delta <= end - max_error_m, np.exp(-delta / safe_radius_m[k]), 0.0)
            else:
                radial = emptiness(delta, r, max_error_m)
            f_empty = empty_weight[k] * an * radial
            f_occ = occ_weight[k] * an * occupancy(delta, r, max_error_m)
            m = None
            if decay_amplitude > 0.0:
                ddx = dx[0, ii] + sx - robot_x_m[k]
                ddy = dy[jj, 0] + sy - robot_y_m[k]
                dist_sq_m2 = ddx * ddx + ddy * ddy
                m = 1.0 - decay_amplitude * np.exp(-dist_sq_m2 * decay_inv_two_sigma_sq)
            update(state, rows[jj], cols[ii], f_empty, f_occ, m, max_confidence)
            cells += jj.size
        return cells

    return sweep

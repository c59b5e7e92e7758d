"""The cone walker: where a beam model meets an integrator (§2, §6).

A reading covers the sector of points within r_max of the transducer and within
ω/2 of its axis, r_max = R + ε (or R - ε when the reading carries no occupancy).
The walker visits exactly the cells whose centres lie in that sector, by the
paper's scan-line arc filling (§6): for each grid row crossing the sector, the
sector cuts the row's centre line in one interval (the sector is convex for
ω < 180°), which gives a contiguous span of columns.  No cell outside the beam
is touched, and the cost per reading is the number of cells in the beam
(:mod:`sonarmap.sector` finds the rows and their spans).

``build_sweep(model, method, safety_circle)`` composes a beam model of :mod:`sonarmap.beams`
with an integrator of :mod:`sonarmap.integrators` into one compiled kernel.
Numbers (ε, ω, c, resolution, decay) are runtime arguments, so a config change
never recompiles; the factory is memoised and numba caches its output on disk.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt
from numba.extending import register_jitable

from sonarmap.beams import BEAM_MODELS, angular32, empty_region_end_m, safety_emptiness32
from sonarmap.config import BeamModelName, IntegratorName
from sonarmap.decay import decay_multiplier
from sonarmap.gap import (
    LANES,
    LEFT_GAP_CELLS_PER_ROW,
    PLACED_GAP_CELLS_PER_ROW,
    gap_cuts,
    gap_pays,
    padded_count,
    place_row_evidence,
)
from sonarmap.integrators import INTEGRATORS, Integrator
from sonarmap.kernel_cache import cached_kernel
from sonarmap.lanes import update_run
from sonarmap.sector import max_sector_cells, sector_rows, sector_spans
from sonarmap.tiles import TILE_SHIFT
from sonarmap.vecmath import bearing_of_half_tangent32, prefer_widest_vectors, two_quotients32

F32 = np.float32


@register_jitable
def reach_m(range_m: float, max_error_m: float, occ_weight: float) -> float:
    """r_max: how far from the transducer a reading has any evidence."""
    return range_m + max_error_m if occ_weight > 0.0 else range_m - max_error_m


@register_jitable(inline='always')
def row_setup(rows: Any, cuts: Any, spans: Any, j0: int, j1: int, sx: float, sy: float, ux: float,
              uy: float, origin_x_m: float, origin_y_m: float, resolution_m: float,
              empty_end_m: float, gap_end_m: float, gap: bool) -> None:
    """Per row j0..j1 of a beam from (sx, sy) along (ux, uy), what its cells' geometry shares:
    rows[0, j], the x offset x0 of the first cell's centre (spans[0, j]) from the transducer,
    rows[1, j], the row's y offset dy, and rows[2:5, j] = dy², ux·dy, uy·dy; with ``gap``, also
    the cuts (:func:`sonarmap.gap.gap_cuts`) of the gap between ``empty_end_m`` and
    ``gap_end_m`` in the row's spans[3, j] cells, into cuts[0:4, j].

    One loop over the rows, which the compiler vectorises (set up one row at a time, before
    each row's run, this was a chain of scalar conversions and products per row; cut one row
    at a time, the square roots of each row's two circles were a chain of latencies, 15 % of
    the walker at 0.1 m), in whole vectors of :data:`LANES` rows as
    :func:`sonarmap.sector.sector_spans`' (the arrays hold that many rows past j1).
    """
    for t in range(padded_count(j1 - j0 + 1)):
        j = j0 + t
        row = np.uint64(j)  # j0 >= 0: unsigned, so that numba does not wrap the index
        dy = origin_y_m + (j + 0.5) * resolution_m - sy
        x0 = origin_x_m + (spans[0, row] + 0.5) * resolution_m - sx
        rows[0, row], rows[1, row] = x0, dy
        rows[2, row], rows[3, row], rows[4, row] = dy * dy, ux * dy, uy * dy
        if gap:
            cuts[0, row], cuts[1, row], cuts[2, row], cuts[3, row] = gap_cuts(
                x0, dy, resolution_m, spans[3, row], empty_end_m, gap_end_m)


@register_jitable
def geometry_run(geometry: Any, q: int, cells: int, x_first: float, rows: Any, row: Any, ux: float,
                 uy: float, range_sq: float, end_sq: float, weight: Any, resolution_m: float) -> None:
    """The geometry of :func:`fill_geometry` of ``cells`` cells of a row from x offset ``x_first``,
    into geometry[:, q:]: a whole number of vectors, the excess for the next run to overwrite.
    ``rows[2:5, row]`` are the row's dy², ux·dy and uy·dy (:func:`row_setup`).

    Indexed with unsigned integers, so the compiler knows no index is negative (numba wraps
    negative ones) and vectorises the run without setting up a view per run.
    """
    start = np.uint64(q)
    dy_sq, ux_dy, uy_dy = rows[2, row], rows[3, row], rows[4, row]
    for t in range(padded_count(cells)):
        dx = x_first + t * resolution_m
        dist_sq = dx * dx + dy_sq
        at = start + np.uint64(t)
        geometry[0, at] = dist_sq
        geometry[1, at] = ux_dy - uy * dx
        geometry[2, at] = ux * dx + uy_dy
        geometry[3, at] = dist_sq - range_sq
        geometry[4, at] = weight if dist_sq <= end_sq else np.float32(0.0)


@register_jitable(inline='always')
def fill_geometry(geometry: Any, spans: Any, rows: Any, cuts: Any, j0: int, j1: int, sx: float,
                  sy: float, ux: float, uy: float, range_m: float, empty_end_m: float,
                  gap_end_m: float, empty_weight: float, origin_x_m: float, origin_y_m: float,
                  resolution_m: float) -> int:
    """Per beam cell q outside the gap, row by row, the float32 inputs of the evidence, from float64.

    geometry[0..4, q]: δ², cross and dot of the axis with the offset v from the transducer
    (|v| sin θ, |v| cos θ), δ² - R² (from which δ - R follows without cancellation), and
    the empty-region weight (``empty_weight`` if δ <= ``empty_end_m``, else 0; decided on
    the exact δ², so a cell on the region's edge is where float64 puts it).  The rows j0..j1
    have spans[3, j] cells, set up first in ``rows`` (:func:`row_setup`).  The gap
    (:mod:`sonarmap.gap`) lies between ``empty_end_m`` and ``gap_end_m`` (none if
    ``gap_end_m`` is no larger); each row's cuts go to ``cuts[0:4, j]``.  Returns the number
    of cells written.
    """
    end_sq = empty_end_m * empty_end_m if empty_end_m >= 0.0 else -1.0
    range_sq = range_m * range_m
    weight = np.float32(empty_weight)
    q = 0
    gap = gap_end_m > 0.0 and gap_end_m > empty_end_m
    row_setup(rows, cuts, spans, j0, j1, sx, sy, ux, uy, origin_x_m, origin_y_m, resolution_m,
              empty_end_m, gap_end_m, gap)
    if not gap:  # a row is one run
        for j in range(j0, j1 + 1):
            row = np.uint64(j)
            n = spans[3, row]
            geometry_run(geometry, q, n, rows[0, row], rows, row, ux, uy, range_sq, end_sq, weight,
                         resolution_m)
            q += n
        return q
    for j in range(j0, j1 + 1):
        row = np.uint64(j)
        n, x0 = spans[3, row], rows[0, row]
        c0, c1, c2, c3 = cuts[0, row], cuts[1, row], cuts[2, row], cuts[3, row]
        for t0, stop in ((0, c0), (c1, c2), (c3, n)):  # the cells outside the gap
            geometry_run(geometry, q, stop - t0, x0 + t0 * resolution_m, rows, row, ux, uy, range_sq,
                         end_sq, weight, resolution_m)
            q += stop - t0
    return q


Sweep = Callable[..., int]


# No NaN/inf assumptions ("nnan"/"ninf"): inputs are validated, but the flags
# would license the compiler to drop the guards in vecmath.
_FASTMATH = {"contract", "arcp", "nsz"}


@functools.cache
def build_sweep(model: BeamModelName, method: IntegratorName, safety_circle: bool = False
                ) -> Sweep:
    """The compiled cone walker for one beam model, one integrator of :data:`INTEGRATORS`, with or
    without the safety circle: :func:`compose_sweep` of ``INTEGRATORS[method]``."""
    return compose_sweep(model, INTEGRATORS[method], safety_circle)


@functools.cache
def compose_sweep(model: BeamModelName, integrator: Integrator, safety_circle: bool = False
                  ) -> Sweep:
    """The compiled cone walker for one beam model, one integrator, with or without the safety circle.

    The kernel ``sweep(state, origin_x_m, origin_y_m, resolution_m, <the nine
    BeamBatch arrays in field order>, beam_width_rad, max_error_m,
    max_confidence, decay_amplitude, decay_inv_two_sigma_sq,
    confine_to_safety_circle, row_lo, row_hi, row_offset, col_offset, height, width,
    touched, tile_shift)`` integrates every reading in order into the rows
    row_lo <= j < row_hi of a grid of ``height`` x ``width`` cells (see
    :mod:`sonarmap.integrators`) and returns the number of cells of their beams (every cell
    of each beam, those of its gap included, updated or not: see below).  ``state``
    holds a window of that grid: its cell (j - row_offset, i - col_offset) is the
    grid's (j, i), and cells outside it are left alone; ``touched`` (uint8, one per
    tile of 2^tile_shift cells a side) is marked for every tile the beams reach,
    inside the window or not (:func:`sector_spans`).  A reading whose sector's rows miss the
    band is skipped after its direction, before the rest of its setup.  Cells are computed from the
    whole grid's geometry whatever the band and the window, so kernels given
    disjoint bands or windows of one grid, in any order or at once, update every
    cell exactly as one kernel given all of it does.  Per reading it finds the beam's cells
    (:func:`sector_spans`), evaluates the beam model's f_E, f_O of all of them
    in one flat loop the compiler vectorises, with the integrator's evidence (in a second
    loop if the integrator's ``long_evidence``), then updates the cells row by row
    (vectorised too; without decay each row, or each run of a row outside the gap, in masked
    vectors of :mod:`sonarmap.lanes`, with no remainder one cell at a time); decay (see
    :mod:`sonarmap.decay`) is applied to each cell just before its update when
    ``decay_amplitude > 0``.  A beam's gap (:mod:`sonarmap.gap`), where
    f_E = f_O = 0, gets no geometry or evidence where skipping it pays, and with no decay and
    an integrator whose ``zero_evidence_is_identity`` no update either: its cells are left as
    they are, which is what updating them would give, bit for bit.  With ``safety_circle``
    every reading's emptiness is the safety circle's (§4), e^{-δ/M} with its ``safe_radius_m``
    M, instead of the model's; the choice is made when compiling, not per cell.
    """
    emptiness = safety_emptiness32 if safety_circle else BEAM_MODELS[model].emptiness32
    occupancy = BEAM_MODELS[model].occupancy32
    evidence = integrator.evidence32
    update = integrator.update
    update_lanes = integrator.update_lanes
    forget = integrator.decay
    separate = integrator.long_evidence
    inert_gap = integrator.zero_evidence_is_identity

    def sweep(state, origin_x_m, origin_y_m, resolution_m, sensor_x_m, sensor_y_m,  # type: ignore[no-untyped-def]
              sensor_yaw_rad, range_m, empty_weight, occ_weight, robot_x_m, robot_y_m,
              safe_radius_m, beam_width_rad, max_error_m, max_confidence, decay_amplitude,
              decay_inv_two_sigma_sq, confine_to_safety_circle, row_lo, row_hi, row_offset,
              col_offset, height, width, touched, tile_shift):
        prefer_widest_vectors()  # type: ignore[call-arg]  # 512-bit vectors where the CPU has them
        # the edges' directions from the axis' by the angle-sum identities: one sincos per
        # reading instead of three
        cos_half, sin_half = math.cos(0.5 * beam_width_rad), math.sin(0.5 * beam_width_rad)
        width32, error32, confidence32 = F32(beam_width_rad), F32(max_error_m), F32(max_confidence)
        # per grid row (and LANES more: the row loops run in whole vectors) of a beam: its
        # span (sector_spans), its set-up (row_setup), its gap's cuts (fill_geometry)
        spans = np.zeros((4, height + LANES), dtype=np.int64)
        rows = np.zeros((5, height + LANES), dtype=np.float64)
        cuts = np.zeros((4, height + LANES), dtype=np.int64)
        gap_evidence = evidence(F32(0.0), F32(0.0), confidence32)
        # a gap no update changes: its cells are left alone, not given the evidence of (0, 0)
        leave_gap = inert_gap and not decay_amplitude > 0.0
        gap_cells_per_row = LEFT_GAP_CELLS_PER_ROW if leave_gap else PLACED_GAP_CELLS_PER_ROW
        longest = 0.0
        for k in range(range_m.size):
            longest = max(longest, reach_m(range_m[k], max_error_m, occ_weight[k]))
        # per beam cell: the geometry of fill_geometry, then evidence 0 and 1 in row order,
        # then (for a beam with a gap) evidence 0 and 1 of the cells outside it; allocated
        # once, so the loop over a beam's cells stays free of allocation (and vectorises)
        # (zeros, not garbage: the padding past a beam's last row is computed too, and a
        # subnormal there would slow the vector units)
        work = np.zeros((9, min(max_sector_cells(longest, beam_width_rad, resolution_m),
                                height * width) + LANES), dtype=np.float32)
        cols = state.shape[2]
        flat = state.reshape(state.shape[0], 1, state.shape[1] * cols)  # a view: state is C-contiguous
        cells = 0
        for k in range(range_m.size):
            sx, sy, yaw, r = sensor_x_m[k], sensor_y_m[k], sensor_yaw_rad[k], range_m[k]
            r_max = reach_m(r, max_error_m, occ_weight[k])
            ux, uy = math.cos(yaw), math.sin(yaw)
            lx, ly = ux * cos_half - uy * sin_half, uy * cos_half + ux * sin_half
            rx, ry = ux * cos_half + uy * sin_half, uy * cos_half - ux * sin_half
            # the grid rows of the whole sector, of which sector_spans takes the band's
            b0, b1 = sector_rows(sy, r_max, uy, ly, ry, cos_half, origin_y_m, resolution_m, height)
            if b1 < row_lo or b0 >= row_hi:
                continue  # a beam that misses the band: none of the rest of its setup
            j0, j1, count = sector_spans(spans, touched, sx, sy, r_max, lx, ly, rx, ry, b0, b1,
                                         origin_x_m, origin_y_m, resolution_m, width, row_lo,
                                         row_hi, tile_shift,
                                         row_offset, col_offset, state.shape[1], state.shape[2])
            end = empty_region_end_m(r, max_error_m, safe_radius_m[k],
                                     safety_circle and confine_to_safety_circle != 0.0)
            gap_end = r - max_error_m
            # decided on the whole sector's rows: every band decides as one job does
            if not gap_pays(end, gap_end, beam_width_rad, resolution_m, b1 - b0 + 1, gap_cells_per_row):
                gap_end = -1.0  # fill_geometry then takes every cell
            kept = fill_geometry(work, spans, rows, cuts, j0, j1, sx, sy, ux, uy, r, end, gap_end,
                                 empty_weight[k], origin_x_m, origin_y_m, resolution_m)
            placed = kept < count and not leave_gap  # the gap's evidence to be laid out for the update
            ev0, ev1 = (7, 8) if placed else (5, 6)
            r32, m32, wo32 = F32(r), F32(safe_radius_m[k]), F32(occ_weight[k])
            for q in range(padded_count(kept)):  # the vectorised loops: float32, no state, no branches
                delta = math.sqrt(work[0, q])
                # tan(θ/2) = cross/(δ + dot) and δ - R = (δ² - R²)/(δ + R), for one division
                half_tan, offset = two_quotients32(work[1, q], delta + work[2, q], work[3, q],
                                                   delta + r32)
                an = angular32(bearing_of_half_tangent32(half_tan), width32)
                f_empty = work[4, q] * an * emptiness(delta, r32, error32, m32)
                f_occ = wo32 * an * occupancy(offset, r32, error32)
                if separate:
                    work[ev0, q], work[ev1, q] = f_empty, f_occ
                else:
                    work[ev0, q], work[ev1, q] = evidence(f_empty, f_occ, confidence32)
            # a loop of its own for a long evidence: one chain of dependent divisions and
            # polynomials per cell is too long for the processor to overlap enough cells
            if separate:
                for q in range(padded_count(kept)):
                    work[ev0, q], work[ev1, q] = evidence(work[ev0, q], work[ev1, q], confidence32)
            if placed:
                p, q = 0, 0
                for j in range(j0, j1 + 1):
                    n = spans[3, j]
                    p = place_row_evidence(work, (7, 8), (5, 6), p, q, n, cuts, j, gap_evidence)
                    q += n
            done = np.uint64(0)  # cells updated so far: evidence 0 and 1 of the next are at done
            if kept < count and leave_gap:  # only the runs outside the gap, from the flat run
                for j in range(j0, j1 + 1):
                    row = np.uint64(j)
                    n = spans[3, row]
                    at = np.uint64(spans[2, row])
                    for t0, stop in ((0, cuts[0, row]), (cuts[1, row], cuts[2, row]), (cuts[3, row], n)):
                        start, m = at + np.uint64(t0), np.uint64(stop - t0)
                        # a masked vector of RUN_LANES cells, mostly all a run needs; none for an
                        # empty run, where it costs as much as for a full one (1.10-1.15x slower)
                        if m > np.uint64(0):
                            update_run(update_lanes, flat, start, work, 5, done, m)
                        done += m
                cells += count
                continue
            for j in range(j0, j1 + 1):
                row = np.uint64(j)
                n = spans[3, row]
                # the state as one row, at an unsigned offset (numba wraps negative signed
                # indices, and a strided view hides that the row is contiguous): the compiler
                # then sees consecutive cells and vectorises the update
                at = np.uint64(spans[2, row])
                if decay_amplitude > 0.0:
                    x0 = origin_x_m + (spans[0, j] + 0.5) * resolution_m - robot_x_m[k]
                    ddy = origin_y_m + (j + 0.5) * resolution_m - robot_y_m[k]
                    for t in range(n):
                        ddx = x0 + t * resolution_m
                        forget(flat, 0, at + np.uint64(t), decay_multiplier(
                            ddx * ddx + ddy * ddy, decay_amplitude, decay_inv_two_sigma_sq))
                    for t in range(n):
                        cell = done + np.uint64(t)
                        update(flat, 0, at + np.uint64(t), work[5, cell], work[6, cell])
                elif n > 0:  # no remainder one cell at a time: masked vectors, as the gap's runs
                    update_run(update_lanes, flat, at, work, 5, done, np.uint64(n))
                done += np.uint64(n)
            cells += count
        return cells

    kernel: Sweep = cached_kernel(nogil=True, error_model="numpy", fastmath=_FASTMATH)(sweep)
    return kernel


def whole_grid(state: npt.NDArray[np.float32], tile_shift: int = TILE_SHIFT) -> tuple[Any, ...]:
    """The kernel's trailing window arguments for a ``state`` that is the whole, dense grid:
    (row_offset, col_offset, height, width, touched, tile_shift), no rows given,
    see :func:`build_sweep`."""
    height, width = state.shape[1], state.shape[2]
    tile = 1 << tile_shift
    touched = np.zeros((-(-height // tile), -(-width // tile)), dtype=np.uint8)
    return 0, 0, height, width, touched, tile_shift

"""The sector of a reading on the grid: its rows, and each row's span of cells (§6).

A reading covers the sector of points within r_max of the transducer and within
ω/2 of its axis (:func:`sonarmap.sweep.reach_m`).  The cone walker (:mod:`sonarmap.sweep`)
visits exactly the cells whose centres lie in it, by the paper's scan-line arc filling
(§6): for each grid row crossing the sector, the sector cuts the row's centre line in
one interval (the sector is convex for ω < 180°), which gives a contiguous span of
columns.  These are the helpers that find them, compiled into the walker, and the
bounds of a batch's sectors for sizing grids.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
from numba.extending import register_jitable

from sonarmap.gap import padded_count

if TYPE_CHECKING:
    from sonarmap.batch import BeamBatch


@register_jitable
def sector_interval(
    dy: float, r_max: float, lx: float, ly: float, rx: float, ry: float
) -> tuple[float, float]:
    """The x interval (relative to the transducer) of the sector on the line y = dy.

    (lx, ly) and (rx, ry) are unit vectors along the sector's left (axis + ω/2) and
    right (axis - ω/2) edges.  A point v is inside iff |v| <= r_max,
    cross(right, v) >= 0 and cross(v, left) >= 0.  Returns lo > hi when empty.

    Free of branches (each edge's side is chosen by a select on its direction, the same
    for every row), so the compiler vectorises a loop over rows; the divisions by ry and
    ly, the same for every row, it turns into multiplications.
    """
    dy_sq, r_sq = dy * dy, r_max * r_max
    half_chord = math.sqrt(max(r_sq - dy_sq, 0.0))
    lo, hi = -half_chord, half_chord
    # cross(right, v) = rx·dy - ry·x >= 0: an upper bound on x if ry > 0, a lower one if ry < 0
    right = rx * dy / (ry if ry != 0.0 else 1.0)
    hi = min(hi, right) if ry > 0.0 else hi
    lo = max(lo, right) if ry < 0.0 else lo
    # cross(v, left) = x·ly - dy·lx >= 0: a lower bound on x if ly > 0, an upper one if ly < 0
    left = lx * dy / (ly if ly != 0.0 else 1.0)
    lo = max(lo, left) if ly > 0.0 else lo
    hi = min(hi, left) if ly < 0.0 else hi
    empty = dy_sq > r_sq or (ry == 0.0 and rx * dy < 0.0) or (ly == 0.0 and lx * dy > 0.0)
    return (1.0, -1.0) if empty else (lo, hi)


@register_jitable
def centre_span(lo_m: float, hi_m: float, origin_m: float, resolution_m: float, count: int
                ) -> tuple[int, int]:
    """Indices first..last of the cells whose centres lie in [lo, hi], clipped to the grid."""
    first = math.ceil((lo_m - origin_m) / resolution_m - 0.5)
    last = math.floor((hi_m - origin_m) / resolution_m - 0.5)
    return max(first, 0), min(last, count - 1)


@register_jitable
def sector_y_range(sy: float, r_max: float, uy: float, ly: float, ry: float, cos_half: float
                   ) -> tuple[float, float]:
    """Lowest and highest y of the sector: its apex, edge ends and, if inside, the arc's poles.

    ``cos_half`` is cos(ω/2).
    """
    y_lo = min(sy, sy + r_max * ly, sy + r_max * ry)
    y_hi = max(sy, sy + r_max * ly, sy + r_max * ry)
    if uy >= cos_half:
        y_hi = sy + r_max
    if -uy >= cos_half:
        y_lo = sy - r_max
    return y_lo, y_hi


@register_jitable
def sector_rows(sy: float, r_max: float, uy: float, ly: float, ry: float, cos_half: float,
                origin_y_m: float, resolution_m: float, height: int) -> tuple[int, int]:
    """The grid rows first..last whose centres lie between the sector's lowest and highest y
    (:func:`sector_y_range`), clipped to the grid's ``height`` rows: every row it can have cells in."""
    y_lo, y_hi = sector_y_range(sy, r_max, uy, ly, ry, cos_half)
    return centre_span(y_lo, y_hi, origin_y_m, resolution_m, height)


@register_jitable
def max_sector_cells(r_max_m: float, beam_width_rad: float, resolution_m: float) -> int:
    """An upper bound on the number of cell centres inside a sector of radius r_max.

    Each such cell (a square of side Δ) lies inside the sector grown by Δ/√2, and
    cells do not overlap, so their number is at most the grown area over Δ²;
    for a convex set that area is A + P·Δ/√2 + πΔ²/2 (Steiner's formula), with
    A = ω r²/2 and P = (2 + ω) r.
    """
    rho = max(r_max_m, 0.0) / resolution_m
    grown = 0.5 * beam_width_rad * rho * rho + (2.0 + beam_width_rad) * rho / math.sqrt(2.0)
    return int(grown + 0.5 * math.pi) + 1


@register_jitable(inline='always')  # into the walker, whose request for the widest vectors it then shares
def sector_spans(spans: Any, touched: Any, sx: float, sy: float, r_max: float, lx: float,
                 ly: float, rx: float, ry: float, sector_first_row: int, sector_last_row: int,
                 origin_x_m: float, origin_y_m: float, resolution_m: float, width: int, row_lo: int,
                 row_hi: int, tile_shift: int, row_offset: int, col_offset: int, rows: int,
                 cols: int) -> tuple[int, int, int]:
    """Scan-line arc filling (§6): per grid row j, the columns first..last = spans[0:2, j].

    ``sector_first_row``..``sector_last_row`` are the sector's rows (:func:`sector_rows`);
    only rows row_lo <= j < row_hi of them are taken (a band of the grid, see
    :func:`sonarmap.sweep.build_sweep`).  ``touched[tj, ti]`` is set for every tile
    (2^tile_shift cells a side, of the whole grid) holding a cell of those rows' spans:
    it tells exactly which tiles the beam reaches, and whether any lies outside the
    window of ``rows`` x ``cols`` cells whose corner is cell (row_offset, col_offset).
    The spans are then clipped to that window, which the kernel writes: it only ever
    restricts, never moves, a cell; spans[2, j] is where the clipped span starts in the
    window, its cells taken row after row, spans[3, j] its count of cells.  Returns (j0, j1,
    cells): the window's rows crossing the sector, the cells of their clipped spans.

    The spans in a loop over the rows the compiler vectorises (each row's span a function
    of the row alone, whatever the band and the window), then the tiles, then the window.
    The two vectorised loops run in whole vectors of :data:`sonarmap.gap.LANES` rows, so
    that none ends one row at a time: ``spans`` holds that many rows past the grid's last,
    and the rows past j1 get values no one reads (a count of 0 past the window's last).
    """
    if r_max <= 0.0:  # a no-echo reading shorter than ε: no empty region, no cells
        return 0, -1, 0
    j0, j1 = max(sector_first_row, row_lo), min(sector_last_row, row_hi - 1)
    k0, k1 = max(j0, row_offset), min(j1, row_offset + rows - 1)
    right = col_offset + cols - 1
    for t in range(padded_count(j1 - j0 + 1)):
        j = j0 + t
        lo, hi = sector_interval(origin_y_m + (j + 0.5) * resolution_m - sy, r_max, lx, ly, rx, ry)
        row = np.uint64(j)  # j0 >= 0: unsigned, so that numba does not wrap the index
        spans[0, row], spans[1, row] = centre_span(sx + lo, sx + hi, origin_x_m, resolution_m, width)
    for j in range(j0, j1 + 1):
        first, last = spans[0, np.uint64(j)], spans[1, np.uint64(j)]
        if first <= last:
            tj, ti0, ti1 = np.uint64(j >> tile_shift), first >> tile_shift, last >> tile_shift
            touched[tj, np.uint64(ti0)] = 1
            touched[tj, np.uint64(ti1)] = 1
            for ti in range(ti0 + 1, ti1):
                touched[tj, np.uint64(ti)] = 1
    cells = 0
    for t in range(padded_count(k1 - k0 + 1)):  # vectorised too
        j = k0 + t
        row = np.uint64(j)
        first, last = max(spans[0, row], col_offset), min(spans[1, row], right)
        spans[0, row], spans[1, row] = first, last
        spans[2, row] = (j - row_offset) * cols + first - col_offset
        spans[3, row] = max(0, last - first + 1) if j <= k1 else 0
        cells += spans[3, row]
    return k0, k1, cells


def sector_bounds(batch: BeamBatch, beam_width_rad: float | npt.NDArray[np.float64],
                  max_error_m: float) -> tuple[float, float, float, float]:
    """(x_min, x_max, y_min, y_max) of every cell any reading of ``batch`` can touch.

    ``beam_width_rad`` is ω, one for all readings or one per reading.
    """
    half = 0.5 * beam_width_rad
    r_max = np.maximum(0.0, np.where(batch.occ_weight > 0, batch.range_m + max_error_m,
                                     batch.range_m - max_error_m))
    xs = [batch.sensor_x_m]
    ys = [batch.sensor_y_m]
    for edge in (-half, half):
        xs.append(batch.sensor_x_m + r_max * np.cos(batch.sensor_yaw_rad + edge))
        ys.append(batch.sensor_y_m + r_max * np.sin(batch.sensor_yaw_rad + edge))
    cos_half = np.cos(half)
    ux, uy = np.cos(batch.sensor_yaw_rad), np.sin(batch.sensor_yaw_rad)
    for pole, facing, coords, base in ((1, ux, xs, batch.sensor_x_m), (-1, -ux, xs, batch.sensor_x_m),
                                       (1, uy, ys, batch.sensor_y_m), (-1, -uy, ys, batch.sensor_y_m)):
        coords.append(np.where(facing >= cos_half, base + pole * r_max, base))
    x_all, y_all = np.concatenate(xs), np.concatenate(ys)
    return float(x_all.min()), float(x_all.max()), float(y_all.min()), float(y_all.max())

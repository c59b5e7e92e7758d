"""Corroborated echoes: surfaces a first pass found bound emptiness instead of M (beyond the paper).

The safety circle (§4) and the surface bound (:mod:`sonarmap.heuristics.surfaces`)
end a reading's emptiness at M because the scan alone cannot tell a straight
echo from a multiple reflection: a smooth surface met beyond its critical
angle somewhere in the lobe, nearer than R, mirrors the sound on and returns
it late, and emptiness past that surface lies behind a wall.  M is the worst
case over the surfaces the scan allows.  Once the whole log has been fused
(with that bound, so that the first pass's emptiness reaches behind a wall only
where §5's exemption lifts it: a reading recognised as a doorway has M = R),
the map itself says where surfaces are, and a second pass can use it:

* **Corroborated.**  Reading k's echo arc (distance R ± ε/2 across its lobe)
  meets a cell the first pass labels occupied: a surface found there, from
  other positions and angles too, explains the echo as a straight one.  A
  multiple reflection's arc lies where its virtual image is, behind the mirror,
  where the direct readings find no surface.
* **Bounded by the known surfaces.**  Its emptiness then ends ε short of the
  nearest cell labelled occupied anywhere in its lobe, cells of its own echo
  band aside (centre nearer than R - ε - Δ/√2, Δ the cell side), and never
  beyond R: M' = max(M, min(R, F)), F the distance to that cell's nearest
  possible point (its centre's distance less half its diagonal).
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
not the occupancy, of the first pass); or where a false doorway recognition's
exempted emptiness erased from the first pass a wall that should end F.  Cells the first pass labels occupied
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
IndexArray = npt.NDArray[np.int64]


@register_jitable
def _edge_normals(yaw: float, half_width: float) -> tuple[float, float, float, float]:
    """The outward normals (x, y) of the wedge yaw ± half_width's two edges, a right angle beyond each."""
    low, high = yaw - (half_width + 0.5 * math.pi), yaw + (half_width + 0.5 * math.pi)
    return math.cos(low), math.sin(low), math.cos(high), math.sin(high)


@register_jitable
def _row_span(dy: float, sx: float, normals: tuple[float, float, float, float], radius: float,
              pad: float) -> tuple[float, float]:
    """[x0, x1] of the line y = sy + dy within ``radius`` + pad of s and within pad of the
    wedge whose edges' outward ``normals`` :func:`_edge_normals` gives (ω < 180°: the two
    half-planes of its edges); x0 > x1: none."""
    if abs(dy) > radius + pad:
        return 1.0, 0.0
    w = math.sqrt((radius + pad) ** 2 - dy * dy)
    x0, x1 = sx - w, sx + w
    for nx, ny in ((normals[0], normals[1]), (normals[2], normals[3])):
        limit = pad - ny * dy  # nx (x - sx) <= limit
        if abs(nx) < 1e-12:
            if limit < 0.0:
                return 1.0, 0.0
        elif nx > 0.0:
            x1 = min(x1, sx + limit / nx)
        else:
            x0 = max(x0, sx + limit / nx)
    return x0, x1


# Below this cosine of a cell centre's angle off the axis the exact test decides; above it the
# centre is within ω/2 of the axis, so surely within ω/2 + asin(r/δ).  The margin (far above
# the cosines' rounding, far below the gap asin(r/δ) >= r/(R + ε/2 + r) leaves) keeps the
# centres on the lobe's edge ω/2 on the exact path.
_INSIDE_MARGIN = 1e-9
# The spans of cells searched are widened by this (m): rounding never leaves out a cell within
# them, and the cells on their edges are decided by the tests of the plain definition.
_SPAN_MARGIN = 1e-9


@register_jitable
def _column_bounds(x0: float, x1: float, origin_x: float, resolution: float, width: int) -> tuple[int, int]:
    """The columns whose centres lie in [x0, x1] (as far as rounding goes), within the grid."""
    i0 = max(int(math.ceil((x0 - origin_x) / resolution - 0.5)), 0)
    i1 = min(int(math.floor((x1 - origin_x) / resolution - 0.5)), width - 1)
    return i0, i1


@register_jitable
def _outside_lobe(dx: float, dy: float, delta: float, ux: float, uy: float, half_width: float,
                  surely_inside: float, r: float) -> bool:
    """Whether a cell, its centre (dx, dy) from the transducer, δ away, lies wholly outside the lobe."""
    dot = ux * dx + uy * dy
    return dot < delta * surely_inside and delta > r and dot < delta * math.cos(
        min(half_width + math.asin(r / delta), math.pi))


@register_jitable
def _sector_rows(yaw: float, half_width: float, radius: float, pad: float) -> tuple[float, float]:
    """[lo, hi] of dy over the points within ``pad`` of the sector ``radius`` long, yaw ± half_width:
    its arc's ends, the arc's top or bottom where the arc holds it, and the apex."""
    low, high = radius * math.sin(yaw - half_width), radius * math.sin(yaw + half_width)
    lo, hi = min(0.0, low, high), max(0.0, low, high)
    for top in (0.5 * math.pi, -0.5 * math.pi):
        if abs((top - yaw + math.pi) % (2.0 * math.pi) - math.pi) <= half_width + _SPAN_MARGIN:
            lo, hi = min(lo, radius * math.sin(top)), max(hi, radius * math.sin(top))
    return lo - pad, hi + pad


@register_jitable
def _corroborated(sx: float, sy: float, yaw: float, range_m: float, half_width: float, max_error: float,
                  row_start: IndexArray, columns: IndexArray, row_offset: int, width: int,
                  origin_x: float, origin_y: float, resolution: float) -> bool:
    """Whether a cell in the lobe meets the echo arc: [δ - r, δ + r] meets [R - ε/2, R + ε/2].

    Only the annulus of centres within [R - ε/2 - r, R + ε/2 + r] can: each row's span of the
    sector less the cells whose centres lie surely inside the annulus's hole."""
    r = resolution / math.sqrt(2.0)
    ux, uy = math.cos(yaw), math.sin(yaw)
    surely_inside = math.cos(half_width) + _INSIDE_MARGIN
    normals = _edge_normals(yaw, half_width)
    radius = range_m + 0.5 * max_error
    hole = range_m - 0.5 * max_error - r - _SPAN_MARGIN
    pad = r + _SPAN_MARGIN
    rows = row_start.size - 1
    j0 = max(int(math.floor((sy - radius - pad - origin_y) / resolution)), row_offset)
    j1 = min(int(math.floor((sy + radius + pad - origin_y) / resolution)), row_offset + rows - 1)
    # rows from the arc's middle's outwards: an echo is corroborated mostly near its axis
    middle = min(max(int(math.floor((sy + range_m * uy - origin_y) / resolution)), j0), j1)
    for k in range(2 * max(middle - j0, j1 - middle) + 1):
        j = middle + (k + 1) // 2 if k % 2 else middle - k // 2
        if not j0 <= j <= j1:
            continue
        first, last = row_start[j - row_offset], row_start[j - row_offset + 1]
        if first == last:
            continue
        dy = origin_y + (j + 0.5) * resolution - sy
        x0, x1 = _row_span(dy, sx, normals, radius, pad)
        i0, i1 = _column_bounds(x0, x1, origin_x, resolution, width)
        h0, h1 = i1 + 1, i1  # the hole's columns, none by default
        if abs(dy) < hole:
            w = math.sqrt(hole * hole - dy * dy)
            h0, h1 = _column_bounds(sx - w, sx + w, origin_x, resolution, width)
            h0, h1 = h0 + 1, h1 - 1  # rounding: the hole keeps only the columns surely in it
        p = first + np.searchsorted(columns[first:last], i0)
        while p < last and columns[p] <= i1:
            i = columns[p]
            p += 1
            if h0 <= i <= h1:
                p = first + np.searchsorted(columns[first:last], h1 + 1)
                continue
            dx = origin_x + (i + 0.5) * resolution - sx
            delta = math.sqrt(dx * dx + dy * dy)
            near = max(delta - r, 0.0)
            if (near <= range_m + 0.5 * max_error and delta + r >= range_m - 0.5 * max_error
                    and not _outside_lobe(dx, dy, delta, ux, uy, half_width, surely_inside, r)):
                return True
    return False


@register_jitable
def _nearest_surface(sx: float, sy: float, yaw: float, range_m: float, half_width: float,
                     max_error: float, row_start: IndexArray, columns: IndexArray, row_offset: int,
                     width: int, origin_x: float, origin_y: float, resolution: float) -> float:
    """min(R, δ - r of the nearest cell in the lobe outside the echo's own band, δ < R - ε - r).

    Rows from the transducer's outwards, each row's span shrunk to the cells nearer than the
    reach so far: a near surface found early spares the rows beyond it."""
    r = resolution / math.sqrt(2.0)
    own_band = range_m - max_error - r
    ux, uy = math.cos(yaw), math.sin(yaw)
    surely_inside = math.cos(half_width) + _INSIDE_MARGIN
    normals = _edge_normals(yaw, half_width)
    pad = r + _SPAN_MARGIN
    rows = row_start.size - 1
    centre = int(math.floor((sy - origin_y) / resolution))
    # a cell in the lobe has its centre within r of the sector: the rows it can be in
    dy_lo, dy_hi = _sector_rows(yaw, half_width, range_m, pad)
    reach = range_m
    step = 0
    while True:
        span = min(own_band, reach + r) - r  # centres within span + pad can end the emptiness
        ahead = False
        for side in range(2 if step else 1):
            j = centre + step if side == 0 else centre - step
            dy = origin_y + (j + 0.5) * resolution - sy
            if abs(dy) > span + pad:
                continue
            ahead = True
            if not (row_offset <= j < row_offset + rows and dy_lo <= dy <= dy_hi):
                continue
            first, last = row_start[j - row_offset], row_start[j - row_offset + 1]
            if first == last:
                continue
            x0, x1 = _row_span(dy, sx, normals, span, pad)
            i0, i1 = _column_bounds(x0, x1, origin_x, resolution, width)
            if i0 > i1:
                continue
            row = columns[first:last]
            # the row's cells from the transducer's column outwards, each way until one is too far
            # (δ grows with |dx|, as rounded too: the walk stops only where dx has its sign)
            split = min(max(int(math.floor((sx - origin_x) / resolution)), i0), i1 + 1)
            middle = np.searchsorted(row, split)
            for way in (1, -1):
                p = middle if way == 1 else middle - 1
                while 0 <= p < row.size and i0 <= row[p] <= i1:
                    dx = origin_x + (row[p] + 0.5) * resolution - sx
                    p += way
                    delta = math.sqrt(dx * dx + dy * dy)
                    near = max(delta - r, 0.0)
                    if delta < own_band and near < reach:
                        if not _outside_lobe(dx, dy, delta, ux, uy, half_width, surely_inside, r):
                            reach = near
                    elif dx * way >= 0.0:
                        break
        if not ahead:
            return reach
        step += 1


@register_jitable
def known_surface_reach(sx: float, sy: float, yaw: float, range_m: float, half_width: float,
                        max_error: float, row_start: IndexArray, columns: IndexArray, row_offset: int,
                        width: int, origin_x: float, origin_y: float, resolution: float) -> float:
    """F of one reading if its echo is corroborated, else 0 (see the module docstring).

    The cells labelled occupied by the first pass, as :func:`occupied_columns` gives them:
    row ``row_offset + j`` of the grid (``width`` cells a row; its corner at ``origin_x``,
    ``origin_y``: a cell's centre is computed from the grid's indices, the same whatever band
    of rows is given) has those in ``columns[row_start[j]:row_start[j + 1]]``, ascending.  A
    cell is taken as its centre ± half its diagonal r: in the lobe if its centre is within
    ω/2 + asin(r/δ) of the axis, on the echo arc if [δ - r, δ + r] meets [R - ε/2, R + ε/2],
    and it ends the emptiness at δ - r, its nearest possible point (δ its centre's distance).
    Two searches, each over the rows' spans of the cells that could change its answer
    (widened by a margin that rounding never closes; the cells on their edges decided by the
    tests of the plain definition): whether a cell on the arc corroborates the echo
    (:func:`_corroborated`), then, only if one does, the nearest cell ending the emptiness
    (:func:`_nearest_surface`).  :func:`known_surface_reach_reference` is the plain
    definition, which it equals bit for bit (a minimum and an "any" do not depend on the
    order the cells are visited in).
    """
    if not _corroborated(sx, sy, yaw, range_m, half_width, max_error, row_start, columns, row_offset,
                         width, origin_x, origin_y, resolution):
        return 0.0
    return _nearest_surface(sx, sy, yaw, range_m, half_width, max_error, row_start, columns, row_offset,
                            width, origin_x, origin_y, resolution)


def known_surface_reach_reference(sx: float, sy: float, yaw: float, range_m: float, half_width: float,
                                  max_error: float, occupied: BoolGrid, row_offset: int,
                                  origin_x: float, origin_y: float, resolution: float) -> float:
    """:func:`known_surface_reach` by its definition, for the tests: every occupied cell of
    the band (``occupied``'s row 0 the grid's row ``row_offset``), tested whether in the
    lobe, within R + ε/2 + r (r half a cell's diagonal), on the arc, in the echo's own band."""
    r = resolution / math.sqrt(2.0)
    corroborated, reach = False, range_m
    for j, i in zip(*np.nonzero(occupied), strict=True):
        dx = origin_x + (int(i) + 0.5) * resolution - sx
        dy = origin_y + (int(j) + row_offset + 0.5) * resolution - sy
        delta = math.sqrt(dx * dx + dy * dy)
        if delta > range_m + 0.5 * max_error + r:
            continue
        if delta > r and math.cos(yaw) * dx + math.sin(yaw) * dy < delta * math.cos(
                min(half_width + math.asin(r / delta), math.pi)):
            continue
        near = max(delta - r, 0.0)
        corroborated |= near <= range_m + 0.5 * max_error and delta + r >= range_m - 0.5 * max_error
        if delta < range_m - max_error - r:
            reach = min(reach, near)
    return reach if corroborated else 0.0


def occupied_columns(occupied: BoolGrid) -> tuple[IndexArray, IndexArray]:
    """(row_start, columns): row j's occupied cells are columns[row_start[j]:row_start[j + 1]]."""
    rows, columns = np.nonzero(occupied)
    row_start = np.searchsorted(rows, np.arange(occupied.shape[0] + 1)).astype(np.int64)
    return row_start, columns.astype(np.int64)


@numba.njit(cache=True, nogil=True)
def _known_radii(sensor_x, sensor_y, yaw, range_m, half_width, safe, row_start, columns,  # type: ignore[no-untyped-def]
                 row_offset, width, origin_x, origin_y, resolution, max_error):
    """max(M, F) for every reading whose M is below R; the others' M as it is."""
    out = safe.copy()
    for k in range(range_m.size):
        if safe[k] < range_m[k]:
            out[k] = max(safe[k], known_surface_reach(
                sensor_x[k], sensor_y[k], yaw[k], range_m[k], half_width[k], max_error, row_start,
                columns, row_offset, width, origin_x, origin_y, resolution))
    return out


def known_surface_radii(sensor_x_m: FloatArray, sensor_y_m: FloatArray, sensor_yaw_rad: FloatArray,
                        range_m: FloatArray, beam_width_rad: FloatArray, safe_radius_m: FloatArray,
                        echo: npt.NDArray[np.bool_], occupied: BoolGrid, row_offset: int,
                        origin_x_m: float, origin_y_m: float, resolution_m: float,
                        max_error_m: float) -> FloatArray:
    """Each reading's safety radius M raised to max(M, F) where its echo is corroborated.

    One entry per reading (world frame); ``echo`` marks the readings with an echo (the
    others keep M: a reading without an echo has no arc to corroborate); ``occupied`` is
    the first pass's occupied cells of the grid's rows from ``row_offset`` on, the grid's
    lower-left corner at (``origin_x_m``, ``origin_y_m``).
    """
    safe = np.where(echo, safe_radius_m, np.inf)
    row_start, columns = occupied_columns(occupied)
    raised: FloatArray = _known_radii(
        sensor_x_m, sensor_y_m, sensor_yaw_rad, range_m, 0.5 * beam_width_rad, safe, row_start,
        columns, row_offset, occupied.shape[1], origin_x_m, origin_y_m, resolution_m, max_error_m)
    return np.where(echo, raised, safe_radius_m)

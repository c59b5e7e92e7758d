"""Map quality against ground truth: the numbers `sonarmap score` prints.

Inputs are a fused map (labels and occupancy on its grid, :mod:`sonarmap.fuse`)
and a ground-truth raster (0 free, 1 occupied, 2 unreachable, as
:func:`sonarmap.truth.truth_raster` writes it) on a grid of the same
resolution whose corner lies a whole number of cells away.  Map cells outside
the truth's extent count as unreachable.  A cell is *observed* when it is in
line of sight of the robot's true path within the maximum range (the truth's
``visible`` mask, :func:`sonarmap.truth.visible_cells`): what any map of that
run could know, the same for every config.  Without a mask, a cell is observed
when some reading changed it (its occupancy is no longer exactly 0.5), which
judges a map that touches fewer cells on fewer.  A truly occupied cell counts
as observed when any cell within one cell of it is.  "Within one cell" is the
8-neighbourhood.

============================  ===============================================================
``occupied_precision``        cells labelled occupied that lie within one cell of a truly
                              occupied cell, over all cells labelled occupied
``occupied_recall``           observed truly occupied cells with a cell labelled occupied
                              within one cell, over all observed truly occupied cells
``free_coverage``             observed truly free cells labelled empty, over all observed
                              truly free cells
``false_free_rate``           cells labelled empty that are truly occupied or unreachable
                              (the collision risk), over all cells labelled empty
``emptiness_behind_walls``    cells labelled empty that are truly unreachable, over all
                              cells labelled empty
``leaks``                     truly unreachable cells labelled empty that connect, through
                              cells labelled empty (8-connected, as a planner moves), to a
                              truly free cell labelled empty: a broken wall one could drive
                              through (a count of cells)
``wall_placement_error_m``    mean distance from each observed truly occupied cell to the
                              nearest cell labelled occupied, metres
``cross_entropy_bits``        mean -log2 of the probability the map gives the truth, P(Oc)
                              for truly occupied and 1 - P(Oc) for truly free observed
                              cells (P clipped to [1e-6, 1 - 1e-6]), bits per cell
============================  ===============================================================

A ratio with nothing to count (no cell labelled occupied, say) is reported as
``None``, and so is the wall-placement error when the map has no occupied cell.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba
import numpy as np
import numpy.typing as npt

from sonarmap.decision import Label
from sonarmap.errors import InputError
from sonarmap.truth import TruthLabel

FREE, OCCUPIED, UNREACHABLE = TruthLabel.FREE, TruthLabel.OCCUPIED, TruthLabel.UNREACHABLE
BoolGrid = npt.NDArray[np.bool_]

METRICS = ("occupied_precision", "occupied_recall", "free_coverage", "false_free_rate",
           "emptiness_behind_walls", "leaks", "wall_placement_error_m", "cross_entropy_bits")
HIGHER_IS_BETTER = {"occupied_precision", "occupied_recall", "free_coverage"}


@dataclass(frozen=True)
class Raster:
    """Cells of a grid with its geometry: row 0 is the lowest y (see :mod:`sonarmap.grid`)."""

    cells: npt.NDArray[np.generic]
    resolution_m: float
    origin_x_m: float
    origin_y_m: float


def truth_on_map_grid(truth: Raster, map_like: Raster, outside: int = UNREACHABLE
                      ) -> npt.NDArray[np.int8]:
    """The truth's cells on the map's grid; cells beyond the truth get ``outside``."""
    if not math.isclose(truth.resolution_m, map_like.resolution_m, rel_tol=1e-9):
        raise InputError(f"the truth's cells are {truth.resolution_m:g} m and the map's "
                         f"{map_like.resolution_m:g} m: fuse with grid.resolution_m="
                         f"{truth.resolution_m:g}")
    res = map_like.resolution_m
    shift_x = (map_like.origin_x_m - truth.origin_x_m) / res
    shift_y = (map_like.origin_y_m - truth.origin_y_m) / res
    if abs(shift_x - round(shift_x)) > 1e-6 or abs(shift_y - round(shift_y)) > 1e-6:
        raise InputError("the map's and the truth's cells do not line up (their corners are not a "
                         "whole number of cells apart)")
    di, dj = round(shift_x), round(shift_y)
    height, width = map_like.cells.shape
    out = np.full((height, width), outside, dtype=np.int8)
    t_height, t_width = truth.cells.shape
    j0, j1 = max(0, -dj), min(height, t_height - dj)
    i0, i1 = max(0, -di), min(width, t_width - di)
    if not (j0 < j1 and i0 < i1):
        raise InputError("the map and the truth do not overlap: are they of the same world?")
    out[j0:j1, i0:i1] = truth.cells[j0 + dj:j1 + dj, i0 + di:i1 + di]
    return out


def within_one_cell(mask: BoolGrid) -> BoolGrid:
    """Cells in the 8-neighbourhood of (or in) a True cell."""
    grown = mask.copy()
    padded = np.pad(mask, 1)
    height, width = mask.shape
    for dj in (-1, 0, 1):
        for di in (-1, 0, 1):
            grown |= padded[1 + dj:1 + dj + height, 1 + di:1 + di + width]
    return grown


@numba.njit(cache=True, nogil=True)
def _flood(reached, passable):  # type: ignore[no-untyped-def]
    """Grow ``reached`` through 8-connected ``passable`` cells, in place (depth-first)."""
    height, width = passable.shape
    stack = np.empty((height * width, 2), dtype=np.int64)
    top = 0
    for j in range(height):
        for i in range(width):
            if reached[j, i]:
                stack[top, 0], stack[top, 1] = j, i
                top += 1
    while top > 0:
        top -= 1
        j, i = stack[top, 0], stack[top, 1]
        for nj in range(max(j - 1, 0), min(j + 2, height)):
            for ni in range(max(i - 1, 0), min(i + 2, width)):
                if passable[nj, ni] and not reached[nj, ni]:
                    reached[nj, ni] = True
                    stack[top, 0], stack[top, 1] = nj, ni
                    top += 1


def connected_to(seeds: BoolGrid, passable: BoolGrid) -> BoolGrid:
    """Cells of ``passable`` 8-connected through ``passable`` to a seed."""
    reached = seeds & passable
    _flood(reached, passable)
    return reached


_FAR = 1e20  # "no target": squared distances stay exact far below it


@numba.njit(cache=True, nogil=True)
def _lower_envelope(f, out, v, z):  # type: ignore[no-untyped-def]
    """out[q] = min_p (q - p)² + f[p]: the parabola envelope of Felzenszwalb and Huttenlocher."""
    k = 0
    v[0] = 0
    z[0], z[1] = -np.inf, np.inf
    for q in range(1, f.size):
        s = ((f[q] + q * q) - (f[v[k]] + v[k] * v[k])) / (2.0 * q - 2.0 * v[k])
        while s <= z[k]:
            k -= 1
            s = ((f[q] + q * q) - (f[v[k]] + v[k] * v[k])) / (2.0 * q - 2.0 * v[k])
        k += 1
        v[k], z[k], z[k + 1] = q, s, np.inf
    k = 0
    for q in range(f.size):
        while z[k + 1] < q:
            k += 1
        out[q] = (q - v[k]) ** 2 + f[v[k]]


@numba.njit(cache=True, nogil=True)
def _squared_distances(targets):  # type: ignore[no-untyped-def]
    """Squared distance, in cells, from every cell to the nearest True one (exact, O(cells))."""
    height, width = targets.shape
    grid = np.where(targets, 0.0, _FAR)
    longest = max(height, width)
    line, out = np.empty(longest), np.empty(longest)
    v, z = np.empty(longest, dtype=np.int64), np.empty(longest + 1)
    for i in range(width):  # columns, then rows: the transform is separable
        line[:height] = grid[:, i]
        _lower_envelope(line[:height], out[:height], v, z)
        grid[:, i] = out[:height]
    for j in range(height):
        line[:width] = grid[j]
        _lower_envelope(line[:width], out[:width], v, z)
        grid[j] = out[:width]
    return grid


def nearest_distance_m(points: BoolGrid, targets: BoolGrid, resolution_m: float
                       ) -> npt.NDArray[np.float64]:
    """For each True cell of ``points`` (in row-major order), the distance to the nearest target."""
    if not targets.any():
        return np.full(int(np.count_nonzero(points)), np.inf)
    squared: npt.NDArray[np.float64] = _squared_distances(targets)[points]
    return np.sqrt(squared) * resolution_m


def _ratio(part: int, whole: int) -> float | None:
    return part / whole if whole else None


def score(labels: Raster, occupancy: npt.NDArray[np.floating], truth: Raster,
          visible: Raster | None = None) -> dict[str, float | int | None]:
    """Every metric of the module docstring, for one fused map.

    ``visible``, the truth's visibility mask, defines the observed cells when given.
    """
    truth_cells = truth_on_map_grid(truth, labels)
    occupied, empty = labels.cells == Label.OCCUPIED, labels.cells == Label.EMPTY
    true_occ, true_free = truth_cells == OCCUPIED, truth_cells == FREE
    true_unreachable = truth_cells == UNREACHABLE
    observed = (occupancy != 0.5 if visible is None
                else truth_on_map_grid(visible, labels, outside=0).astype(bool))
    seen_walls = true_occ & within_one_cell(observed)
    found = within_one_cell(occupied)
    behind = empty & true_unreachable
    leaks = behind & connected_to(empty & true_free, empty)
    distances = nearest_distance_m(seen_walls, occupied, labels.resolution_m)
    judged = observed & (true_occ | true_free)
    p = np.clip(occupancy[judged], 1e-6, 1 - 1e-6)
    likelihood = np.where(true_occ[judged], p, 1.0 - p)
    return {
        "occupied_precision": _ratio(int(np.count_nonzero(occupied & within_one_cell(true_occ))),
                                     int(np.count_nonzero(occupied))),
        "occupied_recall": _ratio(int(np.count_nonzero(seen_walls & found)),
                                  int(np.count_nonzero(seen_walls))),
        "free_coverage": _ratio(int(np.count_nonzero(observed & true_free & empty)),
                                int(np.count_nonzero(observed & true_free))),
        "false_free_rate": _ratio(int(np.count_nonzero(empty & ~true_free)),
                                  int(np.count_nonzero(empty))),
        "emptiness_behind_walls": _ratio(int(np.count_nonzero(behind)), int(np.count_nonzero(empty))),
        "leaks": int(np.count_nonzero(leaks)),
        "wall_placement_error_m": (float(distances.mean())
                                   if len(distances) and np.isfinite(distances).all() else None),
        "cross_entropy_bits": float(-np.log2(likelihood).mean()) if likelihood.size else None,
    }

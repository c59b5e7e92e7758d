"""The gap of a beam: the cells a reading gives no evidence, found per row so the walker skips them.

With the confined safety circle (§4 and beyond), emptiness ends at min(R, M) - ε and
occupancy starts at R - ε: the cells whose centres lie between the two circles get
f_E = f_O = 0, so their evidence is the integrator's evidence of (0, 0) whatever their
bearing.  On the reference workload two thirds of a beam's cells lie there.  The walker
computes the geometry and evidence of the other cells only (in one flat run, as
before).  Where that evidence of (0, 0) leaves a cell as it is (both integrators,
``Integrator.zero_evidence_is_identity``) and no decay is on, it then updates only the cells
outside the gap, straight from the flat run, and leaves the gap alone; else (decay moves
every cell of the beam) it lays the evidence out row by row with the gap's constant in
between (:func:`place_row_evidence`), so the update sees every cell of the beam as before.

A row of the beam meets the gap in at most two runs of cells, described by four cuts
c0 <= c1 <= c2 <= c3 (offsets into the row's n cells): cells [c0, c1) and [c2, c3) are
in the gap, [0, c0), [c1, c2) and [c3, n) are not.  The cuts are conservative: a cell
is put in the gap only if its squared distance lies beyond the empty region's end and
within R - ε by a relative margin (:data:`MARGIN`) far wider than any rounding of the cuts, so
a cell on the empty region's edge keeps the walker's own exact float64 decision.  At R - ε the
walker's own decision is float32's, O_r from (δ - R)/ε rounded to about 1e-7, wider than the
margin: a cell in the gap less than about 1e-7 of R - ε inside it would get O_r <= 2.4e-7 if
computed (a scan of such cells found some), and gets 0, far below the tests' tolerance.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba.extending import register_jitable

MARGIN = 1e-9
"""Relative margin on squared distances: rounding of the cuts' arithmetic is below 1e-15."""

LANES = 8
"""Cells per SIMD vector of the walker's loops (8 float64 in AVX-512, 8 float32 in AVX): the
geometry of each run of cells and the evidence of each beam are computed for a whole number
of vectors, into padding at the end of the work array, so no loop ends in scalar iterations
(at 0.1 m a row has about 20 cells: its last few, one at a time, cost as much as the rest); the
loops over a beam's rows (:func:`sonarmap.sector.sector_spans`, :func:`sonarmap.sweep.row_setup`)
likewise run a whole number of vectors of rows."""


PLACED_GAP_CELLS_PER_ROW = 24.0
"""Skip a beam's gap, its evidence then placed for the update, only if the gap holds at least this
many cells per row of the beam: cutting a row and placing its evidence costs about as much as the
geometry and evidence of 24 cells (measured on the reference workload: at 0.1 m, with about 14 gap
cells a row, skipping the gap of every beam made the walker 1.25x slower; at 0.02 m, about 70,
1.67x faster; with the cuts cut one row at a time, not measured again since they are vectorised)."""

LEFT_GAP_CELLS_PER_ROW = 4.0
"""The same where the gap's cells are left alone (no placement, no update), which costs less:
cutting a row (its cuts computed for all rows in one vectorised loop) and its three runs cost
about the geometry, evidence and update of 4 cells.  (Measured on the reference workload, the
default model, same process, against main's kernel: 1.29x at 0.1 m with 4, 1.25x with 0, 1.27x
with 8, 1.23x with 12; at 0.05 m and 0.02 m 1.45-1.50x whichever.)"""


@register_jitable
def gap_pays(empty_end_m: float, gap_end_m: float, beam_width_rad: float, resolution_m: float,
             rows: int, cells_per_row: float) -> bool:
    """Whether the gap between the circles of radius ``empty_end_m`` and ``gap_end_m`` holds
    enough cells (its area over Δ², with ω) for skipping it to pay: at least ``cells_per_row``
    (:data:`PLACED_GAP_CELLS_PER_ROW`, :data:`LEFT_GAP_CELLS_PER_ROW`) a row of the beam."""
    if gap_end_m <= 0.0 or gap_end_m <= empty_end_m:
        return False
    inner = max(empty_end_m, 0.0)
    cells = 0.5 * beam_width_rad * (gap_end_m * gap_end_m - inner * inner) / (resolution_m * resolution_m)
    return cells >= cells_per_row * rows


@register_jitable(inline='always')
def padded_count(cells: int) -> int:
    """``cells`` (>= 0) rounded up to a whole number of :data:`LANES` (a power of two: a mask,
    where ``//`` on signed integers costs a correction for negative ones)."""
    return (cells + LANES - 1) & -LANES


@register_jitable
def disk_run(x0: float, dy: float, resolution_m: float, n: int, radius_sq: float
             ) -> tuple[int, int]:
    """Offsets [a, b) of the row's cells x0 + t·Δ (t < n, at height dy) with x² + dy² <= radius_sq.

    An empty run is returned as a = b (anywhere in [0, n]).  Free of branches (selects), so
    that a loop over rows vectorises.
    """
    room = radius_sq - dy * dy
    half = math.sqrt(max(room, 0.0))
    a = max(math.ceil((-half - x0) / resolution_m), 0)
    b = min(math.floor((half - x0) / resolution_m) + 1, n)
    hit = (room >= 0.0) & (a < b)
    return (a if hit else 0), (b if hit else 0)


@register_jitable
def gap_cuts(x0: float, dy: float, resolution_m: float, n: int, empty_end_m: float,
             gap_end_m: float) -> tuple[int, int, int, int]:
    """The cuts (c0, c1, c2, c3) of the gap between the circles of radius ``empty_end_m``
    and ``gap_end_m`` in one row (see the module's docstring); (n, n, n, n) if none.

    Free of branches, as :func:`disk_run`: a row the gap misses is the run [n, n), a row the
    empty region misses has its run at the gap's end, and either way the cuts' min and max
    then give the cases' own answers.
    """
    ia, ib = disk_run(x0, dy, resolution_m, n, gap_end_m * gap_end_m * (1.0 - MARGIN))
    missed = (gap_end_m <= 0.0) | (gap_end_m <= empty_end_m) | (ia == ib)
    ia, ib = (n if missed else ia), (n if missed else ib)
    # no cell can be in the empty region if it ends before the transducer
    ea, eb = disk_run(x0, dy, resolution_m, n, empty_end_m * empty_end_m * (1.0 + MARGIN))
    outside = (empty_end_m < 0.0) | (ea == eb)
    ea, eb = (ib if outside else ea), (ib if outside else eb)
    c1 = min(max(ea, ia), ib)
    c2 = min(max(eb, c1), ib)
    return ia, c1, c2, ib


@register_jitable(inline='always')
def place_row_evidence(work: Any, sources: tuple[int, int], targets: tuple[int, int], p: int,
                       q: int, n: int, cuts: Any, j: int, gap_evidence: tuple[Any, Any]) -> int:
    """Lay one row's evidence out in row order: its cells outside the gap from the flat run
    at ``p`` of rows ``sources``, the gap's constant inside, into rows ``targets`` at ``q``;
    ``cuts[0:4, j]`` are the row's cuts.  Returns the flat run's offset after the row.

    Indexed with unsigned integers, not through views (whose reference counts, atomic
    operations, the compiler keeps in these loops): numba then knows no index is negative.
    """
    c0, c1, c2, c3 = cuts[0, j], cuts[1, j], cuts[2, j], cuts[3, j]
    bounds = (0, c0, c1, c2, c3, n)
    for piece in range(5):  # outside, gap, outside, gap, outside
        cells = bounds[piece + 1] - bounds[piece]
        padded = padded_count(cells)
        to, start = np.uint64(q), np.uint64(p)
        for layer in range(2):
            # each a whole number of vectors long; the next piece overwrites the excess
            target = targets[layer]
            if piece % 2 == 1:
                value = gap_evidence[layer]
                for t in range(padded):
                    work[target, to + np.uint64(t)] = value
            else:
                source = sources[layer]
                for t in range(padded):
                    work[target, to + np.uint64(t)] = work[source, start + np.uint64(t)]
        q += cells
        if piece % 2 == 0:
            p += cells
    return p

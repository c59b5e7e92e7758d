"""The cone walker on several cores: each block of readings in two phases, split by readings, then by rows.

``fuse --jobs N`` cuts a kernel call's readings into blocks, and each block into N
*shares* of consecutive readings.  Phase 1 (:func:`build_phases`' ``fill``): each
thread computes, for the readings of its own share, everything that does not touch
the state, the beams' cells and their evidence in row order (the serial walker's
:func:`sonarmap.sweep.beam_pieces` ``beam_evidence``), into a buffer of its own.
Phase 2 (``apply``), once every share of the block is in: each thread integrates the
buffered evidence of *all* the block's readings, in reading order, into the rows of
its own band of the grid only, each cell decayed just before its update
(``update_row``, the serial walker's too).  Every cell thus gets exactly the float32
updates one job makes, in the same order, so the map is the same bit for bit for
every integrator, decay and addition included; phase 1 is split by readings, phase 2
by rows, and no reading's setup is repeated.

The phases overlap by blocks: a thread applies block b to its band, then fills its
share of block b + 1 into the other of two buffers; one join per block.  The shares
are cut where an upper bound on their cells (:func:`sonarmap.sweep.max_sector_cells`)
balances, and a share holds about :data:`SHARE_CELLS` of them, so the buffers take
(2 buffers x N shares x (that + one beam's)) x 8 bytes whatever the resolution and the
log's length: at 0.02 m a beam has up to about 33,000 cells, at 0.1 m about 1,300.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
import numpy.typing as npt

from sonarmap.config import BeamModelName, IntegratorName
from sonarmap.gap import LANES
from sonarmap.sweep import _FASTMATH, beam_pieces, cached_kernel, max_sector_cells, reach_m
from sonarmap.vecmath import prefer_widest_vectors

SHARE_CELLS = 1 << 18
"""About how many cells one thread's share of a block holds (2 MiB of evidence, a core's L2)."""

ROW = 4
"""Columns of a share's row table: first column, offset in the window, cells, offset in the buffer."""

Phase = Callable[..., int]


@functools.cache
def build_phases(model: BeamModelName, method: IntegratorName, safety_circle: bool = False
                 ) -> tuple[Phase, Phase]:
    """The compiled phases (fill, apply) for one beam model, integrator and safety circle.

    Each takes the arguments of :func:`sonarmap.sweep.build_sweep`'s kernel, then its own.
    ``fill(..., first, stop, work, spans, cuts, out, row_table, table)`` computes the evidence
    of readings first <= k < stop into ``out`` (2 x cells, float32), their rows into
    ``row_table`` (:data:`ROW` columns) and (j0, j1, first row's entry) into table[k]; it
    marks ``touched``, leaves ``state`` alone and returns the cell updates it prepared.
    Its rows are row_lo <= j < row_hi (the fusion's); ``work``, ``spans`` and ``cuts`` are
    the thread's scratch.  ``apply(..., edges, table, row_tables, outs)`` integrates the
    readings edges[t] <= k < edges[t + 1] from outs[t] and row_tables[t], t = 0, 1, ...,
    in that order, into the rows row_lo <= j < row_hi of ``state`` (a band).
    """
    beam_evidence, update_row = beam_pieces(model, method, safety_circle)

    def fill(state, origin_x_m, origin_y_m, resolution_m, sensor_x_m, sensor_y_m,  # type: ignore[no-untyped-def]
             sensor_yaw_rad, range_m, empty_weight, occ_weight, robot_x_m, robot_y_m,
             safe_radius_m, beam_width_rad, max_error_m, max_confidence, decay_amplitude,
             decay_inv_two_sigma_sq, confine_to_safety_circle, row_lo, row_hi, row_offset,
             col_offset, height, width, touched, tile_shift, first, stop, work, spans, cuts, out,
             row_table, table):
        prefer_widest_vectors()  # type: ignore[call-arg]
        sensor = (math.cos(0.5 * beam_width_rad), math.sin(0.5 * beam_width_rad), beam_width_rad,
                  max_error_m, max_confidence, confine_to_safety_circle)
        grid = (origin_x_m, origin_y_m, resolution_m, width, height, row_lo, row_hi, tile_shift,
                row_offset, col_offset, state.shape[1], state.shape[2])
        cells, row = 0, 0
        for k in range(first, stop):
            j0, j1, count = beam_evidence(
                work, out, cells, spans, cuts, touched,
                (sensor_x_m[k], sensor_y_m[k], sensor_yaw_rad[k], range_m[k], empty_weight[k],
                 occ_weight[k], safe_radius_m[k]), sensor, grid)
            table[k, 0], table[k, 1], table[k, 2] = j0, j1, row
            for j in range(j0, j1 + 1):
                n = max(spans[1, j] - spans[0, j] + 1, 0)
                row_table[row, 0], row_table[row, 1] = spans[0, j], spans[2, j]
                row_table[row, 2], row_table[row, 3] = n, cells
                cells += n
                row += 1
        return cells

    def apply(state, origin_x_m, origin_y_m, resolution_m, sensor_x_m, sensor_y_m,  # type: ignore[no-untyped-def]
              sensor_yaw_rad, range_m, empty_weight, occ_weight, robot_x_m, robot_y_m,
              safe_radius_m, beam_width_rad, max_error_m, max_confidence, decay_amplitude,
              decay_inv_two_sigma_sq, confine_to_safety_circle, row_lo, row_hi, row_offset,
              col_offset, height, width, touched, tile_shift, edges, table, row_tables, outs):
        prefer_widest_vectors()  # type: ignore[call-arg]
        grid = (origin_x_m, origin_y_m, resolution_m)
        decay = (decay_amplitude, decay_inv_two_sigma_sq)
        flat = state.reshape(state.shape[0], 1, state.shape[1] * state.shape[2])  # a view: C-contiguous
        for t in range(edges.size - 1):
            out, rows = outs[t], row_tables[t]
            for k in range(edges[t], edges[t + 1]):
                j0, j1, row = table[k, 0], table[k, 1], table[k, 2]
                for j in range(max(j0, row_lo), min(j1, row_hi - 1) + 1):
                    at = row + j - j0
                    update_row(flat, out, rows[at, 3], rows[at, 1], rows[at, 2], rows[at, 0], j,
                               robot_x_m[k], robot_y_m[k], grid, decay)
        return 0

    compile_phase = cached_kernel(nogil=True, error_model="numpy", fastmath=_FASTMATH)
    return compile_phase(fill), compile_phase(apply)


@cached_kernel(nogil=True, error_model="numpy")
def plan_shares(range_m: Any, occ_weight: Any, max_error_m: float, beam_width_rad: float,
                resolution_m: float, window_rows: int, window_cols: int, share_cells: int,
                threads: int) -> tuple[Any, int, int, int]:
    """The readings' shares: blocks of ``threads`` shares of consecutive readings with about
    equal bounds on their cells, each about ``share_cells`` (at least one block).

    Returns (edges, cells, rows, scratch): share s holds readings edges[s] <= k < edges[s + 1];
    ``cells`` and ``rows`` bound any share's evidence (with the padding of
    :func:`sonarmap.sweep.beam_pieces`) and rows, ``scratch`` any one beam's cells with it.
    A beam's cells are at most :func:`sonarmap.sweep.max_sector_cells` and the window's, its
    rows at most the window's and those of a diameter, 2 r_max / Δ + 1.
    """
    count = range_m.size
    bound = np.empty(count, dtype=np.int64)
    rows = np.empty(count, dtype=np.int64)
    total, scratch = 0, LANES
    for k in range(count):
        r_max = max(0.0, reach_m(range_m[k], max_error_m, occ_weight[k]))
        bound[k] = min(max_sector_cells(r_max, beam_width_rad, resolution_m),
                       window_rows * window_cols) + LANES
        rows[k] = min(int(2.0 * r_max / resolution_m) + 2, window_rows)
        total += bound[k]
        scratch = max(scratch, bound[k])
    shares = threads * max(1, -(-total // (share_cells * threads)))
    edges = np.full(shares + 1, count, dtype=np.int64)
    edges[0] = 0
    done, share, cells, most_cells, share_rows, most_rows = 0, 1, 0, 0, 0, 0
    for k in range(count):
        done += bound[k]
        cells += bound[k]
        share_rows += rows[k]
        if share < shares and done * shares >= share * total:  # share s ends at s/shares of the total
            edges[share] = k + 1
            share += 1
            most_cells, most_rows = max(most_cells, cells), max(most_rows, share_rows)
            cells, share_rows = 0, 0
    return edges, max(most_cells, cells), max(most_rows, share_rows, 1), scratch


KernelArguments = Callable[[tuple[int, int], npt.NDArray[np.uint8]], tuple[Any, ...]]
"""The serial kernel's arguments for a call, given its row band and its ``touched``."""


class TwoPhases:
    """Runs kernel calls on ``threads`` threads in two phases per block (see the module's
    docstring), this thread and ``pool``'s, with buffers kept from call to call."""

    def __init__(self, model: BeamModelName, method: IntegratorName, safety_circle: bool,
                 threads: int, pool: ThreadPoolExecutor) -> None:
        self.fill, self.apply = build_phases(model, method, safety_circle)
        self.threads, self.pool = threads, pool
        self.outs = np.zeros((2, threads, 2, 0), dtype=np.float32)
        self.row_tables = np.zeros((2, threads, 0, ROW), dtype=np.int64)
        self.work = np.zeros((threads, 7, 0), dtype=np.float32)
        self.spans = np.zeros((threads, 3, 0), dtype=np.int64)
        self.cuts = np.zeros((threads, 0, 4), dtype=np.int64)

    def run(self, arguments: KernelArguments, range_m: npt.NDArray[np.float64],
            occ_weight: npt.NDArray[np.float64], sensor: tuple[float, float, float],
            window: tuple[int, int], height: int, rows: tuple[int, int],
            bands: list[tuple[int, int]], flags: list[npt.NDArray[np.uint8]]) -> int:
        """Integrate a kernel call's readings (their ``range_m`` and ``occ_weight`` among
        ``arguments``); ``sensor`` is (ω, ε, Δ), ``window`` the window's (rows, columns),
        ``height`` the grid's; phase 1 takes the fusion's ``rows``, phase 2 splits them into
        ``bands`` (at most one a thread); thread t marks ``flags[t]``.  Returns the cell updates."""
        edges, cells, row_count, scratch = plan_shares(range_m, occ_weight, sensor[1], sensor[0],
                                                       sensor[2], *window, SHARE_CELLS, self.threads)
        self._reserve(cells, row_count, scratch, height)
        table = np.empty((range_m.size, 3), dtype=np.int64)
        blocks = (edges.size - 1) // self.threads
        fills = [arguments(rows, flagged) for flagged in flags]
        applies = [arguments(band, flags[0]) for band in bands]  # apply marks no tile

        def step(thread: int, block: int) -> int:
            if block > 0 and thread < len(applies):
                before = (block - 1) % 2
                self.apply(*applies[thread], edges[(block - 1) * self.threads:block * self.threads + 1],
                           table, self.row_tables[before], self.outs[before])
            if block == blocks:
                return 0
            share = block * self.threads + thread
            return int(self.fill(*fills[thread], edges[share], edges[share + 1], self.work[thread],
                                 self.spans[thread], self.cuts[thread], self.outs[block % 2, thread],
                                 self.row_tables[block % 2, thread], table))

        done = 0
        for block in range(blocks + 1):  # block b's phase 2 and block b + 1's phase 1 at once
            others = [self.pool.submit(step, thread, block) for thread in range(1, self.threads)]
            done += step(0, block) + sum(other.result() for other in others)
        return done

    def _reserve(self, cells: int, rows: int, scratch: int, height: int) -> None:
        """Grow the buffers to hold ``cells`` and ``rows`` a share, the scratch ``scratch``
        cells and ``height`` rows (zeros: see :func:`sonarmap.sweep.build_sweep`)."""
        threads = self.threads
        if self.outs.shape[3] < cells:
            self.outs = np.zeros((2, threads, 2, cells), dtype=np.float32)
        if self.row_tables.shape[2] < rows:
            self.row_tables = np.zeros((2, threads, rows, ROW), dtype=np.int64)
        if self.work.shape[2] < scratch:
            self.work = np.zeros((threads, 7, scratch), dtype=np.float32)
        if self.spans.shape[2] < height:
            self.spans = np.zeros((threads, 3, height), dtype=np.int64)
            self.cuts = np.zeros((threads, height, 4), dtype=np.int64)


__all__ = ["SHARE_CELLS", "TwoPhases", "build_phases", "plan_shares"]

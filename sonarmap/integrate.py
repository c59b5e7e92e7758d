"""Running the cone walker over the beams: in order, and on several cores at once.

The kernel (:func:`sonarmap.sweep.build_sweep`) takes one beam width ω per call,
so the beams are cut into calls at every change of ω, keeping their order.  With
``jobs`` > 1 every call is split by *rows of the grid*: each thread runs the kernel
over all the call's beams but updates only its own band of rows.  A cell's
updates (and its decay, which comes just before each of them) then happen in
exactly the order one thread would make them, and the kernel computes every
cell from the whole grid's geometry whatever its band, so the result is
identical bit for bit to one job's, for every integrator, with or without decay.
The cost is that each thread walks every beam's rows outside its band too; the
bands are cut where the beams' cells (estimated from their extent) balance.
The kernel releases the GIL (``nogil``), so threads run in parallel.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import ThreadPoolExecutor
from typing import Protocol

import numpy as np

from sonarmap.batch import BeamBatch, BeamChunk
from sonarmap.config import Config
from sonarmap.decay import decay_parameters
from sonarmap.grid import GridGeometry
from sonarmap.integrators import State
from sonarmap.sweep import build_sweep

KERNEL_CALL = 20_000
"""Readings a kernel call takes at most (the progress bar moves between calls)."""


def kernel_constants(config: Config, beam_width_rad: float | None = None,
                     rows: tuple[int, int] = (0, 2**62)) -> tuple[float, ...]:
    """The kernel's trailing scalar arguments (see :func:`sonarmap.sweep.build_sweep`).

    The beam width ω is the configured one unless given (a log may state its own);
    ``rows`` is the band of grid rows to update, by default all of them.
    """
    amplitude, inv_two_sigma_sq = decay_parameters(config.decay)
    width = config.sensors.beam_width_rad if beam_width_rad is None else beam_width_rad
    return (width, config.sensors.max_error_m,
            config.integrator.max_confidence, amplitude, inv_two_sigma_sq,
            float(config.safety_circle.confine), *rows)


def row_bands(batch: BeamBatch, grid: GridGeometry, max_error_m: float, jobs: int,
              rows: tuple[int, int] | None = None) -> list[tuple[int, int]]:
    """At most ``jobs`` bands of rows [lo, hi) covering ``rows`` (the grid), with about equal work.

    A beam's cells are estimated as its sector's area spread evenly over the rows
    its circle of radius R + ε spans; only the balance depends on this estimate.
    """
    height, res = grid.height, grid.resolution_m
    lo, hi = (0, height) if rows is None else rows
    if jobs <= 1 or hi - lo < 2 or len(batch) == 0:
        return [(lo, hi)]
    reach = batch.range_m + max_error_m
    first = np.clip(np.floor((batch.sensor_y_m - reach - grid.origin_y_m) / res), 0, height - 1)
    last = np.clip(np.floor((batch.sensor_y_m + reach - grid.origin_y_m) / res), 0, height - 1)
    first, last = first.astype(np.int64), last.astype(np.int64)
    per_row = reach * reach / (last - first + 1)  # ∝ area / rows
    density = np.zeros(height + 1)
    np.add.at(density, first, per_row)
    np.add.at(density, last + 1, -per_row)
    row_work = np.cumsum(density[:height])[lo:hi]
    done = np.cumsum(row_work)  # work in rows lo..j
    cuts = lo + np.searchsorted(done, done[-1] * np.arange(1, jobs) / jobs, side="right")
    edges = np.unique(np.concatenate([[lo], cuts, [hi]]))
    return [(int(lo), int(hi)) for lo, hi in zip(edges[:-1], edges[1:], strict=True) if hi > lo]


class Fusing(Protocol):
    """What :func:`sonarmap.fuse.fuse_sources` runs the kernel through: one process's
    :class:`Integration`, or a cluster's (:class:`sonarmap.cluster.ClusterIntegration`)."""

    cells: int  # cell updates made
    kernel_s: float
    compile_s: float

    def integrate(self, chunk: BeamChunk) -> None:
        """Fuse the beams of ``chunk``, after those of the chunks before it."""

    def finish(self) -> State:
        """The fused state, once every chunk is in."""

    def close(self) -> None:
        """Release what the fusion holds (also after a failure)."""


class Integration:
    """Fuses chunks of beams into ``state``, in order, keeping the kernel's time and counts.

    ``rows`` = (lo, hi) updates only the rows lo <= j < hi, exactly as they are in
    a fusion of the whole grid (one band of :mod:`sonarmap.cluster`'s); the others
    stay as they are.
    """

    def __init__(self, state: State, grid: GridGeometry, config: Config, jobs: int = 1,
                 rows: tuple[int, int] | None = None) -> None:
        self.state, self.grid, self.config = state, grid, config
        self.jobs = max(1, jobs)
        self.rows = rows
        self.place = (grid.origin_x_m, grid.origin_y_m, grid.resolution_m)
        self.sweep = build_sweep(config.beam.model, config.integrator.method,
                                 config.safety_circle.enabled)
        self.pool = ThreadPoolExecutor(self.jobs) if self.jobs > 1 else None
        self.cells = 0
        self.kernel_s = 0.0
        started = time.perf_counter()
        empty = np.empty(0)
        self._run(BeamBatch(*[empty] * len(BeamBatch.__dataclass_fields__)), None,
                  (0, grid.height))  # compiles, or loads from numba's cache
        self.compile_s = time.perf_counter() - started

    def _run(self, part: BeamBatch, beam_width_rad: float | None, rows: tuple[int, int]) -> int:
        arrays = (getattr(part, name) for name in BeamBatch.__dataclass_fields__)
        return int(self.sweep(self.state, *self.place, *arrays,
                              *kernel_constants(self.config, beam_width_rad, rows)))

    def integrate(self, chunk: BeamChunk) -> None:
        """Fuse the beams of ``chunk``, in order."""
        batch, widths, total = chunk.batch, chunk.beam_width_rad, len(chunk.batch)
        starts = np.union1d(np.flatnonzero(np.diff(widths)) + 1, np.arange(0, total, KERNEL_CALL))
        for start, stop in zip(starts, [*starts[1:], total][:starts.size], strict=True):
            began = time.perf_counter()
            self.cells += self._call(batch[start:stop], float(widths[start]))
            self.kernel_s += time.perf_counter() - began

    def _call(self, part: BeamBatch, beam_width_rad: float) -> int:
        bands = row_bands(part, self.grid, self.config.sensors.max_error_m, self.jobs, self.rows)
        if self.pool is None or len(bands) == 1:
            return self._run(part, beam_width_rad, bands[0])
        return sum(self.pool.map(lambda rows: self._run(part, beam_width_rad, rows), bands))

    def finish(self) -> State:
        return self.state

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown()


def default_jobs() -> int:
    """The cores this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return os.cpu_count() or 1


__all__ = ["KERNEL_CALL", "Fusing", "Integration", "default_jobs", "kernel_constants", "row_bands"]

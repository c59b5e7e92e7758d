"""Running the cone walker over the beams: in order, and on several cores at once.

The kernel (:func:`sonarmap.sweep.build_sweep`) takes one beam width ω per call,
so the beams are cut into calls at every change of ω, keeping their order.  With
``jobs`` > 1 every call is split by *rows of the grid*: each thread runs the kernel
over all the call's beams but updates only its own band of rows.  A cell's
updates (and its decay, which comes just before each of them) then happen in
exactly the order one thread would make them, and the kernel computes every
cell from the whole grid's geometry whatever its band, so the result is
identical bit for bit to one job's, for every integrator, with or without decay.
The cost is that each thread repeats the setup (its direction, its rows' extent) of
every beam that reaches its band, though it walks only the rows of its own band; a
beam whose sector's rows miss the band is skipped by the kernel itself, after its
direction and before the rest of its setup.  The bands are cut where the
beams' cells (estimated from each sector's shape, :func:`row_work`) balance.
The kernel releases the GIL (``nogil``), so threads run in parallel; this thread
runs the first band and a pool the others.

The state is tiled (:mod:`sonarmap.tiles`).  Each kernel call gets a dense window
of it: the tiles covering the call's beams (their circles' boxes, a cell wider),
assembled with absent tiles at the initial value; the kernel computes every cell
from the whole grid's origin and resolution and only indexes the window with
offsets, so the cells and their values are the dense grid's bit for bit.  The
kernel marks the tiles its scan-line spans reach (:func:`sonarmap.sector.sector_spans`);
exactly those go back into the state.  Should a span ever reach beyond the window
(it cannot, short of a bug in the boxes), the call is run again on a window that
holds it, from the unchanged tiles.  A call whose beams spread so far that the
window would exceed ``max_window_cells`` is split into consecutive runs of beams.
"""

from __future__ import annotations

import functools
import math
import os
import time
from concurrent.futures import ThreadPoolExecutor
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from sonarmap.batch import BeamBatch, BeamChunk
from sonarmap.config import Config
from sonarmap.decay import decay_parameters
from sonarmap.grid import GridGeometry
from sonarmap.integrators import State
from sonarmap.kernel_cache import cached_kernel
from sonarmap.sweep import build_sweep, reach_m
from sonarmap.tiles import TileBox, TiledState

KERNEL_CALL = 100_000
"""Readings a kernel call takes at most (a chunk of :data:`sonarmap.io.CHUNK_READINGS` is one
call per beam width).  Each call costs this thread about 0.3-0.6 ms outside the kernel (the
windows, the bands, the tiles stored: Python and numpy run from caches that the kernel's pass
over the call's beams has left cold).  200,000 room readings at 0.1 m, with calls of 20,000:
4.8 ms of one job's 357 ms, 11.2 ms with two jobs; with 100,000: 2.1 and 6.4 ms."""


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


def row_bands(batch: BeamBatch, grid: GridGeometry, max_error_m: float,
              beam_width_rad: float | npt.NDArray[np.float64], jobs: int,
              rows: tuple[int, int] | None = None) -> list[tuple[int, int]]:
    """At most ``jobs`` bands of rows [lo, hi) covering ``rows`` (the grid), with about equal work.

    The work is :func:`row_work`'s estimate, each cut at the row boundary nearest an equal
    share; only the balance depends on it, never a cell.  ``beam_width_rad`` is ω, one for
    all readings or one per reading.
    """
    lo, hi = (0, grid.height) if rows is None else rows
    if jobs <= 1 or hi - lo < 2 or len(batch) == 0:
        return [(lo, hi)]
    return cut_bands(row_work(batch, grid, max_error_m, beam_width_rad, (lo, hi)), lo, jobs)


def cut_bands(work: npt.NDArray[np.float64], lo: int, jobs: int) -> list[tuple[int, int]]:
    """At most ``jobs`` bands of rows covering rows lo <= j < lo + len(work), ``work[j - lo]``
    the work of row j, each cut at the row boundary nearest an equal share."""
    hi = lo + work.size
    done = np.cumsum(work)  # rows lo..j
    shares = done[-1] * np.arange(1, jobs) / jobs
    after = np.searchsorted(done, shares, side="right")  # done[after - 1] <= share < done[after]
    below = np.where(after > 0, done[np.maximum(after - 1, 0)], 0.0)
    above = done[np.minimum(after, done.size - 1)]
    cuts = lo + after + (above - shares < shares - below)
    edges = np.unique(np.concatenate([[lo], cuts, [hi]]))
    return [(int(lo), int(hi)) for lo, hi in zip(edges[:-1], edges[1:], strict=True) if hi > lo]


def row_work(batch: BeamBatch, grid: GridGeometry, max_error_m: float,
             beam_width_rad: float | npt.NDArray[np.float64], rows: tuple[int, int]
             ) -> npt.NDArray[np.float64]:
    """An estimate of the cells the beams have in each grid row lo <= j < hi (``rows``).

    A beam's cells, its sector's area ω r_max²/2 over Δ², go to the rows whose centres lie
    between the sector's lowest and highest y (its apex, edge ends and arc poles, as
    :func:`sonarmap.sector.sector_y_range`), in proportion to a tent: 0 at those extremes,
    highest at the middle one of the heights of the apex and the two edge ends.  That is
    the width profile of the triangle of those three points, which the sector is but for
    its thin arc cap: a beam along x puts its cells in the few rows of its width, at the
    apex's height; one along y puts them near its far end.
    """
    work: npt.NDArray[np.float64] = _spread_over_rows(
        batch.sensor_y_m, batch.sensor_yaw_rad, batch.range_m, batch.occ_weight, max_error_m,
        np.broadcast_to(np.asarray(beam_width_rad, dtype=np.float64), batch.range_m.shape),
        grid.origin_y_m, grid.resolution_m, *rows)
    return work


# fastmath: an estimate, which no cell depends on
@cached_kernel(nogil=True, error_model="numpy", fastmath=True)
def _spread_over_rows(sensor_y_m: Any, yaw_rad: Any, range_m: Any, occ_weight: Any, max_error_m: float,
                      beam_width_rad: Any, origin_y_m: float, resolution_m: float, lo: int, hi: int
                      ) -> Any:
    """:func:`row_work`'s sum.

    Each beam adds two linear pieces (rise, fall) to differences of a level and a slope
    per row: one loop, no array per beam (numpy's temporaries of a call's size cost more
    in page faults than the arithmetic: they are mapped afresh every call).
    """
    level, slope = np.zeros(hi - lo + 1), np.zeros(hi - lo + 1)
    per_m = 1.0 / resolution_m
    half, cos_half, sin_half = 0.0, 1.0, 0.0
    for k in range(range_m.size):
        r = max(0.0, reach_m(range_m[k], max_error_m, occ_weight[k]))
        if 0.5 * beam_width_rad[k] != half:  # the widths change seldom, if ever
            half = 0.5 * beam_width_rad[k]
            cos_half, sin_half = math.cos(half), math.sin(half)
        yaw = np.float32(yaw_rad[k])  # float32's sine and cosine: only the balance depends on them
        up, across = math.sin(yaw), math.cos(yaw)
        left = up * cos_half + across * sin_half  # the edges' y components
        right = up * cos_half - across * sin_half
        low = -r if -up >= cos_half else r * min(0.0, left, right)
        high = r if up >= cos_half else r * max(0.0, left, right)
        peak = min(max(r * max(min(left, right), min(max(left, right), 0.0)), low), high)
        # heights in rows from row 0's centre; the rows of centres in [low, high] as sector.centre_span
        base = (sensor_y_m[k] - origin_y_m) * per_m - 0.5
        low, high, peak = base + low * per_m, base + high * per_m, base + peak * per_m
        first, last = math.ceil(low), math.floor(high)
        if first > last:
            continue
        top = min(max(math.floor(peak), first - 1), last)  # rows first..top rise, top+1..last fall
        rise, fall = 1.0 / max(peak - low, 1e-9), 1.0 / max(high - peak, 1e-9)
        tent = ((top - first + 1) * (0.5 * (first + top) - low) * rise
                + (last - top) * (high - 0.5 * (top + 1 + last)) * fall)  # its sum over the rows
        if tent <= 0.0:
            continue
        scale = half * (r * per_m) ** 2 / tent
        start, apex, stop = (min(max(first, lo), hi) - lo, min(max(top + 1, lo), hi) - lo,
                             min(max(last + 1, lo), hi) - lo)
        for j0, j1, at, gain in ((start, apex, -low * rise, rise), (apex, stop, high * fall, -fall)):
            level[j0] += at * scale  # row j's share: (at + gain j) scale
            level[j1] -= at * scale
            slope[j0] += gain * scale
            slope[j1] -= gain * scale
    return np.maximum(0.0, np.cumsum(level[:hi - lo]) + np.arange(lo, hi) * np.cumsum(slope[:hi - lo]))


def reach(batch: BeamBatch, max_error_m: float) -> npt.NDArray[np.float64]:
    """Per beam, r_max (:func:`sonarmap.sweep.reach_m`), or 0 for a beam with no cells."""
    r_max: npt.NDArray[np.float64] = np.maximum(0.0, np.where(
        batch.occ_weight > 0.0, batch.range_m + max_error_m, batch.range_m - max_error_m))
    return r_max


SHARED_ESTIMATE = 4096
"""Readings from which a call's band estimate is shared out among the threads: it costs about
35 ns a reading, a hand-off to the pool some 40-80 µs."""

MAX_WINDOW_CELLS = 1 << 22
"""The most cells a kernel call's window takes (16 MiB a layer) unless one beam needs more."""


class Fusing(Protocol):
    """What :func:`sonarmap.fuse.fuse_sources` runs the kernel through: one process's
    :class:`Integration`, or a cluster's (:class:`sonarmap.cluster.ClusterIntegration`)."""

    cells: int  # cell updates made
    kernel_s: float
    compile_s: float

    def integrate(self, chunk: BeamChunk) -> None:
        """Fuse the beams of ``chunk``, after those of the chunks before it."""

    def finish(self) -> TiledState:
        """The fused state, once every chunk is in."""

    def close(self) -> None:
        """Release what the fusion holds (also after a failure)."""


class Integration:
    """Fuses chunks of beams into the tiled ``state``, in order, keeping the kernel's time and counts.

    ``rows`` = (lo, hi) updates only the rows lo <= j < hi, exactly as they are in
    a fusion of the whole grid (one band of :mod:`sonarmap.cluster`'s); the others
    stay as they are.
    """

    def __init__(self, state: TiledState, grid: GridGeometry, config: Config, jobs: int = 1, *,
                 rows: tuple[int, int] | None = None,
                 max_window_cells: int = MAX_WINDOW_CELLS) -> None:
        self.state, self.grid, self.config = state, grid, config
        self.jobs = max(1, jobs)
        self.rows = rows
        self.max_window_tiles = max(1, max_window_cells // (state.tile * state.tile))
        self.place = (grid.origin_x_m, grid.origin_y_m, grid.resolution_m)
        self.sweep = build_sweep(config.beam.model, config.integrator.method,
                                 config.safety_circle.enabled)
        self.pool = ThreadPoolExecutor(self.jobs - 1) if self.jobs > 1 else None
        self.cells = 0
        self.kernel_s = 0.0
        started = time.perf_counter()
        empty = np.empty(0)
        self._run(BeamBatch(*[empty] * len(BeamBatch.__dataclass_fields__)), None,
                  (0, grid.height), (0, 1, 0, 1), self.state.window((0, 1, 0, 1)),
                  self._flags())  # compiles, or loads from numba's cache
        self.compile_s = time.perf_counter() - started

    def _flags(self) -> npt.NDArray[np.uint8]:
        return np.zeros((self.state.tile_rows, self.state.tile_cols), dtype=np.uint8)

    def _run(self, part: BeamBatch, beam_width_rad: float | None,
             rows: tuple[int, int], box: TileBox, window: State, touched: npt.NDArray[np.uint8]) -> int:
        arrays = (getattr(part, name) for name in BeamBatch.__dataclass_fields__)
        tile = self.state.tile
        return int(self.sweep(window, *self.place, *arrays,
                              *kernel_constants(self.config, beam_width_rad, rows),
                              box[0] * tile, box[2] * tile, self.grid.height, self.grid.width,
                              touched, self.state.tile_shift))

    def integrate(self, chunk: BeamChunk) -> None:
        """Fuse the beams of ``chunk``, in order."""
        batch, widths, total = chunk.batch, chunk.beam_width_rad, len(chunk.batch)
        starts = np.union1d(np.flatnonzero(np.diff(widths)) + 1, np.arange(0, total, KERNEL_CALL))
        for start, stop in zip(starts, [*starts[1:], total][:starts.size], strict=True):
            began = time.perf_counter()
            part, width = batch[start:stop], float(widths[start])
            for first, last, box in self._windows(part):
                self.cells += self._call(part[first:last], width, box)
            self.kernel_s += time.perf_counter() - began

    def _windows(self, part: BeamBatch) -> list[tuple[int, int, TileBox]]:
        """Consecutive runs [first, last) of the beams with the tiles their sectors can reach."""
        max_error_m, tile_shift = self.config.sensors.max_error_m, self.state.tile_shift
        whole = call_tiles(part, self.grid, max_error_m, tile_shift)
        if (whole[1] - whole[0]) * (whole[3] - whole[2]) <= self.max_window_tiles:
            return [(0, len(part), whole)]  # the common case, without the search below
        boxes = beam_tiles(part, self.grid, max_error_m, tile_shift)
        runs, first, ahead = [], 0, 256
        while first < len(part):
            # the boxes of the runs first..k, looking ``ahead`` beams at most (doubled while they
            # all fit), so that many short runs cost no more than a few long ones
            stop = min(len(part), first + ahead)
            lo_j, hi_j, lo_i, hi_i = (np.minimum.accumulate(boxes[0, first:stop]),
                                      np.maximum.accumulate(boxes[1, first:stop]),
                                      np.minimum.accumulate(boxes[2, first:stop]),
                                      np.maximum.accumulate(boxes[3, first:stop]))
            fits = int(np.searchsorted((hi_j - lo_j) * (hi_i - lo_i) > self.max_window_tiles, True))
            if fits == stop - first < len(part) - first:
                ahead *= 2
                continue
            count = max(1, fits)
            last = first + count
            runs.append((first, last, (int(lo_j[count - 1]), int(hi_j[count - 1]),
                                       int(lo_i[count - 1]), int(hi_i[count - 1]))))
            first = last
        return runs

    def _bands(self, part: BeamBatch, beam_width_rad: float) -> list[tuple[int, int]]:
        """:func:`row_bands` of a call, the estimate (a sum over the beams) shared out: with
        :data:`SHARED_ESTIMATE` readings or more, this thread sums the first share of the beams
        and each of the pool's threads one other, so that it is not all serial work."""
        rows = (0, self.grid.height) if self.rows is None else self.rows
        if self.pool is None or len(part) < SHARED_ESTIMATE or rows[1] - rows[0] < 2:
            return row_bands(part, self.grid, self.config.sensors.max_error_m, beam_width_rad,
                             self.jobs, rows)
        estimate = functools.partial(row_work, grid=self.grid, max_error_m=self.config.sensors.max_error_m,
                                     beam_width_rad=beam_width_rad, rows=rows)
        edges = [len(part) * share // self.jobs for share in range(self.jobs + 1)]
        others = [self.pool.submit(estimate, part[first:last])
                  for first, last in zip(edges[1:-1], edges[2:], strict=True)]
        work = estimate(part[:edges[1]]) + sum(other.result() for other in others)
        return cut_bands(work, rows[0], self.jobs)

    def _call(self, part: BeamBatch, beam_width_rad: float, box: TileBox) -> int:
        bands = self._bands(part, beam_width_rad)
        while True:
            window = self.state.window(box)
            flags = [self._flags() for _ in bands]
            band = functools.partial(self._run, part, beam_width_rad)
            # this thread takes the first band, the pool the others
            others = [] if self.pool is None else [
                self.pool.submit(band, rows, box, window, flagged)
                for rows, flagged in zip(bands[1:], flags[1:], strict=True)]
            cells = band(bands[0], box, window, flags[0]) + sum(other.result() for other in others)
            touched = np.bitwise_or.reduce(flags)
            reached = tile_extent(touched)
            if reached is None or within(reached, box):
                break
            box = union(box, reached)  # never happens unless beam_tiles is wrong; exact anyway
        if reached is not None:
            self.state.store(window, box, touched)
        return cells

    def finish(self) -> TiledState:
        return self.state

    def close(self) -> None:
        if self.pool is not None:
            self.pool.shutdown()


def beam_tiles(part: BeamBatch, grid: GridGeometry, max_error_m: float, tile_shift: int
               ) -> npt.NDArray[np.int64]:
    """Per beam, the tiles (first row, last row + 1, first column, last column + 1) of the box
    of its circle of radius r_max (:func:`sonarmap.sweep.reach_m`) grown by a cell, clipped to
    the grid: a window the beam cannot leave.  The circle's box rather than the sector's: no
    trigonometry per beam, and a call's beams, a ring's, fill about the same union."""
    r_max = reach(part, max_error_m)
    return _box_tiles(part.sensor_x_m - r_max, part.sensor_x_m + r_max, part.sensor_y_m - r_max,
                      part.sensor_y_m + r_max, grid, tile_shift)


def call_tiles(part: BeamBatch, grid: GridGeometry, max_error_m: float, tile_shift: int) -> TileBox:
    """The union of the boxes of :func:`beam_tiles`, from the circles' extremes (the mapping
    to tiles is monotonic), without arrays per beam."""
    extremes = _circles_extremes(part.sensor_x_m, part.sensor_y_m, part.range_m, part.occ_weight,
                                 max_error_m)
    x_min, x_max, y_min, y_max = (np.array([value]) for value in extremes)
    tiles = _box_tiles(x_min, x_max, y_min, y_max, grid, tile_shift)
    return int(tiles[0, 0]), int(tiles[1, 0]), int(tiles[2, 0]), int(tiles[3, 0])


def _box_tiles(x_min: npt.NDArray[np.float64], x_max: npt.NDArray[np.float64],
               y_min: npt.NDArray[np.float64], y_max: npt.NDArray[np.float64], grid: GridGeometry,
               tile_shift: int) -> npt.NDArray[np.int64]:
    """The tiles of boxes (metres) grown by a cell and clipped to the grid, as :func:`beam_tiles`."""
    res = grid.resolution_m

    def cells(coord: npt.NDArray[np.float64], origin: float, count: int, grow: int
              ) -> npt.NDArray[np.int64]:
        index = np.floor((coord - origin) / res).astype(np.int64) + grow
        clipped: npt.NDArray[np.int64] = np.minimum(np.maximum(index, 0), count - 1)  # np.clip: slower
        return clipped

    rows = (cells(y_min, grid.origin_y_m, grid.height, -1), cells(y_max, grid.origin_y_m, grid.height, 1))
    cols = (cells(x_min, grid.origin_x_m, grid.width, -1), cells(x_max, grid.origin_x_m, grid.width, 1))
    boxes: npt.NDArray[np.int64] = np.stack([rows[0] >> tile_shift, (rows[1] >> tile_shift) + 1,
                                             cols[0] >> tile_shift, (cols[1] >> tile_shift) + 1])
    return boxes


@cached_kernel(nogil=True)
def _circles_extremes(x: Any, y: Any, range_m: Any, occ_weight: Any, max_error_m: float
                      ) -> tuple[float, float, float, float]:
    """min(x - r), max(x + r), min(y - r), max(y + r) over the beams' r_max, in the float64
    operations of :func:`beam_tiles` (so the same numbers)."""
    x_min, x_max, y_min, y_max = math.inf, -math.inf, math.inf, -math.inf
    for k in range(range_m.size):
        r = max(0.0, reach_m(range_m[k], max_error_m, occ_weight[k]))
        x_min, x_max = min(x_min, x[k] - r), max(x_max, x[k] + r)
        y_min, y_max = min(y_min, y[k] - r), max(y_max, y[k] + r)
    return x_min, x_max, y_min, y_max


def tile_extent(touched: npt.NDArray[np.uint8]) -> TileBox | None:
    """The box of the flagged tiles, or None if there is none."""
    rows, cols = np.flatnonzero(touched.any(axis=1)), np.flatnonzero(touched.any(axis=0))
    if rows.size == 0:
        return None
    return int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1


def within(inner: TileBox, outer: TileBox) -> bool:
    return (outer[0] <= inner[0] and inner[1] <= outer[1]
            and outer[2] <= inner[2] and inner[3] <= outer[3])


def union(a: TileBox, b: TileBox) -> TileBox:
    return min(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), max(a[3], b[3])


def default_jobs() -> int:
    """The cores this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return os.cpu_count() or 1


__all__ = ["KERNEL_CALL", "MAX_WINDOW_CELLS", "SHARED_ESTIMATE", "Fusing", "Integration", "beam_tiles",
           "call_tiles", "cut_bands", "default_jobs", "kernel_constants", "row_bands", "row_work"]

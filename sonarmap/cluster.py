"""Fusion on a Dask cluster (``fuse --scheduler``), bit for bit the map of one process.

Summing partial grids of readings sharded by log or by time is not exact: float32
sums are not associative, and decay and probability addition with decay depend on
the order of the updates anyway.  So the work is sharded by *space*: each task owns
a band of grid rows and applies every beam, in reading order, to the cells of its
band only, as ``fuse --jobs`` does with threads (:mod:`sonarmap.integrate`).  A
cell's updates (and its decay) then happen in the order one process makes them,
the kernel computes every cell from the whole grid's geometry whatever the band,
and the bands are disjoint, so putting them side by side gives exactly the map of
one process, for every beam model, integrator and decay.

Who does what: the client surveys the logs and turns their readings into beams,
chunk by chunk, exactly as :func:`sonarmap.fuse.fuse` does (so the logs need be
readable by the client only, and map.mcap and summary.json are those of one
process); each chunk's beams are sent once to every worker, where one task per band
integrates them into that band's state, the previous chunk's task's result (tasks
copy the state, never change their input).  A band stays on the worker it started
on.  At the end every band returns its rows and the client puts them together.

Costs: the client reads every log twice and computes every beam, serially, while
the workers run the kernel (the kernel is most of the work at fine resolutions);
every beam goes to every worker (96 bytes a beam); each band walks the rows of a
beam's sector outside it (cheap: it skips them row by row) and holds the tiles
(:mod:`sonarmap.tiles`) its rows reached, copied once a chunk (a task never changes
its input).  At the end each band's rows are taken from its tiles
(:meth:`~sonarmap.tiles.TiledState.adopt_rows`: a tile a band boundary crosses comes
from each band for its own rows), so the map holds the tiles one process would.  The bands are cut
for equal work on the first chunk's beams (:func:`sonarmap.integrate.row_bands`),
one per worker thread.
"""

from __future__ import annotations

import contextlib
import logging
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

from sonarmap.batch import BeamChunk
from sonarmap.config import Config
from sonarmap.errors import ClusterError
from sonarmap.grid import GridGeometry
from sonarmap.integrate import Integration, default_jobs, row_bands
from sonarmap.tiles import TiledState, unknown_state

if TYPE_CHECKING:
    from distributed import Client, Future

LOCAL = "local"
"""The ``--scheduler`` that starts a LocalCluster on this machine."""

INSTALL_HINT = "pip install 'sonarmap[distributed]'"

CHUNKS_AHEAD = 2
"""Chunks the client may send before the workers have fused the one this many before
(bounds the beams waiting on the cluster)."""


@contextlib.contextmanager
def dask_client(scheduler: str, *, workers: int | None = None, timeout_s: float = 10.0
                ) -> Iterator[Client]:
    """A client of the Dask scheduler at ``scheduler`` (``tcp://host:8786``, ``host:8786``),
    or of a LocalCluster of ``workers`` processes, one thread each (default: one per core),
    for ``scheduler`` = ``"local"``; closed (and the LocalCluster stopped) on leaving.

    Raises :class:`ClusterError` when Dask is not installed or the scheduler does not answer.
    """
    try:
        from distributed import Client, LocalCluster
    except ImportError as err:
        raise ClusterError(f"--scheduler needs Dask's distributed scheduler, which is not "
                           f"installed; install it with: {INSTALL_HINT}") from err
    with contextlib.ExitStack() as stack:
        if scheduler == LOCAL:
            cluster = stack.enter_context(LocalCluster(
                n_workers=workers or default_jobs(), threads_per_worker=1, processes=True,
                dashboard_address=":0", silence_logs=logging.ERROR))  # any free port; no chatter
            client = stack.enter_context(Client(cluster))
        else:
            try:
                client = stack.enter_context(Client(scheduler, timeout=timeout_s))
            except (OSError, ValueError) as err:
                raise ClusterError(f"--scheduler {scheduler}: no Dask scheduler answered there "
                                 f"({err}); give its address as tcp://HOST:PORT, or "
                                 f"'{LOCAL}' for a cluster on this machine") from err
        yield client


def worker_slots(client: Client) -> list[str]:
    """Each worker's address once per thread it runs: where the bands go."""
    workers = client.scheduler_info()["workers"]
    slots = [address for address, info in sorted(workers.items()) for _ in range(info["nthreads"])]
    if not slots:
        raise ClusterError("the Dask cluster has no workers; start some (dask worker SCHEDULER) "
                         "and run again")
    return slots


@dataclass(frozen=True)
class Band:
    """Rows lo <= j < hi of the grid as one task has fused them so far.

    ``state`` holds the tiles the band's beams reached; until :func:`_rows_only`, those a
    band boundary crosses hold the other band's rows at their initial value.
    """

    rows: tuple[int, int]
    state: TiledState
    cells: int = 0
    kernel_s: float = 0.0
    compile_s: float = 0.0


def _new_band(grid: GridGeometry, config: Config, rows: tuple[int, int]) -> Band:
    return Band(rows, unknown_state(config.integrator.method, grid.height, grid.width))


def _fused_band(band: Band, chunk: BeamChunk, grid: GridGeometry, config: Config) -> Band:
    """``band`` with the beams of ``chunk`` fused into its rows (a new state: inputs stay as they are)."""
    kernel = Integration(band.state.copy(), grid, config, rows=band.rows)
    kernel.integrate(chunk)
    return Band(band.rows, kernel.state, band.cells + kernel.cells, band.kernel_s + kernel.kernel_s,
                max(band.compile_s, kernel.compile_s))


def _rows_only(band: Band) -> Band:
    return replace(band, state=band.state.band(*band.rows))


def _result(future: Future) -> Band:
    """The band ``future`` computes; a lost worker is a :class:`ClusterError`."""
    from distributed import KilledWorker

    try:
        band: Band = future.result()
    except KilledWorker as err:
        raise ClusterError(f"the Dask cluster lost the workers of a task ({err}); "
                           f"check the workers' memory and logs, and run again") from err
    return band


class ClusterIntegration:
    """Runs the kernel on a Dask cluster, band by band; see the module docstring.

    Use as ``fuse(..., integration=ClusterIntegration.on(client))``.
    """

    def __init__(self, client: Client, grid: GridGeometry, config: Config) -> None:
        self.client, self.grid, self.config = client, grid, config
        self.slots = worker_slots(client)
        self.bands: list[Future] = []
        self.workers: list[str] = []
        self.in_flight: deque[list[Future]] = deque()
        self.cells = 0
        self.kernel_s = self.compile_s = 0.0

    @classmethod
    def on(cls, client: Client) -> Callable[[GridGeometry, Config], ClusterIntegration]:
        """The factory :func:`sonarmap.fuse.fuse` takes as ``integration``."""
        return lambda grid, config: cls(client, grid, config)

    def integrate(self, chunk: BeamChunk) -> None:
        if len(chunk.batch) == 0:
            return
        if not self.bands:
            self._start(chunk)
        beams = self.client.scatter(chunk, workers=sorted(set(self.workers)), broadcast=True,
                                    hash=False)  # a fresh key: no hashing of the arrays
        self.bands = [self.client.submit(_fused_band, band, beams, self.grid, self.config,
                                         workers=[worker], allow_other_workers=True, pure=False)
                      for band, worker in zip(self.bands, self.workers, strict=True)]
        self.in_flight.append(self.bands)
        if len(self.in_flight) > CHUNKS_AHEAD:
            self._settle(self.in_flight.popleft())

    def _start(self, chunk: BeamChunk) -> None:
        rows = row_bands(chunk.batch, self.grid, self.config.sensors.max_error_m,
                         chunk.beam_width_rad, len(self.slots))
        self.workers = self.slots[:len(rows)]
        self.bands = [self.client.submit(_new_band, self.grid, self.config, band, workers=[worker],
                                         allow_other_workers=True, pure=False)
                      for band, worker in zip(rows, self.workers, strict=True)]

    def _settle(self, futures: list[Future]) -> None:
        """Wait for ``futures``; a task's error is raised here, as in one process."""
        from distributed import wait

        wait(futures)
        for future in futures:
            if future.status == "error":
                _result(future)

    def finish(self) -> TiledState:
        state = unknown_state(self.config.integrator.method, self.grid.height, self.grid.width)
        if not self.bands:
            return state
        rows = [self.client.submit(_rows_only, band, pure=False) for band in self.bands]
        bands = [_result(future) for future in rows]
        for band in bands:
            state.adopt_rows(band.state, *band.rows)
        self.cells = sum(band.cells for band in bands)
        # as for threads: the bands run at once, so the longest is the kernel's time
        self.kernel_s = max(band.kernel_s for band in bands)
        self.compile_s = max(band.compile_s for band in bands)
        return state

    def close(self) -> None:
        futures = [future for chunk in self.in_flight for future in chunk] + self.bands
        if futures:
            self.client.cancel(futures)
        self.in_flight.clear()
        self.bands = []


__all__ = ["INSTALL_HINT", "LOCAL", "ClusterIntegration", "dask_client", "worker_slots"]

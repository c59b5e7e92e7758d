"""Dask LocalCluster throughput against one process on the same log (``make bench``).

``fuse`` of one native MCAP room log (read in chunks of
:data:`sonarmap.io.CHUNK_READINGS`) at 0.1 and 0.02 m: in this process with one
thread, in this process with every core (``--jobs``), and on a LocalCluster of one
single-threaded worker process per core (:mod:`sonarmap.cluster`), whose start is
not timed; each the best of :data:`REPEATS` runs.  Ratios are to the one-thread run
of the same resolution, timed in the same run.  The maps are checked equal to the
one-thread map (they are, bit for bit).

Wall times move with the machine's load, so each row also gives the CPU time of
this process and of the busiest worker process, and *bound*: one thread's CPU time
over the busier of the two, the speedup the run would have with a core for each
(the kernel's threads in one process count in this process's time).

Then the scheme :mod:`sonarmap.cluster` did not choose, on the same cluster: each
worker reads the log and makes every beam itself, for its band of rows (no beams
sent; the reading and the beams done once per band, and with two fusions the first over the
whole grid, since the second's beams depend on what it found anywhere).  A last row fuses with a
kernel that does nothing: reading the log twice and making the beams, the client's
serial share of a cluster run, which bounds its speedup (the workers' share, the
kernel, shrinks with their number; this does not).
"""

from __future__ import annotations

import itertools
import math
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import cloudpickle
import numpy as np
import psutil

from sonarmap.batch import BeamChunk, beams_from_logs
from sonarmap.cluster import ClusterIntegration, dask_client
from sonarmap.config import Config, SensorConfig, load_config
from sonarmap.fuse import fuse, fusions
from sonarmap.grid import GridGeometry
from sonarmap.integrate import Integration, default_jobs, row_bands
from sonarmap.integrators import INTEGRATORS, State
from sonarmap.io import log_options, read_log
from sonarmap.io.native_mcap import write_native_mcap
from sonarmap.readings import SonarLog
from sonarmap.tiles import TiledState, unknown_state

if TYPE_CHECKING:
    from distributed import Client

RoomLog = Callable[[int, SensorConfig], SonarLog]
REPEATS = 2


@dataclass(frozen=True)
class DaskRow:
    resolution_m: float
    how: str
    seconds: float
    ratio: float  # one thread's seconds / these
    client_cpu_s: float  # this process's CPU time (all its threads)
    worker_cpu_s: float  # the busiest worker process's
    bound: float  # one thread's CPU time / the busier of these two


class _NoKernel:
    """A :class:`sonarmap.integrate.Fusing` that fuses nothing: times the rest of ``fuse``."""

    def __init__(self, grid: GridGeometry, config: Config) -> None:
        self.state = unknown_state(config.integrator.method, grid.height, grid.width)
        self.cells, self.kernel_s, self.compile_s = 0, 0.0, 0.0

    def integrate(self, chunk: BeamChunk) -> None:
        pass

    def finish(self) -> TiledState:
        return self.state

    def close(self) -> None:
        pass


def measure_dask(quick: bool, room_log: RoomLog) -> tuple[int, list[DaskRow]]:
    """(readings, rows): see the module docstring."""
    readings = 4_000 if quick else 200_000
    workers = default_jobs()
    rows: list[DaskRow] = []
    cloudpickle.register_pickle_by_value(sys.modules[__name__])  # workers cannot import this file
    with tempfile.TemporaryDirectory() as temp, dask_client("local", workers=workers) as client:
        config = load_config()
        log = write_native_mcap(f"{temp}/room.mcap", room_log(readings, config.sensors))
        for integration in (None, ClusterIntegration.on(client)):
            fuse([log], config, integration=integration)  # compiles, or loads numba's cached kernel
        for resolution_m in (0.1, 0.02):
            config = load_config(None, [f"grid.resolution_m={resolution_m}"])
            one = fuse([log], config).state.dense()
            first: tuple[float, float] | None = None
            for how, run in _runs(log, config, client, workers).items():
                best = (math.inf, math.inf, math.inf)
                for _ in range(REPEATS):
                    workers_before, began, cpu = client.run(_cpu_s), time.perf_counter(), time.process_time()
                    state = run()
                    seconds, cpu = time.perf_counter() - began, time.process_time() - cpu
                    worker_cpu = max(after - workers_before[worker]
                                     for worker, after in client.run(_cpu_s).items())
                    best = min(best, (seconds, cpu, worker_cpu))
                    assert state is None or np.array_equal(state, one), f"{how} changed the map"
                first = first or (best[0], best[1])
                rows.append(DaskRow(resolution_m, how, best[0], first[0] / best[0], best[1], best[2],
                                    first[1] / max(best[1], best[2])))
    return readings, rows


def _cpu_s() -> float:
    """This process's CPU seconds (run on each worker)."""
    times = psutil.Process().cpu_times()
    return float(times.user + times.system)


def _runs(log: Path, config: Config, client: Client, workers: int
          ) -> dict[str, Callable[[], State | None]]:
    """What to time: each gives the map's state (None: no map)."""
    chunk = beams_from_logs([read_log(log, log_options(config))], config)[1]
    grid = fuse([log], config, integration=_NoKernel).grid
    bands = row_bands(chunk.batch, grid, config.sensors.max_error_m, chunk.beam_width_rad, workers)

    def workers_read() -> State:
        return _placed(grid, config, client.gather(
            [client.submit(_band_read_by_worker, log, config, band, pure=False) for band in bands]))

    def no_kernel() -> None:
        fuse([log], config, integration=_NoKernel)

    return {"one process, 1 thread": lambda: fuse([log], config).state.dense(),
            f"one process, --jobs {workers}": lambda: fuse([log], config, jobs=workers).state.dense(),
            f"LocalCluster, {workers} x 1 thread": lambda: fuse(
                [log], config, integration=ClusterIntegration.on(client)).state.dense(),
            "LocalCluster, workers read the log": workers_read,
            "reading + beams alone (no kernel)": no_kernel}


def _band_read_by_worker(log: Path, config: Config, rows: tuple[int, int]
                         ) -> tuple[tuple[int, int], State]:
    """The other scheme: a worker reads the log and makes every beam itself, for its band.

    With two fusions (:func:`sonarmap.fuse.fusions`, the default) the worker makes the first
    over the whole grid, since the second's beams depend on what the first found anywhere in
    their lobes, and only the last over its band.
    """
    calls = itertools.count(1)

    def integration(grid: GridGeometry, config: Config) -> Integration:
        last = next(calls) == fusions(config)
        return Integration(unknown_state(config.integrator.method, grid.height, grid.width), grid,
                           config, rows=rows if last else None)

    return rows, fuse([log], config, integration=integration).state.rows(*rows)


def _placed(grid: GridGeometry, config: Config, bands: list[tuple[tuple[int, int], State]]) -> State:
    state = INTEGRATORS[config.integrator.method].create(grid.height, grid.width)
    for (lo, hi), band in bands:
        state[:, lo:hi] = band
    return state


def report_dask(readings: int, rows: list[DaskRow]) -> None:
    print(f"\nfuse on Dask (default config, one native MCAP log of {readings:,} readings; "
          f"maps identical to one thread's)")
    print(f"{'res m':>5} {'how':<36} {'seconds':>8} {'rd/s':>9} {'vs 1 thread':>11}  "
          f"{'CPU s: client':>13} {'worker':>6} {'bound':>6}")
    for row in rows:
        print(f"{row.resolution_m:5.2f} {row.how:<36} {row.seconds:8.2f} "
              f"{readings / row.seconds:9,.0f} {row.ratio:10.2f}x  {row.client_cpu_s:13.2f} "
              f"{row.worker_cpu_s:6.2f} {row.bound:5.2f}x")
    print("bound: one thread's CPU time / that of the busier of the client and a worker, the "
          "speedup with a core for each (wall times move with the machine's load; CPU times less)")

"""Dask LocalCluster throughput against one process on the same log (``make bench``).

``fuse`` of one native MCAP room log (read in chunks of
:data:`sonarmap.io.CHUNK_READINGS`) at 0.1 and 0.02 m: in this process with one
thread, in this process with every core (``--jobs``), and on a LocalCluster of one
single-threaded worker process per core (:mod:`sonarmap.cluster`), whose start is
not timed; each the best of :data:`REPEATS` runs.  Ratios are to the one-thread run
of the same resolution, timed in the same run.  The maps are checked equal to the
one-thread map (they are, bit for bit).

A last row fuses with a kernel that does nothing: reading the log twice and making
the beams, the client's serial share of a cluster run, which bounds its speedup
(the workers' share, the kernel, shrinks with their number; this does not).
"""

from __future__ import annotations

import math
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sonarmap.batch import BeamChunk
from sonarmap.cluster import ClusterIntegration, dask_client
from sonarmap.config import Config, SensorConfig, load_config
from sonarmap.fuse import fuse
from sonarmap.grid import GridGeometry
from sonarmap.integrate import default_jobs
from sonarmap.integrators import INTEGRATORS, State
from sonarmap.io.native_mcap import write_native_mcap
from sonarmap.readings import SonarLog

RoomLog = Callable[[int, SensorConfig], SonarLog]
REPEATS = 2


@dataclass(frozen=True)
class DaskRow:
    resolution_m: float
    how: str
    seconds: float
    ratio: float  # one thread's seconds / these


class _NoKernel:
    """A :class:`sonarmap.integrate.Fusing` that fuses nothing: times the rest of ``fuse``."""

    def __init__(self, grid: GridGeometry, config: Config) -> None:
        self.state = INTEGRATORS[config.integrator.method].create(grid.height, grid.width)
        self.cells, self.kernel_s, self.compile_s = 0, 0.0, 0.0

    def integrate(self, chunk: BeamChunk) -> None:
        pass

    def finish(self) -> State:
        return self.state

    def close(self) -> None:
        pass


def measure_dask(quick: bool, room_log: RoomLog) -> tuple[int, list[DaskRow]]:
    """(readings, rows): see the module docstring."""
    readings = 4_000 if quick else 200_000
    workers = default_jobs()
    rows = []
    with tempfile.TemporaryDirectory() as temp, dask_client("local", workers=workers) as client:
        config = load_config()
        log = write_native_mcap(f"{temp}/room.mcap", room_log(readings, config.sensors))
        for warm_up in ({}, {"integration": ClusterIntegration.on(client)}):
            fuse([log], config, **warm_up)  # compiles, or loads the kernel from numba's cache
        for resolution_m in (0.1, 0.02):
            config = load_config(None, [f"grid.resolution_m={resolution_m}"])
            runs = {"one process, 1 thread": {},
                    f"one process, --jobs {workers}": {"jobs": workers},
                    f"LocalCluster, {workers} x 1 thread": {
                        "integration": ClusterIntegration.on(client)},
                    "reading + beams alone (no kernel)": {"integration": _NoKernel}}
            first: tuple[float, np.ndarray] | None = None
            for how, options in runs.items():
                seconds = math.inf
                for _ in range(REPEATS):
                    began = time.perf_counter()
                    result = fuse([log], config, **options)
                    seconds = min(seconds, time.perf_counter() - began)
                if first is None:
                    first = (seconds, result.state)
                elif options.get("integration") is not _NoKernel:
                    assert np.array_equal(result.state, first[1]), f"{how} changed the map"
                rows.append(DaskRow(resolution_m, how, seconds, first[0] / seconds))
    return readings, rows


def report_dask(readings: int, rows: list[DaskRow]) -> None:
    print(f"\nfuse on Dask (default config, one native MCAP log of {readings:,} readings; "
          f"maps identical to one thread's)")
    print(f"{'res m':>5} {'how':<36} {'seconds':>8} {'rd/s':>9} {'vs 1 thread':>11}")
    for row in rows:
        print(f"{row.resolution_m:5.2f} {row.how:<36} {row.seconds:8.2f} "
              f"{readings / row.seconds:9,.0f} {row.ratio:10.2f}x")

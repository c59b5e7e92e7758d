"""`fuse --jobs` in `make bench`: the default config's kernel on the room workload with 1, 2, ...
cores (row bands, :mod:`sonarmap.integrate`), wall and CPU times; see README, Performance."""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from sonarmap.batch import BeamBatch
from sonarmap.config import Config
from sonarmap.grid import GridGeometry
from sonarmap.integrators import INTEGRATORS


@dataclass(frozen=True)
class JobsRow:
    resolution_m: float
    jobs: int
    seconds: float  # the best round
    speedup: float  # the median over rounds of one job's time over this row's, in the same round
    cpu_s: float  # the process's CPU time, the least of the rounds'
    critical_s: float  # this thread's CPU time outside the kernel + the busiest thread's kernel CPU time
    bound: float  # one job's cpu_s over critical_s: the speedup with a core for each thread


JOBS_READINGS = 200_000
"""Readings of the --jobs table: one job takes 0.36-0.38 s at 0.1 m here (40,000 took 78 ms, which
one interruption could swing)."""

JOBS_ROUNDS = 7
"""Rounds of the --jobs table: each times every job count once, one after the other, so that a
burst of other work on the machine lands on a round's pair rather than on one side of the ratio."""


class KernelClock:
    """Wraps an :class:`~sonarmap.integrate.Integration`'s kernel to sum each thread's CPU time in it."""

    def __init__(self, kernel: Callable[..., int]) -> None:
        self.kernel = kernel
        self.seconds: dict[int, float] = {}

    def __call__(self, *arguments: object) -> int:
        began = time.thread_time()
        cells = self.kernel(*arguments)
        thread = threading.get_ident()
        self.seconds[thread] = self.seconds.get(thread, 0.0) + time.thread_time() - began
        return cells


def measure_jobs(rounds: int, config: Config, batch: BeamBatch,
                 room_grid: Callable[[BeamBatch, Config, float], GridGeometry]) -> list[JobsRow]:
    """The default config's kernel on the room workload with 1, 2, ... cores (row bands).

    Same readings, same grid; the state is checked equal to one job's (it is bit for bit).
    Besides wall time, CPU times (which a busy machine disturbs far less): the process's,
    and the critical path's, this thread's work outside the kernel (the windows, its share of
    the band estimate, the pool's hand-off) plus the kernel time of the busiest thread (the
    pool's share of the estimate runs beside this thread's, so it is not on the path).
    """
    from sonarmap.batch import BeamChunk, DoorwayReadings
    from sonarmap.integrate import Integration, default_jobs
    from sonarmap.tiles import TiledState

    empty = np.empty(0)
    chunk = BeamChunk(batch, empty, np.empty(0, dtype=np.int64),
                      np.full(len(batch), config.sensors.beam_width_rad),
                      DoorwayReadings(empty, np.empty(0, dtype=np.int64), *[empty] * 7))
    counts = sorted({1, *range(2, default_jobs() + 1)})
    rows = []
    for resolution_m in (0.1, 0.05, 0.02):
        grid = room_grid(batch, config, resolution_m)
        times: dict[int, list[float]] = {jobs: [] for jobs in counts}
        cpu: dict[int, list[float]] = {jobs: [] for jobs in counts}
        critical: dict[int, list[float]] = {jobs: [] for jobs in counts}
        for _ in range(rounds):
            states = {}
            for jobs in counts:
                tiled = TiledState(INTEGRATORS[config.integrator.method].initial, *grid.shape)
                integration = Integration(tiled, grid, config, jobs)
                clock = KernelClock(integration.sweep)
                integration.sweep = clock
                began, began_cpu, began_here = time.perf_counter(), time.process_time(), time.thread_time()
                integration.integrate(chunk)
                times[jobs].append(time.perf_counter() - began)
                cpu[jobs].append(time.process_time() - began_cpu)
                here = time.thread_time() - began_here - clock.seconds.get(threading.get_ident(), 0.0)
                critical[jobs].append(here + max(clock.seconds.values(), default=0.0))
                integration.close()
                states[jobs] = tiled.dense()
                assert np.array_equal(states[jobs], states[1]), "jobs changed the map"
        for jobs in counts:
            ratios = [one / mine for one, mine in zip(times[1], times[jobs], strict=True)]
            rows.append(JobsRow(resolution_m, jobs, min(times[jobs]), float(np.median(ratios)),
                                min(cpu[jobs]), min(critical[jobs]), min(cpu[1]) / min(critical[jobs])))
    return rows


def report_jobs(rows: list[JobsRow], readings: int, load: tuple[float, float]) -> None:
    print(f"\nfuse --jobs (default config, {readings:,} readings; map identical to one job's; "
          f"load average {load[0]:.1f} before, {load[1]:.1f} after)")
    print(f"{'res m':>5} {'jobs':>4} {'best s':>8} {'speedup':>7} {'CPU s':>7} {'path s':>7} {'bound':>6}")
    for row in rows:
        print(f"{row.resolution_m:5.2f} {row.jobs:4d} {row.seconds:8.3f} {row.speedup:6.2f}x "
              f"{row.cpu_s:7.3f} {row.critical_s:7.3f} {row.bound:5.2f}x")
    print("speedup: the median of the rounds' wall-time ratios; CPU s: the process's; path s: this\n"
          "thread's CPU outside the kernel + the busiest thread's kernel CPU; bound: one job's CPU s\n"
          "over path s, the speedup with a core for each thread (least CPU times of the rounds)")
    print("target: >= 1.8x on 2 cores (wall time is meaningless while other processes keep the cores busy)")


def jobs_table(full: bool, config: Config, circled: BeamBatch,
               room_grid: Callable[[BeamBatch, Config, float], GridGeometry]) -> None:
    """Measure and print the table on the first :data:`JOBS_READINGS` of ``circled`` (a smoke
    run of 2,000 readings and one round unless ``full``)."""
    jobs_batch = circled[:min(len(circled), JOBS_READINGS if full else 2_000)]
    before = os.getloadavg()[0]
    rows = measure_jobs(JOBS_ROUNDS if full else 1, config, jobs_batch, room_grid)
    report_jobs(rows, len(jobs_batch), (before, os.getloadavg()[0]))

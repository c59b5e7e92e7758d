"""The fusion pipeline (Fig. 1): logs -> beams -> certainty grid -> labels.  No file writing.

>>> from sonarmap.config import load_config
>>> result = fuse(["samples/square_room.csv"], load_config())   # doctest: +SKIP
>>> result.labels        # int8, -1 unknown / 0 empty / 100 occupied, row 0 = lowest y
"""

from __future__ import annotations

import functools
import time
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from sonarmap import __version__
from sonarmap.batch import (
    BeamBatch,
    BeamChunk,
    DoorwayReadings,
    LogFacts,
    LogSurvey,
    beams_in_context,
    join_chunks,
)
from sonarmap.chunks import in_context
from sonarmap.config import Config, config_to_dict
from sonarmap.decay import decay_parameters
from sonarmap.decision import Label, label_cells
from sonarmap.errors import InputError
from sonarmap.grid import GridGeometry, grid_for
from sonarmap.integrators import INTEGRATORS, State
from sonarmap.io import iter_log, log_options
from sonarmap.readings import SonarLog
from sonarmap.sweep import build_sweep

Progress = Callable[[int, int], None]
"""Called as ``progress(readings_done, readings_total)`` while the kernel runs."""

KERNEL_CALL = 20_000
"""Readings a kernel call takes at most (the progress bar moves between calls)."""


@dataclass(frozen=True)
class FuseResult:
    """A fused map and everything needed to write or inspect it."""

    config: Config
    grid: GridGeometry
    state: State
    layers: tuple[str, ...]
    occupancy: npt.NDArray[np.float64]
    labels: npt.NDArray[np.int8]
    path_m: tuple[npt.NDArray[np.float64], ...]
    summary: dict[str, Any]
    doorways: DoorwayReadings
    beams: BeamBatch
    """The fused readings in the world frame, in fusion order (for outputs that draw them)."""
    time_s: npt.NDArray[np.float64]
    """Each entry of ``beams``: its reading's log time, s."""
    sensor: npt.NDArray[np.int64]
    """Each entry of ``beams``: its transducer's index."""
    beam_width_rad: npt.NDArray[np.float64]
    """Each entry of ``beams``: its transducer's beam width ω, rad."""


LogSource = Callable[[], Iterable[SonarLog]]
"""Gives a log's readings in consecutive chunks, afresh each time it is called."""


def fuse(
    logs: Sequence[str | Path],
    config: Config,
    *,
    skip_bad: bool = False,
    progress: Progress | None = None,
) -> FuseResult:
    """Fuse every reading of ``logs``, in order, into one certainty grid.

    Each log is read twice, in chunks (:data:`sonarmap.io.CHUNK_READINGS`), so
    memory does not grow with the log's length on the reading side: once to
    find the grid's extent, the ring and the accounting, once to fuse.

    Raises
    ------
    InputError, LogFormatError
        A log is missing, empty or malformed (unless ``skip_bad``), or the grid
        would exceed ``grid.max_cells``.
    """
    options = log_options(config, skip_bad=skip_bad)
    return fuse_sources([functools.partial(iter_log, path, options) for path in logs], config,
                        progress=progress)


def fuse_logs(sonar_logs: Sequence[SonarLog], config: Config, *,
              progress: Progress | None = None) -> FuseResult:
    """Fuse the readings of logs already read (see :func:`fuse`), in order."""
    return fuse_sources([functools.partial(iter, [log]) for log in sonar_logs], config,
                        progress=progress)


def fuse_sources(sources: Sequence[LogSource], config: Config, *,
                 progress: Progress | None = None) -> FuseResult:
    """Fuse the logs that ``sources`` give, in order: the pipeline of :func:`fuse`."""
    if not sources:
        raise InputError("no logs to fuse")
    facts = [_survey(source, config) for source in sources]
    grid = grid_for(config.grid, _bounds(facts))
    integrator = INTEGRATORS[config.integrator.method]
    state = integrator.create(grid.height, grid.width)
    kernel = _Kernel(state, grid, config, progress, total=sum(f.read for f in facts))
    chunks = []
    for source, log_facts in zip(sources, facts, strict=True):
        done = 0
        for part in in_context(source(), config.safety_circle.window_s):
            chunk = beams_in_context(part, log_facts.ring, config)
            done += part.stop - part.start
            kernel.integrate(chunk, done)
            chunks.append(chunk)
        kernel.log_done(log_facts.read)
    beams = join_chunks(chunks)
    occupancy = integrator.occupancy(state)
    labels = label_cells(occupancy, config.decision)
    summary = _summary(facts, beams, grid, labels, config, kernel)
    return FuseResult(config, grid, state, integrator.layers, occupancy, labels,
                      tuple(f.path_m for f in facts), summary, beams.doorways, beams.batch,
                      beams.time_s, beams.sensor, beams.beam_width_rad)


def _survey(source: LogSource, config: Config) -> LogFacts:
    survey = LogSurvey(config)
    for chunk in source():
        survey.add(chunk)
    return survey.finish()


def _bounds(facts: Sequence[LogFacts]) -> tuple[float, float, float, float]:
    """Extent of every beam and of the robot's path, for a fitted grid."""
    path = np.concatenate([f.path_m for f in facts])
    boxes = [f.bounds_m for f in facts if f.bounds_m is not None]
    if len(path):
        boxes.append((float(path[:, 0].min()), float(path[:, 0].max()),
                      float(path[:, 1].min()), float(path[:, 1].max())))
    x0, x1, y0, y1 = zip(*boxes, strict=True)
    return min(x0), max(x1), min(y0), max(y1)


def kernel_constants(config: Config, beam_width_rad: float | None = None) -> tuple[float, ...]:
    """The kernel's trailing scalar arguments (see :func:`sonarmap.sweep.build_sweep`).

    The beam width ω is the configured one unless given (a log may state its own).
    """
    amplitude, inv_two_sigma_sq = decay_parameters(config.decay)
    width = config.sensors.beam_width_rad if beam_width_rad is None else beam_width_rad
    return (width, config.sensors.max_error_m,
            config.integrator.max_confidence, amplitude, inv_two_sigma_sq,
            float(config.safety_circle.confine))


class _Kernel:
    """Runs the compiled cone walker over chunks of beams, in order, keeping time and counts.

    The kernel takes one beam width per call, so a call also ends where ω changes
    (readings keep their order: the result is that of one pass).
    """

    def __init__(self, state: State, grid: GridGeometry, config: Config,
                 progress: Progress | None, total: int) -> None:
        self.state, self.config, self.progress, self.total = state, config, progress, total
        self.place = (grid.origin_x_m, grid.origin_y_m, grid.resolution_m)
        self.sweep = build_sweep(config.beam.model, config.integrator.method,
                                 config.safety_circle.enabled)
        self.cells = 0
        self.kernel_s = 0.0
        self.logs_done = 0  # readings of the logs already fused
        started = time.perf_counter()
        empty = np.empty(0)
        self._run(BeamBatch(*[empty] * len(BeamBatch.__dataclass_fields__)), None)  # compile/load
        self.compile_s = time.perf_counter() - started

    def _run(self, part: BeamBatch, beam_width_rad: float | None) -> int:
        arrays = (getattr(part, name) for name in BeamBatch.__dataclass_fields__)
        return int(self.sweep(self.state, *self.place, *arrays,
                              *kernel_constants(self.config, beam_width_rad)))

    def integrate(self, chunk: BeamChunk, done: int) -> None:
        """Fuse ``chunk``; ``done`` readings of the current log are then behind us."""
        batch, widths, total = chunk.batch, chunk.beam_width_rad, len(chunk.batch)
        starts = np.union1d(np.flatnonzero(np.diff(widths)) + 1, np.arange(0, total, KERNEL_CALL))
        for start, stop in zip(starts, [*starts[1:], total][:starts.size], strict=True):
            began = time.perf_counter()
            self.cells += self._run(batch[start:stop], float(widths[start]))
            self.kernel_s += time.perf_counter() - began
        if self.progress is not None:
            self.progress(min(self.logs_done + done, self.total), self.total)

    def log_done(self, read: int) -> None:
        self.logs_done += read


def _summary(facts: Sequence[LogFacts], beams: BeamChunk, grid: GridGeometry,
             labels: npt.NDArray[np.int8], config: Config, kernel: _Kernel) -> dict[str, Any]:
    logs = [f.accounting for f in facts]
    skipped = sum((f.skipped for f in facts), Counter())
    return {
        "sonarmap_version": __version__,
        "logs": [log.source for log in logs],
        "warnings": [warning for log in logs for warning in log.warnings],
        "ignored_messages": dict(sorted(sum((log.ignored_messages for log in logs), Counter()).items())),
        # Where each transducer's mount came from, for logs that say (a ROS 2 recording does).
        "mount_sources": [{"log": log.source, "sensor": sensor, "source": source}
                          for log in logs for sensor, source in log.mount_sources],
        "readings": {
            "read": sum(f.read for f in facts),
            "used": len(beams.batch),
            "skipped": dict(sorted(skipped.items())),
            "no_echo_cleared": sum(f.cleared for f in facts),
        },
        "scans": sum(f.scans for f in facts),
        "doorway_readings": len(beams.doorways),
        "grid": {
            "width": grid.width,
            "height": grid.height,
            "resolution_m": grid.resolution_m,
            "origin_m": [grid.origin_x_m, grid.origin_y_m],
        },
        "labels": {label.name.lower(): int(np.count_nonzero(labels == label)) for label in Label},
        "cells_updated": kernel.cells,
        "kernel_seconds": round(kernel.kernel_s, 6),
        "compile_seconds": round(kernel.compile_s, 6),
        "problems": [p for log in logs for p in log.problems],
        "config": config_to_dict(config),
    }

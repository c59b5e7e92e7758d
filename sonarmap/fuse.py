"""The fusion pipeline (Fig. 1): logs -> beams -> certainty grid -> labels.  No file writing.

>>> from sonarmap.config import load_config
>>> result = fuse(["samples/square_room.csv"], load_config())   # doctest: +SKIP
>>> result.labels        # int8, -1 unknown / 0 empty / 100 occupied, row 0 = lowest y
"""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from sonarmap import __version__
from sonarmap.batch import BeamBatch, Beams, DoorwayReadings, beams_from_logs
from sonarmap.config import Config, config_to_dict
from sonarmap.decay import decay_parameters
from sonarmap.decision import Label, label_cells
from sonarmap.errors import InputError
from sonarmap.grid import GridGeometry, grid_for
from sonarmap.integrators import INTEGRATORS, State
from sonarmap.io import log_options, read_log
from sonarmap.readings import SonarLog
from sonarmap.sweep import build_sweep, sector_bounds

Progress = Callable[[int, int], None]
"""Called as ``progress(readings_done, readings_total)`` while the kernel runs."""

CHUNK_READINGS = 20_000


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


def fuse(
    logs: Sequence[str | Path],
    config: Config,
    *,
    skip_bad: bool = False,
    progress: Progress | None = None,
) -> FuseResult:
    """Fuse every reading of ``logs``, in order, into one certainty grid.

    Raises
    ------
    InputError, LogFormatError
        A log is missing, empty or malformed (unless ``skip_bad``), or the grid
        would exceed ``grid.max_cells``.
    """
    if not logs:
        raise InputError("no logs to fuse")
    options = log_options(config, skip_bad=skip_bad)
    return fuse_logs([read_log(path, options) for path in logs], config, progress=progress)


def fuse_logs(sonar_logs: Sequence[SonarLog], config: Config, *,
              progress: Progress | None = None) -> FuseResult:
    """Fuse the readings of logs already read (see :func:`fuse`), in order."""
    if not sonar_logs:
        raise InputError("no logs to fuse")
    beams = beams_from_logs(sonar_logs, config)
    grid = grid_for(config.grid, _bounds(beams, config))
    integrator = INTEGRATORS[config.integrator.method]
    state = integrator.create(grid.height, grid.width)
    cells, kernel_s, compile_s = _integrate(state, grid, beams, config, progress)
    occupancy = integrator.occupancy(state)
    labels = label_cells(occupancy, config.decision)
    summary = _summary(sonar_logs, beams, grid, labels, config, cells, kernel_s, compile_s)
    return FuseResult(config, grid, state, integrator.layers, occupancy, labels, beams.path_m,
                      summary, beams.doorways, beams.batch, beams.time_s, beams.sensor,
                      beams.beam_width_rad)


def _bounds(beams: Beams, config: Config) -> tuple[float, float, float, float]:
    """Extent of every beam and of the robot's path, for a fitted grid."""
    path = np.concatenate(beams.path_m)
    x0, x1 = float(path[:, 0].min()), float(path[:, 0].max())
    y0, y1 = float(path[:, 1].min()), float(path[:, 1].max())
    if len(beams.batch) == 0:
        return x0, x1, y0, y1
    bx0, bx1, by0, by1 = sector_bounds(beams.batch, beams.beam_width_rad, config.sensors.max_error_m)
    return min(x0, bx0), max(x1, bx1), min(y0, by0), max(y1, by1)


def kernel_constants(config: Config, beam_width_rad: float | None = None) -> tuple[float, ...]:
    """The kernel's trailing scalar arguments (see :func:`sonarmap.sweep.build_sweep`).

    The beam width ω is the configured one unless given (a log may state its own).
    """
    amplitude, inv_two_sigma_sq = decay_parameters(config.decay)
    width = config.sensors.beam_width_rad if beam_width_rad is None else beam_width_rad
    return (width, config.sensors.max_error_m,
            config.integrator.max_confidence, amplitude, inv_two_sigma_sq,
            float(config.safety_circle.confine))


def _integrate(state: State, grid: GridGeometry, beams: Beams, config: Config,
               progress: Progress | None) -> tuple[int, float, float]:
    """Run the kernel over the batch in order, in chunks; (cell updates, kernel s, compile/load s).

    The kernel takes one beam width per call, so a chunk also ends where ω changes
    (readings keep their order: the result is that of one pass).
    """
    sweep = build_sweep(config.beam.model, config.integrator.method, config.safety_circle.enabled)
    place = (grid.origin_x_m, grid.origin_y_m, grid.resolution_m)
    batch, widths = beams.batch, beams.beam_width_rad

    def run(part: BeamBatch, beam_width_rad: float | None) -> int:
        arrays = (getattr(part, name) for name in BeamBatch.__dataclass_fields__)
        return int(sweep(state, *place, *arrays, *kernel_constants(config, beam_width_rad)))

    started = time.perf_counter()
    run(batch[:0], None)  # compiles, or loads from numba's cache, before timing the kernel
    compile_s = time.perf_counter() - started
    cells = 0
    kernel_s = 0.0
    total = len(batch)
    starts = np.union1d(np.flatnonzero(np.diff(widths)) + 1, np.arange(0, total, CHUNK_READINGS))
    for start, stop in zip(starts, [*starts[1:], total][:starts.size], strict=True):
        began = time.perf_counter()
        cells += run(batch[start:stop], float(widths[start]))
        kernel_s += time.perf_counter() - began
        if progress is not None:
            progress(int(stop), total)
    return cells, kernel_s, compile_s


def _summary(logs: Sequence[SonarLog], beams: Beams, grid: GridGeometry,
             labels: npt.NDArray[np.int8], config: Config, cells: int, kernel_s: float,
             compile_s: float) -> dict[str, Any]:
    problems = [p for log in logs for p in log.problems]
    return {
        "sonarmap_version": __version__,
        "logs": [log.source for log in logs],
        "warnings": [warning for log in logs for warning in log.warnings],
        "ignored_messages": dict(sorted(sum((log.ignored_messages for log in logs), Counter()).items())),
        # Where each transducer's mount came from, for logs that say (a ROS 2 recording does).
        "mount_sources": [{"log": log.source, "sensor": sensor, "source": source}
                          for log in logs for sensor, source in log.mount_sources],
        "readings": {
            "read": beams.read,
            "used": len(beams.batch),
            "skipped": dict(sorted(beams.skipped.items())),
            "no_echo_cleared": beams.cleared,
        },
        "scans": beams.scans,
        "doorway_readings": len(beams.doorways),
        "grid": {
            "width": grid.width,
            "height": grid.height,
            "resolution_m": grid.resolution_m,
            "origin_m": [grid.origin_x_m, grid.origin_y_m],
        },
        "labels": {label.name.lower(): int(np.count_nonzero(labels == label)) for label in Label},
        "cells_updated": cells,
        "kernel_seconds": round(kernel_s, 6),
        "compile_seconds": round(compile_s, 6),
        "problems": problems,
        "config": config_to_dict(config),
    }

"""The fusion pipeline (Fig. 1): logs -> beams -> certainty grid -> labels.  No file writing.

>>> from sonarmap.config import load_config
>>> result = fuse(["samples/square_room.csv"], load_config())   # doctest: +SKIP
>>> result.labels()      # int8, -1 unknown / 0 empty / 100 occupied, row 0 = lowest y
>>> result.labels(0, 64)  # the same, rows 0..63 only: the state is tiled, outputs go by strips
"""

from __future__ import annotations

import dataclasses
import functools
from collections import Counter
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from sonarmap import __version__
from sonarmap.batch import (
    BeamChunk,
    DoorwayReadings,
    LogFacts,
    LogSurvey,
    beams_in_context,
    join_doorways,
)
from sonarmap.chunks import in_context
from sonarmap.config import Config, config_to_dict
from sonarmap.decision import Label, label_cells
from sonarmap.doorways import cluster_doorways
from sonarmap.errors import InputError
from sonarmap.first_pass import FirstPass
from sonarmap.grid import GridGeometry, grid_for
from sonarmap.heuristics.openings import Openings, opening_cells
from sonarmap.integrate import Fusing, Integration
from sonarmap.integrators import INTEGRATORS
from sonarmap.io import iter_log, log_options
from sonarmap.readings import SonarLog
from sonarmap.refusion import Chunks, Kept, LogSource, adjusted
from sonarmap.tiles import STRIP_CELLS, TILE_SHIFT, TiledState, unknown_state

Progress = Callable[[int, int], None]
"""Called as ``progress(readings_done, readings_total)`` while the kernel runs."""


class BeamSink(Protocol):
    """Takes the fused beams as fusion goes, for outputs that draw every reading.

    The beams are not kept in the :class:`FuseResult`: their memory would grow with
    the number of readings.  :class:`sonarmap.io.map_mcap.MapMcapWriter` is one.
    """

    def begin(self, time_span_s: tuple[float, float]) -> None:
        """Called once, before any beam: the earliest and latest reading time of every
        log, s (see :attr:`FuseResult.time_span_s`)."""

    def add(self, chunk: BeamChunk) -> None:
        """Called for every chunk, in fusion order (log by log, each in log order)."""


@dataclass(frozen=True)
class FuseResult:
    """A fused map and everything needed to write or inspect it (not the beams: see
    :class:`BeamSink`).

    The cell state is tiled (:mod:`sonarmap.tiles`): only the tiles the beams reached
    are held.  Occupancy and labels are computed from it on demand, for a band of
    rows (what exporters take, strip by strip, see :meth:`strips`) or, for the
    consumers that need one array, for the whole grid.
    """

    config: Config
    grid: GridGeometry
    state: TiledState
    layers: tuple[str, ...]
    path_m: tuple[npt.NDArray[np.float64], ...]
    summary: dict[str, Any]
    doorways: DoorwayReadings
    time_span_s: tuple[float, float]
    """The earliest and latest time of any reading of any log, s; (0, 0) without readings."""

    def occupancy(self, lo: int = 0, hi: int | None = None) -> npt.NDArray[np.float64]:
        """Occupancy in [0, 1] (0.5 unknown) of rows lo <= j < hi (default: all), float64."""
        hi = self.grid.height if hi is None else hi
        if not 0 <= lo <= hi <= self.grid.height:
            raise ValueError(f"rows {lo}..{hi} are not within the grid's 0..{self.grid.height}")
        rows = self.state.rows(lo, hi)
        return INTEGRATORS[self.config.integrator.method].occupancy(rows)

    def labels(self, lo: int = 0, hi: int | None = None) -> npt.NDArray[np.int8]:
        """The cells' labels (:class:`sonarmap.decision.Label`) of rows lo <= j < hi (default: all)."""
        return label_cells(self.occupancy(lo, hi), self.config.decision)

    def strips(self, rows: int | None = None) -> Iterator[tuple[int, int]]:
        """Bands of rows (lo, hi) covering the grid from the top (highest y) down, each of
        ``rows`` rows (default: about :data:`STRIP_CELLS` cells) or fewer at the bottom."""
        if rows is not None and rows < 1:
            raise ValueError(f"a strip has at least one row, not {rows}")
        step = rows if rows is not None else max(1, STRIP_CELLS // self.grid.width)
        for hi in range(self.grid.height, 0, -step):
            yield max(0, hi - step), hi



IntegrationFactory = Callable[[GridGeometry, Config], Fusing]
"""``factory(grid, config)``: what runs the kernel over the grid, e.g. on a Dask cluster
(:class:`sonarmap.cluster.ClusterIntegration`); by default this process, ``jobs`` threads."""


def fuse(
    logs: Sequence[str | Path],
    config: Config,
    *,
    skip_bad: bool = False,
    progress: Progress | None = None,
    jobs: int = 1,
    beam_sink: BeamSink | None = None,
    integration: IntegrationFactory | None = None,
) -> FuseResult:
    """Fuse every reading of ``logs``, in order, into one certainty grid.

    Each log is read twice, in chunks (:data:`sonarmap.io.CHUNK_READINGS`): once to
    find the grid's extent, the ring and the accounting, once to fuse; with two fusions
    (:func:`fusions`) a third time, to fuse again given what the first found
    (:mod:`sonarmap.first_pass`; the map is the second's), with the safety radii and
    doorway readings the first computed for each chunk (:class:`sonarmap.refusion.Kept`:
    8 bytes a beam).  Beyond those radii no more than a chunk's beams are held at a time
    (``beam_sink`` takes each chunk's), so memory does not otherwise grow with the logs' length.

    Raises
    ------
    InputError, LogFormatError
        A log is missing, empty or malformed (unless ``skip_bad``), or the grid
        would exceed ``grid.max_cells``.
    """
    options = log_options(config, skip_bad=skip_bad)
    return fuse_sources([functools.partial(iter_log, path, options) for path in logs], config,
                        progress=progress, jobs=jobs, beam_sink=beam_sink, integration=integration)


def fuse_logs(sonar_logs: Sequence[SonarLog], config: Config, *,
              progress: Progress | None = None, jobs: int = 1,
              beam_sink: BeamSink | None = None) -> FuseResult:
    """Fuse the readings of logs already read (see :func:`fuse`), in order."""
    return fuse_sources([functools.partial(iter, [log]) for log in sonar_logs], config,
                        progress=progress, jobs=jobs, beam_sink=beam_sink)


def fuse_sources(sources: Sequence[LogSource], config: Config, *,
                 progress: Progress | None = None, jobs: int = 1,
                 beam_sink: BeamSink | None = None,
                 integration: IntegrationFactory | None = None) -> FuseResult:
    """Fuse the logs that ``sources`` give, in order: the pipeline of :func:`fuse`.

    ``jobs`` threads share the kernel's work; the map is the same bit for bit
    whatever their number (see :mod:`sonarmap.integrate`), or on whatever
    ``integration`` runs it.  ``beam_sink`` is told the logs' time span after
    the survey and given every chunk's beams of the last fusion after the kernel
    has taken them.
    """
    if not sources:
        raise InputError("no logs to fuse")
    facts = [_survey(source, config) for source in sources]
    grid = grid_for(config.grid, _bounds(facts))
    time_span_s = _time_span(facts)
    if beam_sink is not None:
        beam_sink.begin(time_span_s)
    integrator = INTEGRATORS[config.integrator.method]
    # readings the readers gave (rows dropped as malformed never reach the kernel)
    total = sum(f.read - f.skipped["malformed_row"] - f.skipped["malformed_message"] for f in facts)
    passes = fusions(config)
    factory = integration or functools.partial(_in_process, jobs=jobs)
    totals = {"cells": 0.0, "kernel_s": 0.0, "compile_s": 0.0}  # over the passes
    first_pass = None
    kept = Kept()
    for number in range(passes):
        last = number == passes - 1
        chunks = (_interpreted(sources, facts, config, None if last else kept) if first_pass is None
                  else adjusted(kept.again(sources, config), first_pass, config))
        state, doors, used, kernel = _fusion_pass(
            chunks, factory(grid, config), _offset(progress, number, total, passes),
            beam_sink if last else None)
        for key, value in (("cells", kernel.cells), ("kernel_s", kernel.kernel_s),
                           ("compile_s", kernel.compile_s)):
            totals[key] += value
        result = FuseResult(config, grid, state, integrator.layers,
                            tuple(f.path_m for f in facts), {}, doors, time_span_s)
        if not last:
            first_pass = _findings(result)
    return dataclasses.replace(result, summary=_summary(facts, used, len(doors), result, totals,
                                                        passes))


def _interpreted(sources: Sequence[LogSource], facts: Sequence[LogFacts], config: Config,
                 kept: Kept | None) -> Chunks:
    """Every chunk of every log, its beams as the heuristics make them in context (each kept
    in ``kept``, if given, for the next fusion)."""
    for number, (source, log_facts) in enumerate(zip(sources, facts, strict=True)):
        for part in in_context(source(), config.safety_circle.window_s):
            chunk = beams_in_context(part, log_facts.ring, config)
            if kept is not None:
                kept.keep(chunk, number)
            yield chunk, part.stop - part.start


def _fusion_pass(chunks: Chunks, kernel: Fusing, progress: Callable[[int], None] | None,
                 beam_sink: BeamSink | None) -> tuple[TiledState, DoorwayReadings, int, Fusing]:
    """One fusion of every log: the state, the doorway readings, the readings used, the kernel."""
    done = used = 0
    doorways = []
    try:
        for chunk, readings in chunks:
            kernel.integrate(chunk)
            if beam_sink is not None:
                beam_sink.add(chunk)
            used += len(chunk.batch)
            doorways.append(chunk.doorways)
            done += readings
            if progress is not None:
                progress(done)
        state = kernel.finish()
    finally:
        kernel.close()
    return state, join_doorways(doorways), used, kernel


def _offset(progress: Progress | None, number: int, total: int, passes: int
            ) -> Callable[[int], None] | None:
    """``progress`` told of pass ``number``'s readings done, of ``total`` a pass, over all passes."""
    if progress is None:
        return None
    return lambda done: progress(number * total + min(done, total), passes * total)


def fusions(config: Config) -> int:
    """How many times :func:`fuse` fuses the logs: twice with ``safety_circle.known_surfaces``
    (and the circle on) or ``doorway.clear_opening``, the second given the first's findings."""
    twice = ((config.safety_circle.enabled and config.safety_circle.known_surfaces)
             or config.doorway.clear_opening)
    return 2 if twice else 1


def first_fusion(sonar_logs: Sequence[SonarLog], config: Config) -> FirstPass | None:
    """What the first fusion of :func:`fuse_logs` finds, the input of its second (None: one).

    With it, :func:`sonarmap.batch.beams_from_logs` gives the beams the last fusion takes.
    """
    if fusions(config) == 1:
        return None
    once = dataclasses.replace(
        config, safety_circle=dataclasses.replace(config.safety_circle, known_surfaces=False),
        doorway=dataclasses.replace(config.doorway, clear_opening=False))
    return _findings(dataclasses.replace(fuse_logs(sonar_logs, once), config=config))


def _findings(result: FuseResult) -> FirstPass:
    """What a fusion found, for the next: its occupied cells and doorways' openings."""
    openings = _openings(result) if result.config.doorway.clear_opening else None
    return FirstPass(result.grid, _OccupiedRows(result), openings)


def _openings(result: FuseResult) -> Openings:
    """The openings of the doorways ``result`` recognised often enough."""
    config = result.config
    index, _ = cluster_doorways(result.doorways, min_sightings=config.doorway.min_sightings)
    seen = DoorwayReadings(*(getattr(result.doorways, name)[index >= 0]
                             for name in DoorwayReadings.__dataclass_fields__))
    return opening_cells(seen, result.grid, config.sensors.beam_width_rad,
                         config.safety_circle.critical_angle_rad, config.sensors.max_error_m)


class _OccupiedRows:
    """``result``'s cells labelled occupied, rows lo <= j < hi, as ``FirstPass.occupied_rows``.

    The chunks of the second fusion ask for bands of rows that overlap (each reaches as far
    as its beams); each band of :data:`OCCUPIED_STRIP` rows is labelled once and kept as bits.
    """

    def __init__(self, result: FuseResult) -> None:
        self.result = result
        self.strips: dict[int, npt.NDArray[np.uint8]] = {}  # first row / OCCUPIED_STRIP: packed bits

    def __call__(self, lo: int, hi: int) -> npt.NDArray[np.bool_]:
        width, step = self.result.grid.width, OCCUPIED_STRIP
        parts = []
        for strip in range(lo // step, -(-hi // step)):
            if strip not in self.strips:
                first = strip * step
                labels = self.result.labels(first, min(first + step, self.result.grid.height))
                self.strips[strip] = np.packbits(labels == Label.OCCUPIED, axis=1)
            parts.append(np.unpackbits(self.strips[strip], axis=1, count=width).view(np.bool_))
        rows = np.concatenate(parts) if parts else np.zeros((0, width), dtype=np.bool_)
        start = lo - (lo // step) * step
        occupied: npt.NDArray[np.bool_] = rows[start:start + hi - lo]
        return occupied


OCCUPIED_STRIP = 1 << TILE_SHIFT
"""Rows labelled at a time for the second fusion (a tile's height)."""


def _in_process(grid: GridGeometry, config: Config, jobs: int) -> Integration:
    return Integration(unknown_state(config.integrator.method, grid.height, grid.width), grid, config,
                       jobs)


def _survey(source: LogSource, config: Config) -> LogFacts:
    survey = LogSurvey(config)
    for chunk in source():
        survey.add(chunk)
    return survey.finish()


def _bounds(facts: Sequence[LogFacts]) -> tuple[float, float, float, float]:
    """Extent of every beam and robot position (the survey's), for a fitted grid."""
    x0, x1, y0, y1 = zip(*(f.bounds_m for f in facts if f.bounds_m is not None), strict=True)
    return min(x0), max(x1), min(y0), max(y1)


def _time_span(facts: Sequence[LogFacts]) -> tuple[float, float]:
    spans = [f.time_span_s for f in facts if f.time_span_s is not None]
    if not spans:
        return 0.0, 0.0
    return min(first for first, _ in spans), max(last for _, last in spans)


def _label_counts(result: FuseResult) -> dict[str, int]:
    counts: Counter[int] = Counter()
    for lo, hi in result.strips():
        values, numbers = np.unique(result.labels(lo, hi), return_counts=True)
        counts.update(dict(zip(values.tolist(), numbers.tolist(), strict=True)))
    return {label.name.lower(): counts[int(label)] for label in Label}


def _summary(facts: Sequence[LogFacts], used: int, doorways: int, result: FuseResult,
             kernel: dict[str, float], passes: int) -> dict[str, Any]:
    grid, config = result.grid, result.config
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
            "used": used,
            "skipped": dict(sorted(skipped.items())),
            "no_echo_cleared": sum(f.cleared for f in facts),
        },
        "scans": sum(f.scans for f in facts),
        "doorway_readings": doorways,
        "grid": {
            "width": grid.width,
            "height": grid.height,
            "resolution_m": grid.resolution_m,
            "origin_m": [grid.origin_x_m, grid.origin_y_m],
        },
        "tiles": {"side_cells": result.state.tile, "allocated": len(result.state)},
        "labels": _label_counts(result),
        "passes": passes,
        "cells_updated": int(kernel["cells"]),
        "kernel_seconds": round(kernel["kernel_s"], 6),
        "compile_seconds": round(kernel["compile_s"], 6),
        "problems": [p for log in logs for p in log.problems],
        "config": config_to_dict(config),
    }

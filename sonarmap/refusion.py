"""The second fusion of the logs (``safety_circle.known_surfaces``, ``doorway.clear_opening``).

:func:`sonarmap.fuse.fuse_sources` fuses the logs once, then again given what the first
fusion found (:mod:`sonarmap.first_pass`).  The second fusion reads every chunk again, but
takes the safety radii (§4) and doorway readings (§5) the first computed for it
(:class:`Kept`: the same readings in the same context make the same of them, so the heuristics
run once), and adjusts its beams by the findings (:func:`sonarmap.batch.with_findings`), each
beam on its own: no context around a chunk is needed.
"""

from __future__ import annotations

import dataclasses
import zlib
from collections.abc import Callable, Iterable, Iterator, Sequence

import numpy as np

from sonarmap.batch import BeamChunk, DoorwayReadings, FloatArray, kernel_readings, with_findings
from sonarmap.config import Config
from sonarmap.errors import InputError
from sonarmap.first_pass import FirstPass
from sonarmap.readings import SonarLog

LogSource = Callable[[], Iterable[SonarLog]]
"""Gives a log's readings in consecutive chunks, afresh each time it is called."""

Chunks = Iterator[tuple[BeamChunk, int]]
"""A fusion's kernel input, chunk by chunk, each with the readings of the log it came from."""


def beams_again(log: SonarLog, config: Config, safe_radius_m: FloatArray | None,
                doorways: DoorwayReadings | None, fingerprint: int | None) -> BeamChunk:
    """The kernel input of a chunk of a log fused before, given the safety radii and doorway
    readings :func:`sonarmap.batch.beams_in_context` found for it then (the same readings in the same context
    make the same of them: no context, no heuristics again) and the :func:`fingerprint` of its
    beams then; before any first pass's findings.

    Raises :class:`InputError` when the chunk is not the one fused before (``None``: there was
    none; or its beams differ): the log changed between the passes (a recording still being
    written, a file rewritten).
    """
    kernel = kernel_readings(log, config)[0]
    if (safe_radius_m is None or doorways is None or safe_radius_m.size != len(kernel.batch)
            or fingerprint != beams_fingerprint(kernel)):
        raise InputError(f"{log.source}: the log changed while it was read (the second fusion "
                         f"read other readings than the first); fuse it once it is complete")
    return dataclasses.replace(kernel, batch=dataclasses.replace(kernel.batch,
                                                                 safe_radius_m=safe_radius_m),
                               doorways=doorways)


def adjusted(chunks: Chunks, first_pass: FirstPass, config: Config) -> Chunks:
    """``chunks`` adjusted by a first fusion's findings (:func:`sonarmap.batch.with_findings`)."""
    for chunk, readings in chunks:
        yield with_findings(chunk, first_pass, config), readings


class Kept:
    """What the heuristics of one fusion made of every chunk (safety radii, doorway readings),
    for the next fusion of the same chunks: the same readings in the same context, so the same
    interpretation (the §4 bound and the §5 windows cost 9 of 36 µs a reading on the site log at
    0.05 m when both fusions ran them).  It holds 8 bytes a beam (a radius) until the second
    fusion has taken them: the one thing of the first fusion that grows with the log."""

    def __init__(self) -> None:
        self.radii: list[FloatArray | None] = []  # of the beams, chunk by chunk (None: taken)
        self.doorways: list[DoorwayReadings] = []
        self.fingerprints: list[int] = []
        self.logs: list[int] = []  # which of the sources each chunk came from

    def keep(self, chunk: BeamChunk, log_number: int) -> None:
        """Keep ``chunk``'s, a chunk of the ``log_number``-th source."""
        self.radii.append(chunk.batch.safe_radius_m.copy())  # not the view of its context's
        self.doorways.append(chunk.doorways)
        self.fingerprints.append(beams_fingerprint(chunk))
        self.logs.append(log_number)

    def again(self, sources: Sequence[LogSource], config: Config) -> Chunks:
        """The chunks kept, read again (:func:`beams_again`); each chunk's radii are let go once
        it is given out.  A log read with more or fewer chunks than the first time is named."""
        taken = 0
        for number, source in enumerate(sources):
            source_name = ""
            for log in source():
                source_name = log.source
                if not len(log):
                    continue
                mine = taken < len(self.logs) and self.logs[taken] == number
                radii = self.radii[taken] if mine else None
                doorways = self.doorways[taken] if mine else None
                yield beams_again(log, config, radii, doorways,
                                  self.fingerprints[taken] if mine else None), len(log)
                self.radii[taken] = None
                taken += 1
            if taken < len(self.logs) and self.logs[taken] == number:
                name = source_name or f"log {number + 1}"
                raise InputError(f"{name}: the log changed while it was read (the second fusion "
                                 f"read fewer readings than the first); fuse it once it is complete")


def beams_fingerprint(chunk: BeamChunk) -> int:
    """A CRC-32 of what the kernel takes of ``chunk``'s readings (all but the safety radii and
    doorways, which the heuristics make of them): a chunk read again with other readings,
    in any value, is told from the one kept (some 70 bytes a beam, a small fraction of a
    reading's cost)."""
    batch = chunk.batch
    crc = 0
    for values in (chunk.time_s, chunk.sensor, chunk.beam_width_rad, batch.sensor_x_m,
                   batch.sensor_y_m, batch.sensor_yaw_rad, batch.range_m, batch.empty_weight,
                   batch.occ_weight, batch.robot_x_m, batch.robot_y_m):
        crc = zlib.crc32(np.ascontiguousarray(values).tobytes(), crc)
    return crc

"""From logged readings to the kernel's input.

:func:`beams_from_logs` places each transducer in the world (REP 103: x forward,
y left, angles counter-clockwise), applies the REP 117 meaning of non-finite
ranges and the configured no-echo policy, computes the safety circle's M (§4)
when it is enabled, recognises doorways (§5) and exempts them from the circle,
and returns a :class:`BeamBatch` for the cone walker with counts of what was
skipped and the doorway readings.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from sonarmap.chunks import InContext
from sonarmap.config import Config, NoEcho, SafetyBound, SensorConfig
from sonarmap.errors import InputError
from sonarmap.first_pass import FirstPass
from sonarmap.heuristics.doorway import recognised_doorways
from sonarmap.heuristics.safety_circle import safe_radii
from sonarmap.heuristics.surfaces import surface_safe_radii
from sonarmap.readings import RangeKind, SonarLog, classify_ranges, concat_logs
from sonarmap.ring import ring_mounts
from sonarmap.scans import ScanGrouper
from sonarmap.sector import sector_bounds

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class BeamBatch:
    """Readings ready for the kernel, one entry per reading, world frame.

    ``range_m`` is R (finite), ``empty_weight`` and ``occ_weight`` scale f_E and f_O
    (1 for an ordinary echo; 0 occupancy for a no-echo reading that clears its beam),
    the robot position is the d of distance-dependent decay (§2.1), and
    ``safe_radius_m`` is the safety circle's M (§4), +inf when the circle is off.
    """

    sensor_x_m: FloatArray
    sensor_y_m: FloatArray
    sensor_yaw_rad: FloatArray
    range_m: FloatArray
    empty_weight: FloatArray
    occ_weight: FloatArray
    robot_x_m: FloatArray
    robot_y_m: FloatArray
    safe_radius_m: FloatArray

    def __len__(self) -> int:
        return int(self.range_m.size)

    def __getitem__(self, part: slice) -> BeamBatch:
        return BeamBatch(*(getattr(self, name)[part] for name in self.__dataclass_fields__))


@dataclass(frozen=True)
class DoorwayReadings:
    """The readings recognised as doorways (§5), in log order: d3 and its features."""

    time_s: FloatArray
    sensor: npt.NDArray[np.int64]
    point_x_m: FloatArray  # B, where the wall line crosses d3's axis, world frame
    point_y_m: FloatArray
    alpha_deg: FloatArray
    beta_deg: FloatArray
    d_m: FloatArray
    wall_yaw_rad: FloatArray
    distance_m: FloatArray  # from d3's transducer to B along its axis (NaN: not known)

    def __len__(self) -> int:
        return int(self.time_s.size)


@dataclass(frozen=True)
class BeamChunk:
    """The kernel input of one chunk of a log, with what outputs need of each entry."""

    batch: BeamBatch
    time_s: FloatArray  # the reading's log time
    sensor: npt.NDArray[np.int64]  # its transducer
    beam_width_rad: FloatArray  # its ω (the kernel takes ω per call: one call per run of equal ω)
    doorways: DoorwayReadings


@dataclass(frozen=True)
class Ring:
    """The transducers of one log in the ring's counter-clockwise order (§5 needs neighbours)."""

    ids: npt.NDArray[np.int64]  # sorted transducer indices
    rank: npt.NDArray[np.int64]  # each one's place in the ring

    @property
    def count(self) -> int:
        return int(self.ids.size)

    def positions(self, sensor: npt.NDArray[np.int64], source: str) -> npt.NDArray[np.int64]:
        """Each reading's transducer's place in the ring.

        Raises :class:`InputError` for a transducer the first pass did not see: the log
        changed between the two passes (a recording still being written).
        """
        where = np.minimum(np.searchsorted(self.ids, sensor), max(self.ids.size - 1, 0))
        if sensor.size and (self.ids.size == 0 or np.any(self.ids[where] != sensor)):
            raise InputError(f"{source}: the log changed while it was read (a transducer appeared "
                             f"that the first pass did not see); fuse it once it is complete")
        return self.rank[where]


@dataclass(frozen=True)
class LogFacts:
    """What a first pass over one log finds: its accounting, ring, extent and path."""

    read: int  # readings read, skipped ones included
    skipped: Counter[str]  # by reason, malformed rows and REP 117 kinds alike
    cleared: int  # no-echo readings that clear their beam
    scans: int
    ring: Ring
    bounds_m: tuple[float, float, float, float] | None  # of every beam and robot position
    time_span_s: tuple[float, float] | None  # earliest and latest reading time; None: no readings
    path_m: FloatArray  # the robot's path to draw, (n, 2): see LogSurvey
    accounting: SonarLog  # problems, warnings, mount sources, ignored messages


class LogSurvey:
    """The first pass over one log, chunk by chunk: see :class:`LogFacts`.

    The path to draw keeps a position where the robot enters another square of a
    half-cell lattice (and its last position), so that it grows with the distance
    travelled, not with the readings (a ROS 2 recording interpolates a new pose
    for every reading), whatever the chunks; the extent uses every position.
    """

    def __init__(self, config: Config) -> None:
        self.config = config
        self.parts: list[SonarLog] = []
        self.read = self.cleared = 0
        self.skipped: Counter[str] = Counter()
        self.yaw_of: dict[int, float] = {}  # each transducer's mount yaw, first seen
        self.bounds: list[tuple[float, float, float, float]] = []
        self.time_span: tuple[float, float] | None = None
        self.path: list[FloatArray] = []
        self.last_position = np.full(2, np.nan)
        self.scans = ScanGrouper(config.sensors.firing)
        self.scan_count = 0
        self.last_scan = -1

    def add(self, chunk: SonarLog) -> None:
        """Take the next chunk of the log."""
        self.parts.append(chunk.accounting())
        # a damaged MCAP record is counted as one, its readings unknown: not in what was read
        self.read += len(chunk) + chunk.skipped.total() - chunk.skipped["damaged_record"]
        self.skipped.update(chunk.skipped)
        if len(chunk) == 0:
            return
        earliest, latest = float(chunk.time_s.min()), float(chunk.time_s.max())
        if self.time_span is not None:
            earliest, latest = min(earliest, self.time_span[0]), max(latest, self.time_span[1])
        self.time_span = (earliest, latest)
        if chunk.scan is None:
            self.scans.assign(chunk.sensor)
            self.scan_count = self.scans.count
        else:
            changes = np.count_nonzero(np.diff(np.r_[self.last_scan, chunk.scan]))
            self.scan_count += int(changes)
            self.last_scan = int(chunk.scan[-1])
        _, _, yaw = _mounts(chunk, self.config.sensors)
        ids, first = np.unique(chunk.sensor, return_index=True)
        for sensor, where in zip(ids.tolist(), first.tolist(), strict=True):
            self.yaw_of.setdefault(sensor, float(yaw[where]))
        kernel, _, kinds, use = kernel_readings(chunk, self.config)
        self.skipped.update(_skips(kinds, self.config.sensors.no_echo is NoEcho.CLEAR))
        self.cleared += int(np.count_nonzero(kinds[use] != RangeKind.ECHO))
        if len(kernel.batch):
            self.bounds.append(sector_bounds(kernel.batch, kernel.beam_width_rad,
                                             self.config.sensors.max_error_m))
        self.bounds.append((float(chunk.robot_x_m.min()), float(chunk.robot_x_m.max()),
                            float(chunk.robot_y_m.min()), float(chunk.robot_y_m.max())))
        self._extend_path(robot_path(chunk))

    def _extend_path(self, path: FloatArray) -> None:
        square = np.floor(path / (0.5 * self.config.grid.resolution_m))
        before = np.floor(self.last_position[None] / (0.5 * self.config.grid.resolution_m))
        previous = np.vstack([before if self.path else square[:1] + 1.0, square[:-1]])
        self.path.append(path[np.any(square != previous, axis=1)])
        self.last_position = path[-1]

    def finish(self) -> LogFacts:
        ids = np.array(sorted(self.yaw_of), dtype=np.int64)
        yaw = np.mod(np.array([self.yaw_of[i] for i in ids.tolist()]), 2.0 * np.pi)
        rank = np.empty(ids.size, dtype=np.int64)
        rank[np.argsort(yaw, kind="stable")] = np.arange(ids.size)
        bounds = None
        if self.bounds:
            x0, x1, y0, y1 = zip(*self.bounds, strict=True)
            bounds = (min(x0), max(x1), min(y0), max(y1))
        path = np.concatenate(self.path) if self.path else np.empty((0, 2))
        if len(path) and not np.array_equal(path[-1], self.last_position):
            path = np.vstack([path, self.last_position])
        return LogFacts(self.read, self.skipped, self.cleared, self.scan_count, Ring(ids, rank),
                        bounds, self.time_span, path, concat_logs(self.parts))


def beams_in_context(part: InContext, ring: Ring, config: Config,
                     first_pass: FirstPass | None = None) -> BeamChunk:
    """The kernel input of the chunk ``part`` (its context feeds the §4 and §5 heuristics).

    With ``first_pass``, adjusted by its findings (:func:`with_findings`).
    """
    log, sensors, safety_circle = part.log, config.sensors, config.safety_circle
    kernel, (sensor_x, sensor_y, sensor_yaw), kinds, use = kernel_readings(log, config)
    min_range, max_range, beam_width = reading_limits(log, sensors)
    ring_position = ring.positions(log.sensor, log.source)
    if not safety_circle.enabled:
        safe = np.full(len(log), np.inf)
    elif safety_circle.bound is SafetyBound.CIRCLE:
        safe = safe_radii(log.time_s, log.sensor, sensor_x, sensor_y, sensor_yaw, log.range_m,
                          min_range, max_range, beam_width, safety_circle.window_s)
    else:
        safe = surface_safe_radii(log.time_s, ring_position, ring.count, sensor_x, sensor_y,
                                  sensor_yaw, log.range_m, min_range, max_range, beam_width,
                                  safety_circle.window_s, safety_circle.critical_angle_rad,
                                  sensors.max_error_m)
    # the context's own doorways are its chunks'
    door, found = recognised_doorways(log.time_s, ring_position, ring.count, sensor_x, sensor_y,
                                      sensor_yaw, log.range_m, max_range, beam_width,
                                      safety_circle.window_s, config.doorway,
                                      slice(part.start, part.stop))
    if config.doorway.exemption:  # §5: no safety circle where the scan is a doorway
        safe = np.where(door & (kinds == RangeKind.ECHO), np.maximum(safe, log.range_m), safe)
    doorways = DoorwayReadings(log.time_s[door], log.sensor[door], found.point_x_m,
                               found.point_y_m, found.alpha_deg, found.beta_deg, found.d_m,
                               found.wall_yaw_rad, found.distance_m)
    used = np.flatnonzero(use)
    inside = slice(int(np.searchsorted(used, part.start)), int(np.searchsorted(used, part.stop)))
    batch = dataclasses.replace(kernel.batch, safe_radius_m=safe[use])[inside]
    chunk = BeamChunk(batch, kernel.time_s[inside], kernel.sensor[inside],
                      kernel.beam_width_rad[inside], doorways)
    return chunk if first_pass is None else with_findings(chunk, first_pass, config)


def with_findings(chunk: BeamChunk, first_pass: FirstPass, config: Config) -> BeamChunk:
    """``chunk``'s beams (as :func:`beams_in_context` gives them without a first pass) adjusted
    by what a first fusion found: the safety radii of its echoes raised to the surfaces found
    (:mod:`sonarmap.heuristics.known_surfaces`) when ``safety_circle.known_surfaces`` is on, and
    the echoes whose arcs cross the openings of the doorways it recognised put no occupancy
    (:mod:`sonarmap.heuristics.openings`).  Each beam on its own: no context is needed."""
    batch, max_error = chunk.batch, config.sensors.max_error_m
    poses = (batch.sensor_x_m, batch.sensor_y_m, batch.sensor_yaw_rad)
    echo = batch.occ_weight > 0.0  # an echo (a cleared no-echo reading puts no occupancy)
    safe = batch.safe_radius_m
    if config.safety_circle.enabled and config.safety_circle.known_surfaces:
        safe = first_pass.raised_radii(poses, batch.range_m, chunk.beam_width_rad, safe, echo,
                                       max_error)
    crossing = first_pass.crossing_openings(poses, batch.range_m, chunk.beam_width_rad, echo,
                                            max_error)
    occ_weight = np.where(crossing, 0.0, batch.occ_weight)
    return dataclasses.replace(chunk, batch=dataclasses.replace(batch, safe_radius_m=safe,
                                                                occ_weight=occ_weight))


def beams_from_logs(logs: Sequence[SonarLog], config: Config, first_pass: FirstPass | None = None
                    ) -> tuple[list[LogFacts], BeamChunk]:
    """The facts and the whole kernel input of logs already read (each log one chunk); the
    input of a second fusion given the first's findings (:func:`sonarmap.fuse.first_fusion`)."""
    facts, chunks = [], []
    for log in logs:
        survey = LogSurvey(config)
        survey.add(log)
        facts.append(survey.finish())
        if len(log):
            chunks.append(beams_in_context(InContext(log, 0, len(log)), facts[-1].ring, config,
                                           first_pass))
    return facts, join_chunks(chunks)


def join_chunks(chunks: Sequence[BeamChunk]) -> BeamChunk:
    """One chunk of several, in order."""
    if not chunks:
        empty = np.empty(0)
        return BeamChunk(BeamBatch(*[empty] * len(BeamBatch.__dataclass_fields__)), empty,
                         np.empty(0, dtype=np.int64), empty, join_doorways([]))
    return BeamChunk(_joined(BeamBatch, [c.batch for c in chunks]),
                     np.concatenate([c.time_s for c in chunks]),
                     np.concatenate([c.sensor for c in chunks]),
                     np.concatenate([c.beam_width_rad for c in chunks]),
                     join_doorways([c.doorways for c in chunks]))


def join_doorways(parts: Sequence[DoorwayReadings]) -> DoorwayReadings:
    """The doorway readings of several chunks, in order."""
    if not parts:
        empty = np.empty(0)
        return DoorwayReadings(empty, np.empty(0, dtype=np.int64), *[empty] * 7)
    joined: DoorwayReadings = _joined(DoorwayReadings, parts)
    return joined


def _joined(record: Any, parts: Sequence[Any]) -> Any:
    return record(*(np.concatenate([getattr(p, f) for p in parts])
                    for f in record.__dataclass_fields__))


def reading_limits(log: SonarLog, sensors: SensorConfig
                   ) -> tuple[float | FloatArray, float | FloatArray, float | FloatArray]:
    """(min range, max range, beam width ω) for the log's readings: the log's own where it
    states them (a ROS Range does, per message), else the configured ring's."""
    return (sensors.min_range_m if log.min_range_m is None else log.min_range_m,
            sensors.max_range_m if log.max_range_m is None else log.max_range_m,
            sensors.beam_width_rad if log.beam_width_rad is None else log.beam_width_rad)


def kernel_readings(log: SonarLog, config: Config
                    ) -> tuple[BeamChunk, tuple[FloatArray, FloatArray, FloatArray],
                               npt.NDArray[np.int8], npt.NDArray[np.bool_]]:
    """The readings the kernel takes (without safety radii or doorways), every reading's
    transducer pose in the world, the REP 117 kinds and which readings the kernel takes."""
    sensors = config.sensors
    min_range, max_range, beam_width = reading_limits(log, sensors)
    kinds = classify_ranges(log.range_m, min_range, max_range)
    use = (kinds == RangeKind.ECHO) | ((kinds == RangeKind.NO_ECHO)
                                       & (sensors.no_echo is NoEcho.CLEAR))
    poses = _world_poses(log, sensors)
    sensor_x, sensor_y, sensor_yaw = poses
    echo = kinds[use] == RangeKind.ECHO
    batch = BeamBatch(
        sensor_x_m=sensor_x[use],
        sensor_y_m=sensor_y[use],
        sensor_yaw_rad=sensor_yaw[use],
        range_m=np.where(echo, log.range_m[use], np.broadcast_to(max_range, use.shape)[use]),
        empty_weight=np.where(echo, 1.0, sensors.no_echo_weight),
        occ_weight=np.where(echo, 1.0, 0.0),
        robot_x_m=log.robot_x_m[use],
        robot_y_m=log.robot_y_m[use],
        safe_radius_m=np.full(int(np.count_nonzero(use)), np.inf),
    )
    width = np.broadcast_to(np.asarray(beam_width, dtype=np.float64), use.shape)[use]
    return (BeamChunk(batch, log.time_s[use], log.sensor[use], width, join_doorways([])), poses,
            kinds, use)


def _skips(kinds: npt.NDArray[np.int8], clear: bool) -> Counter[str]:
    """Readings the kernel does not take, by REP 117 kind."""
    skipped: Counter[str] = Counter()
    for kind in RangeKind:
        if kind is RangeKind.ECHO or (kind is RangeKind.NO_ECHO and clear):
            continue
        count = int(np.count_nonzero(kinds == kind))
        if count:
            skipped[kind.name.lower()] = count
    return skipped


def transducer_poses(log: SonarLog, sensors: SensorConfig
                     ) -> tuple[FloatArray, FloatArray, FloatArray, npt.NDArray[np.int64], int]:
    """World x, y, yaw of each reading's transducer, its place in the ring's order, the ring size."""
    position, ring_count = _ring_positions(log.sensor, _mounts(log, sensors)[2])
    return (*_world_poses(log, sensors), position, ring_count)


def _mounts(log: SonarLog, sensors: SensorConfig
            ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Each reading's transducer mount x, y, yaw in the robot frame."""
    if log.mount_x_m is None or log.mount_y_m is None or log.mount_yaw_rad is None:
        ring_x, ring_y, ring_yaw = ring_mounts(sensors)
        mx, my, myaw = ring_x[log.sensor], ring_y[log.sensor], ring_yaw[log.sensor]
    else:
        mx, my, myaw = log.mount_x_m, log.mount_y_m, log.mount_yaw_rad
    return mx, my, myaw


def _world_poses(log: SonarLog, sensors: SensorConfig) -> tuple[FloatArray, FloatArray, FloatArray]:
    """World x, y, yaw of each reading's transducer (REP 103)."""
    mx, my, myaw = _mounts(log, sensors)
    cos_t, sin_t = np.cos(log.robot_theta_rad), np.sin(log.robot_theta_rad)
    return (log.robot_x_m + cos_t * mx - sin_t * my, log.robot_y_m + sin_t * mx + cos_t * my,
            log.robot_theta_rad + myaw)


def _ring_positions(sensor: npt.NDArray[np.int64], mount_yaw_rad: FloatArray
                    ) -> tuple[npt.NDArray[np.int64], int]:
    """Each reading's transducer's place in the ring's counter-clockwise order, and the count."""
    ids, first = np.unique(sensor, return_index=True)
    yaw = np.mod(mount_yaw_rad[first], 2.0 * np.pi)
    rank = np.empty(ids.size, dtype=np.int64)
    rank[np.argsort(yaw, kind="stable")] = np.arange(ids.size)
    return rank[np.searchsorted(ids, sensor)], int(ids.size)


def robot_path(log: SonarLog) -> FloatArray:
    """The robot's successive distinct positions, an (n, 2) array."""
    xy = np.column_stack([log.robot_x_m, log.robot_y_m])
    if len(xy) == 0:
        return xy
    moved = np.ones(len(xy), dtype=bool)
    moved[1:] = np.any(xy[1:] != xy[:-1], axis=1)
    return xy[moved]

"""From logged readings to the kernel's input.

:func:`beams_from_logs` places each transducer in the world (REP 103: x forward,
y left, angles counter-clockwise), applies the REP 117 meaning of non-finite
ranges and the configured no-echo policy, computes the safety circle's M (§4)
when it is enabled, recognises doorways (§5) and exempts them from the circle,
and returns a :class:`BeamBatch` for the cone walker with counts of what was
skipped and the doorway readings.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from sonarmap.config import Config, NoEcho, SensorConfig
from sonarmap.heuristics.doorway import doorway_candidates
from sonarmap.heuristics.safety_circle import safe_radii
from sonarmap.readings import RangeKind, SonarLog, classify_ranges
from sonarmap.ring import ring_mounts
from sonarmap.scans import group_scans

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

    def __len__(self) -> int:
        return int(self.time_s.size)


@dataclass(frozen=True)
class Beams:
    """Kernel input for a set of logs, with the accounting of every reading read."""

    batch: BeamBatch
    read: int
    skipped: Counter[str]
    cleared: int
    scans: int
    path_m: tuple[FloatArray, ...]  # per log, an (n, 2) array of the robot's distinct positions
    doorways: DoorwayReadings
    # Per batch entry, for outputs only (the kernel never sees them): the reading's log time
    # and transducer index.
    time_s: FloatArray
    sensor: npt.NDArray[np.int64]
    # Per batch entry: the transducer's beam width ω (the kernel takes it per call, and is
    # called once per run of equal ω).
    beam_width_rad: FloatArray


def beams_from_logs(logs: Sequence[SonarLog], config: Config) -> Beams:
    """World-frame beams for the kernel, in log order; see the module docstring."""
    sensors = config.sensors
    parts: list[BeamBatch] = []
    doorways: list[DoorwayReadings] = []
    times: list[FloatArray] = []
    widths: list[FloatArray] = []
    sensor: list[npt.NDArray[np.int64]] = []
    skipped: Counter[str] = Counter()
    read = cleared = scans = 0
    for log in logs:
        skipped.update(log.skipped)
        read += len(log) + sum(log.skipped.values())
        scan = log.scan if log.scan is not None else group_scans(log.sensor, sensors.firing)
        scans += int(np.unique(scan).size)
        batch, log_skips, log_cleared, log_doorways, use, width = _log_beams(log, config)
        parts.append(batch)
        widths.append(width)
        times.append(log.time_s[use])
        sensor.append(log.sensor[use])
        doorways.append(log_doorways)
        skipped.update(log_skips)
        cleared += log_cleared
    batch = BeamBatch(*(np.concatenate([getattr(p, f) for p in parts])
                        for f in BeamBatch.__dataclass_fields__))
    doors = DoorwayReadings(*(np.concatenate([getattr(p, f) for p in doorways])
                              for f in DoorwayReadings.__dataclass_fields__))
    return Beams(batch, read, skipped, cleared, scans, tuple(robot_path(log) for log in logs), doors,
                 np.concatenate(times), np.concatenate(sensor), np.concatenate(widths))


def reading_limits(log: SonarLog, sensors: SensorConfig
                   ) -> tuple[float | FloatArray, float | FloatArray, float | FloatArray]:
    """(min range, max range, beam width ω) for the log's readings: the log's own where it
    states them (a ROS Range does, per message), else the configured ring's."""
    return (sensors.min_range_m if log.min_range_m is None else log.min_range_m,
            sensors.max_range_m if log.max_range_m is None else log.max_range_m,
            sensors.beam_width_rad if log.beam_width_rad is None else log.beam_width_rad)


def _log_beams(log: SonarLog, config: Config
               ) -> tuple[BeamBatch, Counter[str], int, DoorwayReadings, npt.NDArray[np.bool_],
                          FloatArray]:
    """The log's kernel input, its skips, no-echo count, doorways, which rows were used and
    the beam width ω of each entry of the kernel input."""
    sensors, safety_circle = config.sensors, config.safety_circle
    min_range, max_range, beam_width = reading_limits(log, sensors)
    kinds = classify_ranges(log.range_m, min_range, max_range)
    clear = sensors.no_echo is NoEcho.CLEAR
    use = (kinds == RangeKind.ECHO) | ((kinds == RangeKind.NO_ECHO) & clear)
    skipped: Counter[str] = Counter()
    for kind in RangeKind:
        if kind is RangeKind.ECHO or (kind is RangeKind.NO_ECHO and clear):
            continue
        count = int(np.count_nonzero(kinds == kind))
        if count:
            skipped[kind.name.lower()] = count
    sensor_x, sensor_y, sensor_yaw, position, ring_count = transducer_poses(log, sensors)
    if safety_circle.enabled:
        safe = safe_radii(log.time_s, log.sensor, sensor_x, sensor_y, sensor_yaw, log.range_m,
                          min_range, max_range, beam_width, safety_circle.window_s)
    else:
        safe = np.full(len(log), np.inf)
    candidates = doorway_candidates(log.time_s, position, ring_count, sensor_x, sensor_y,
                                    sensor_yaw, log.range_m, max_range,
                                    safety_circle.window_s, config.doorway.min_depth_m)
    door = candidates.detected(config.doorway)
    if config.doorway.exemption:  # §5: no safety circle where the scan is a doorway
        safe = np.where(door & (kinds == RangeKind.ECHO), np.maximum(safe, log.range_m), safe)
    doorways = DoorwayReadings(log.time_s[door], log.sensor[door], candidates.point_x_m[door],
                               candidates.point_y_m[door], candidates.alpha_deg[door],
                               candidates.beta_deg[door], candidates.d_m[door],
                               candidates.wall_yaw_rad[door])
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
        safe_radius_m=safe[use],
    )
    width = np.broadcast_to(np.asarray(beam_width, dtype=np.float64), use.shape)[use]
    return batch, skipped, int(np.count_nonzero(~echo)), doorways, use, width


def transducer_poses(log: SonarLog, sensors: SensorConfig
                     ) -> tuple[FloatArray, FloatArray, FloatArray, npt.NDArray[np.int64], int]:
    """World x, y, yaw of each reading's transducer, its place in the ring's order, the ring size."""
    if log.mount_x_m is None or log.mount_y_m is None or log.mount_yaw_rad is None:
        ring_x, ring_y, ring_yaw = ring_mounts(sensors)
        mx, my, myaw = ring_x[log.sensor], ring_y[log.sensor], ring_yaw[log.sensor]
    else:
        mx, my, myaw = log.mount_x_m, log.mount_y_m, log.mount_yaw_rad
    position, ring_count = _ring_positions(log.sensor, myaw)
    cos_t, sin_t = np.cos(log.robot_theta_rad), np.sin(log.robot_theta_rad)
    return (log.robot_x_m + cos_t * mx - sin_t * my, log.robot_y_m + sin_t * mx + cos_t * my,
            log.robot_theta_rad + myaw, position, ring_count)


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

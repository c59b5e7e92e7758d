"""Sonar readings as logged, and their turn into kernel input.

A :class:`SonarLog` is what every log reader produces, whatever the file format:
one entry per reading with the robot pose, the transducer and the raw range.
:func:`beams_from_logs` places each transducer in the world (REP 103: x
forward, y left, angles counter-clockwise), applies the REP 117 meaning of
non-finite ranges and the configured no-echo policy, and returns a
:class:`BeamBatch` for the kernel with counts of what was skipped.
"""

from __future__ import annotations

import enum
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from sonarmap.config import NoEcho, SensorConfig
from sonarmap.ring import ring_mounts
from sonarmap.scans import group_scans

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


@dataclass(frozen=True)
class SonarLog:
    """The readings of one log, in log order.

    ``mount_*`` are the transducers' mounts in the robot frame when the log gives
    them (else ``None``: the configured ring applies); ``scan`` groups readings
    fired together when the log says so (else ``None``: the firing scheme decides).
    ``skipped`` counts rows dropped by ``--skip-bad`` and ``problems`` describes
    the first of them.
    """

    source: str
    time_s: FloatArray
    robot_x_m: FloatArray
    robot_y_m: FloatArray
    robot_theta_rad: FloatArray
    sensor: IntArray
    range_m: FloatArray
    mount_x_m: FloatArray | None = None
    mount_y_m: FloatArray | None = None
    mount_yaw_rad: FloatArray | None = None
    scan: IntArray | None = None
    skipped: Counter[str] = field(default_factory=Counter)
    problems: tuple[str, ...] = ()

    def __len__(self) -> int:
        return int(self.range_m.size)


class RangeKind(enum.IntEnum):
    """What a range value means (REP 117 for the non-finite ones)."""

    ECHO = 0
    NO_ECHO = 1  # +inf, or >= max range: nothing returned within range
    TOO_CLOSE = 2  # -inf: an object closer than the sensor can measure
    BELOW_MIN_RANGE = 3  # a finite value under min range: outside the sensor's specification
    ERRONEOUS = 4  # NaN: the sensor reported an error


def classify_ranges(range_m: FloatArray, min_range_m: float, max_range_m: float
                    ) -> npt.NDArray[np.int8]:
    """The :class:`RangeKind` of each range."""
    kinds = np.full(range_m.shape, RangeKind.ECHO, dtype=np.int8)
    kinds[range_m >= max_range_m] = RangeKind.NO_ECHO  # includes +inf
    kinds[range_m < min_range_m] = RangeKind.BELOW_MIN_RANGE
    kinds[range_m == -np.inf] = RangeKind.TOO_CLOSE
    kinds[np.isnan(range_m)] = RangeKind.ERRONEOUS
    return kinds


@dataclass(frozen=True)
class BeamBatch:
    """Readings ready for the kernel, one entry per reading, world frame.

    ``range_m`` is R (finite), ``empty_weight`` and ``occ_weight`` scale f_E and f_O
    (1 for an ordinary echo; 0 occupancy for a no-echo reading that clears its beam),
    and the robot position is the d of distance-dependent decay (§2.1).
    """

    sensor_x_m: FloatArray
    sensor_y_m: FloatArray
    sensor_yaw_rad: FloatArray
    range_m: FloatArray
    empty_weight: FloatArray
    occ_weight: FloatArray
    robot_x_m: FloatArray
    robot_y_m: FloatArray

    def __len__(self) -> int:
        return int(self.range_m.size)

    def __getitem__(self, part: slice) -> BeamBatch:
        return BeamBatch(*(getattr(self, name)[part] for name in self.__dataclass_fields__))


@dataclass(frozen=True)
class Beams:
    """Kernel input for a set of logs, with the accounting of every reading read."""

    batch: BeamBatch
    read: int
    skipped: Counter[str]
    cleared: int
    scans: int
    path_m: tuple[FloatArray, ...]  # per log, an (n, 2) array of the robot's distinct positions


def beams_from_logs(logs: Sequence[SonarLog], sensors: SensorConfig) -> Beams:
    """World-frame beams for the kernel, in log order; see the module docstring."""
    parts: list[BeamBatch] = []
    skipped: Counter[str] = Counter()
    read = cleared = scans = 0
    for log in logs:
        skipped.update(log.skipped)
        read += len(log) + sum(log.skipped.values())
        scan = log.scan if log.scan is not None else group_scans(log.sensor, sensors.firing)
        scans += int(np.unique(scan).size)
        batch, log_skips, log_cleared = _log_beams(log, sensors)
        parts.append(batch)
        skipped.update(log_skips)
        cleared += log_cleared
    fields = BeamBatch.__dataclass_fields__
    batch = BeamBatch(*(np.concatenate([getattr(p, f) for p in parts]) for f in fields))
    return Beams(batch, read, skipped, cleared, scans, tuple(robot_path(log) for log in logs))


def _log_beams(log: SonarLog, sensors: SensorConfig) -> tuple[BeamBatch, Counter[str], int]:
    kinds = classify_ranges(log.range_m, sensors.min_range_m, sensors.max_range_m)
    clear = sensors.no_echo is NoEcho.CLEAR
    use = (kinds == RangeKind.ECHO) | ((kinds == RangeKind.NO_ECHO) & clear)
    skipped: Counter[str] = Counter()
    for kind in RangeKind:
        if kind is RangeKind.ECHO or (kind is RangeKind.NO_ECHO and clear):
            continue
        count = int(np.count_nonzero(kinds == kind))
        if count:
            skipped[kind.name.lower()] = count
    if log.mount_x_m is None or log.mount_y_m is None or log.mount_yaw_rad is None:
        ring_x, ring_y, ring_yaw = ring_mounts(sensors)
        mx, my, myaw = ring_x[log.sensor], ring_y[log.sensor], ring_yaw[log.sensor]
    else:
        mx, my, myaw = log.mount_x_m, log.mount_y_m, log.mount_yaw_rad
    cos_t, sin_t = np.cos(log.robot_theta_rad), np.sin(log.robot_theta_rad)
    echo = kinds[use] == RangeKind.ECHO
    batch = BeamBatch(
        sensor_x_m=(log.robot_x_m + cos_t * mx - sin_t * my)[use],
        sensor_y_m=(log.robot_y_m + sin_t * mx + cos_t * my)[use],
        sensor_yaw_rad=(log.robot_theta_rad + myaw)[use],
        range_m=np.where(echo, log.range_m[use], sensors.max_range_m),
        empty_weight=np.where(echo, 1.0, sensors.no_echo_weight),
        occ_weight=np.where(echo, 1.0, 0.0),
        robot_x_m=log.robot_x_m[use],
        robot_y_m=log.robot_y_m[use],
    )
    return batch, skipped, int(np.count_nonzero(~echo))


def robot_path(log: SonarLog) -> FloatArray:
    """The robot's successive distinct positions, an (n, 2) array."""
    xy = np.column_stack([log.robot_x_m, log.robot_y_m])
    if len(xy) == 0:
        return xy
    moved = np.ones(len(xy), dtype=bool)
    moved[1:] = np.any(xy[1:] != xy[:-1], axis=1)
    return xy[moved]

"""Sonar readings as logged: what every log reader produces, whatever the file format.

A :class:`SonarLog` holds one entry per reading with the robot pose, the
transducer and the raw range; :func:`classify_ranges` gives the REP 117 meaning
of each range.  :mod:`sonarmap.batch` turns logs into the kernel's input.
"""

from __future__ import annotations

import dataclasses
import enum
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


@dataclass(frozen=True)
class SonarLog:
    """The readings of one log, in log order.

    ``mount_*`` are the transducers' mounts in the robot frame when the log gives
    them (else ``None``: the configured ring applies); ``scan`` groups readings
    fired together when the log says so (else ``None``: the firing scheme decides).
    ``beam_width_rad``, ``min_range_m`` and ``max_range_m`` are the transducer's
    ω and range limits for each reading when the log states them (a ROS
    ``sensor_msgs/Range`` does), else ``None``: the configured values apply.
    ``skipped`` counts readings dropped (rows by ``--skip-bad``, messages that
    could not be used) and ``problems`` describes the first of them;
    ``mount_sources`` says where each transducer's mount came from (sensor,
    source), ``ignored_messages`` counts by schema the messages of a recording
    that are neither readings nor poses (not readings, so not in ``skipped``),
    and ``warnings`` are things the user should know about the file (e.g. a
    recording cut short).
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
    beam_width_rad: FloatArray | None = None
    min_range_m: FloatArray | None = None
    max_range_m: FloatArray | None = None
    skipped: Counter[str] = field(default_factory=Counter)
    problems: tuple[str, ...] = ()
    mount_sources: tuple[tuple[int, str], ...] = ()
    ignored_messages: Counter[str] = field(default_factory=Counter)
    warnings: tuple[str, ...] = ()

    def __len__(self) -> int:
        return int(self.range_m.size)

    def readings(self, part: slice) -> SonarLog:
        """The readings of ``part`` (with the same source), without the log's accounting."""
        columns: dict[str, Any] = {name: None if (values := getattr(self, name)) is None
                                   else values[part] for name in READING_FIELDS}
        return SonarLog(self.source, **columns)

    def accounting(self) -> SonarLog:
        """The log's accounting (skips, problems, mounts, ignored messages, warnings), no readings."""
        return dataclasses.replace(self.readings(slice(0, 0)), skipped=self.skipped,
                                   problems=self.problems, mount_sources=self.mount_sources,
                                   ignored_messages=self.ignored_messages, warnings=self.warnings)


READING_FIELDS = ("time_s", "robot_x_m", "robot_y_m", "robot_theta_rad", "sensor", "range_m",
                  "mount_x_m", "mount_y_m", "mount_yaw_rad", "scan", "beam_width_rad",
                  "min_range_m", "max_range_m")
"""The per-reading arrays of a :class:`SonarLog` (the other fields are the log's accounting)."""


def concat_logs(parts: Sequence[SonarLog]) -> SonarLog:
    """One log of ``parts`` (consecutive pieces of one log), readings and accounting joined.

    An optional column must be present in every part or in none.
    """
    if not parts:
        raise ValueError("no parts to join")
    columns: dict[str, Any] = {}
    for name in READING_FIELDS:
        values = [getattr(part, name) for part in parts]
        present = [v is not None for v in values]
        if any(present) and not all(present):
            raise ValueError(f"{parts[0].source}: column {name} is in some parts only")
        columns[name] = np.concatenate(values) if all(present) else None
    mounts: dict[int, str] = {}
    for part in parts:
        mounts.update(part.mount_sources)
    return SonarLog(
        parts[0].source, **columns,
        skipped=sum((part.skipped for part in parts), Counter()),
        problems=tuple(p for part in parts for p in part.problems),
        mount_sources=tuple(sorted(mounts.items())),
        ignored_messages=sum((part.ignored_messages for part in parts), Counter()),
        warnings=tuple(w for part in parts for w in part.warnings),
    )


class RangeKind(enum.IntEnum):
    """What a range value means (REP 117 for the non-finite ones)."""

    ECHO = 0
    NO_ECHO = 1  # +inf, or >= max range: nothing returned within range
    TOO_CLOSE = 2  # -inf: an object closer than the sensor can measure
    BELOW_MIN_RANGE = 3  # a finite value under min range: outside the sensor's specification
    ERRONEOUS = 4  # NaN: the sensor reported an error


def classify_ranges(range_m: FloatArray, min_range_m: float | FloatArray,
                    max_range_m: float | FloatArray) -> npt.NDArray[np.int8]:
    """The :class:`RangeKind` of each range (limits: one for all, or one per reading)."""
    kinds = np.full(range_m.shape, RangeKind.ECHO, dtype=np.int8)
    kinds[range_m >= max_range_m] = RangeKind.NO_ECHO  # includes +inf
    kinds[range_m < min_range_m] = RangeKind.BELOW_MIN_RANGE
    kinds[range_m == -np.inf] = RangeKind.TOO_CLOSE
    kinds[np.isnan(range_m)] = RangeKind.ERRONEOUS
    return kinds

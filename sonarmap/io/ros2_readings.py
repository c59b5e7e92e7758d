"""The second pass over a ROS 2 recording: its Range readings in stamp order, with their poses.

The first pass (:class:`~sonarmap.io.ros2_mcap.Ros2Collector`) keeps the poses
and transforms and decides the pose source, the base frame and each
transducer's index and mount (:class:`FirstPass`); only then can a reading be
placed, so the readings are read in a second pass over the file, and given out
as they come, in chunks: memory holds the poses (32 bytes each), a chunk, and the
readings of one reorder window.

Order
    A reading's time is its ``header.stamp``, and readings must come out with
    non-decreasing times.  Messages are recorded in log-time (arrival) order, and
    their stamps nearly follow it: topics of different latency interleave a
    little out of stamp order.  A reading waits in a buffer until a reading
    stamped more than ``ros.reorder_window_s`` (default 1 s) later has come; the
    buffer gives out its readings in stamp order (equal stamps in arrival order),
    so when no stamp lags the latest one by more than the window, the readings
    are exactly those of sorting the whole file by stamp.  A reading stamped
    before one already given out cannot be placed in order: it is skipped and
    counted (``late_stamp``), with a warning to raise the window.

    The window runs on the stamps themselves, not on log times: a recording
    whose stamps are offset from its log times (another machine's clock, or
    simulated time recorded against the wall clock) is reordered just as well.
    Readings outside the pose timeline and of transducers without a mount are
    counted on arrival and never enter the buffer, so a stray stamp far outside
    the recording cannot hold back or make late the others.  The default 1 s is
    ten periods of a 10 Hz sonar and far beyond a Range driver's latency (a few
    ms to tens of ms), at the cost of one second of readings in memory; tf2's
    transform buffer keeps 10 s (``BUFFER_CORE_DEFAULT_CACHE_TIME``), the most a
    ROS consumer of these stamps would wait.
"""

from __future__ import annotations

import dataclasses
import heapq
from array import array
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sonarmap.config import SensorConfig
from sonarmap.errors import InputError
from sonarmap.io.mcap_records import McapMessage
from sonarmap.io.ros2_poses import PoseChoice
from sonarmap.io.ros2_transducers import Placement, Transducer
from sonarmap.readings import SonarLog

MAX_BEAM_WIDTH_RAD = np.pi / 2  # as sensors.beam_width_deg: the cone walker's bound

RangeReading = tuple[int, int, float, float, float, float]
"""A Range message's reading: transducer (its place in :attr:`FirstPass.transducers`),
``header.stamp`` (ns), range, field_of_view, min_range, max_range."""

ReadingOf = Callable[[McapMessage], RangeReading | None]
"""The reading of a message the first pass counted as a reading, else None."""


@dataclass(frozen=True)
class FirstPass:
    """What the first pass decided, and its accounting (skips, problems, warnings)."""

    path: Path
    pose: PoseChoice
    transducers: tuple[Transducer, ...]
    placements: tuple[Placement | None, ...]
    sensors: SensorConfig
    reorder_window_ns: int
    skipped: Counter[str]
    problems: tuple[str, ...]
    warnings: tuple[str, ...]


class Ros2Readings:
    """The second pass: takes a recording's messages again, gives its readings in stamp order.

    Like every collector: :meth:`accept` each message, :meth:`take` the
    ``pending`` readings when enough have come, :meth:`finish` for the rest and
    the file's accounting.
    """

    def __init__(self, first: FirstPass, reading_of: ReadingOf) -> None:
        self.first = first
        self._reading_of = reading_of
        span = first.pose.span_ns()
        self._start: float = -np.inf if span is None else span[0]  # ns
        self._end: float = np.inf if span is None else span[1]
        self._placed = [p is not None for p in first.placements]
        self._index = np.array([p.index if p else -1 for p in first.placements], dtype=np.int64)
        self._mounts = np.array([(p.mount.x_m, p.mount.y_m, p.mount.yaw_rad) if p else (0.0, 0.0, 0.0)
                                 for p in first.placements], dtype=np.float64).reshape(-1, 3)
        self._window_ns = first.reorder_window_ns
        self._buffer: list[tuple[int, int, int, float, float, float, float]] = []  # a heap
        self._arrived = 0
        self._newest: float = -np.inf  # the latest stamp that entered the buffer
        self._last_out: float = -np.inf  # the stamp of the reading given out last
        self.skipped: Counter[str] = Counter()
        self.given = 0
        self.warnings = dict.fromkeys(first.warnings)  # ordered, without repeats
        self._clear()

    def _clear(self) -> None:
        self._stamp_ns: array[int] = array("q")
        self._which: array[int] = array("q")
        self._range_m: array[float] = array("d")
        self._limits: array[float] = array("d")  # field_of_view, min_range, max_range per reading

    def accept(self, message: McapMessage) -> bool:
        """Take ``message`` if it is a reading (the first pass counted it so); False otherwise."""
        reading = self._reading_of(message)
        if reading is None:
            return False
        which, stamp_ns, range_m, fov, low, high = reading
        if not self._start <= stamp_ns <= self._end:
            self.skipped["outside_pose_timeline"] += 1
        elif not self._placed[which]:
            self.skipped["no_mount"] += 1
        elif stamp_ns < self._last_out:
            self.skipped["late_stamp"] += 1
        else:
            heapq.heappush(self._buffer, (stamp_ns, self._arrived, which, range_m, fov, low, high))
            self._arrived += 1
            if stamp_ns > self._newest:
                self._newest = stamp_ns
                self._give_out(stamp_ns - self._window_ns)
        return True

    def _give_out(self, before_ns: float) -> None:
        """Move the buffered readings stamped before ``before_ns`` to the pending ones."""
        buffer = self._buffer
        while buffer and buffer[0][0] < before_ns:
            stamp_ns, _, which, range_m, fov, low, high = heapq.heappop(buffer)
            self._stamp_ns.append(stamp_ns)
            self._which.append(which)
            self._range_m.append(range_m)
            self._limits.extend((fov, low, high))
            self._last_out = stamp_ns

    def second_pass(self) -> None:
        """None: this is the second pass."""
        return None

    @property
    def pending(self) -> int:
        """Readings given out of the buffer and not yet taken."""
        return len(self._range_m)

    def take(self) -> SonarLog:
        """The pending readings, placed (without the file's accounting)."""
        log = self._chunk()
        self._clear()
        return log

    def finish(self) -> SonarLog:
        """The rest of the readings, with the file's accounting; InputError if none was usable."""
        self._give_out(np.inf)
        skipped = self.first.skipped + self.skipped
        if self.given + self.pending == 0:
            raise InputError(self._nothing_usable(skipped))
        log = self._chunk()
        self._clear()
        late = self.skipped["late_stamp"]
        if late:
            self.warnings[f"{late:,} Range readings are stamped more than ros.reorder_window_s "
                          f"({self._window_ns / 1e9:g} s) before readings already given out in "
                          f"stamp order; they are skipped (late_stamp): raise "
                          f"ros.reorder_window_s to keep them"] = None
        first = self.first
        sources = tuple(sorted((p.index, f"{t.frame or t.topic} on {t.topic}: {p.source}")
                               for t, p in zip(first.transducers, first.placements, strict=True)
                               if p is not None))
        return dataclasses.replace(log, skipped=skipped, problems=first.problems,
                                   mount_sources=sources,
                                   warnings=(*self.warnings, *first.pose.notes))

    def _chunk(self) -> SonarLog:
        stamp_ns = np.frombuffer(self._stamp_ns, dtype=np.int64)
        which = np.frombuffer(self._which, dtype=np.int64)
        limits = np.frombuffer(self._limits, dtype=np.float64).reshape(-1, 3)
        self.given += stamp_ns.size
        x, y, theta, _ = self.first.pose.at(stamp_ns)
        beam_width, min_range, max_range = self._checked_limits(limits, which)
        mounts = self._mounts
        return SonarLog(
            source=str(self.first.path), time_s=stamp_ns / 1e9, robot_x_m=x, robot_y_m=y,
            robot_theta_rad=theta, sensor=self._index[which],
            range_m=np.frombuffer(self._range_m, dtype=np.float64).copy(),
            mount_x_m=mounts[which, 0], mount_y_m=mounts[which, 1], mount_yaw_rad=mounts[which, 2],
            beam_width_rad=beam_width, min_range_m=min_range, max_range_m=max_range)

    def _checked_limits(self, limits: Any, which: Any) -> tuple[Any, Any, Any]:
        """Per-reading ω, min and max range; values a Range cannot mean fall back to sensors.*."""
        sensors = self.first.sensors
        fov, low, high = (limits[:, k].copy() for k in range(3))
        bad_fov = ~(np.isfinite(fov) & (fov > 0) & (fov < MAX_BEAM_WIDTH_RAD))
        bad_limits = ~(np.isfinite(low) & np.isfinite(high) & (low >= 0) & (high > 0) & (high >= low))
        fov[bad_fov] = sensors.beam_width_rad
        low[bad_limits], high[bad_limits] = sensors.min_range_m, sensors.max_range_m
        frames = self.first.transducers
        for mask, what, keys in ((bad_fov, "field_of_view", "sensors.beam_width_deg"),
                                 (bad_limits, "min_range/max_range",
                                  "sensors.min_range_m/max_range_m")):
            for k in np.unique(which[mask]):
                t = frames[int(k)]
                self.warnings[f"Range frame {t.frame or t.topic} on {t.topic}: {what} cannot be "
                              f"used as it is; the configured {keys} apply"] = None
        return fov, low, high

    def _nothing_usable(self, skipped: Counter[str]) -> str:
        pose = self.first.pose
        why = ", ".join(f"{reason} {count:,}" for reason, count in skipped.most_common())
        text = f"{self.first.path}: no usable Range readings ({why})"
        if skipped["outside_pose_timeline"]:
            text += f"; the pose ({pose.description}) spans {pose.span_text()}"
        return text


__all__ = ["FirstPass", "RangeReading", "ReadingOf", "Ros2Readings"]

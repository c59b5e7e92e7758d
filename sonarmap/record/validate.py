"""The checks a reading passes before it is recorded: the CSV contract's, and the clock's.

A recording must stay readable by ``fuse``: every value finite where the
contract wants it, ranges that are metres or REP 117's ±inf and NaN, known
transducers, the same columns throughout, and time that never goes backwards.
:class:`ReadingGuard` turns anything else into a :class:`Problem`, and the
reading is skipped, never written.

Clock jumps (a device's own clock, ``--stamp device``): a reading earlier than
the last one recorded is skipped; :data:`CLOCK_CONFIRM` such readings in a row
mean the device restarted its clock, and from then on its times are shifted so
that they continue from the last recorded time (said once, in a note).  A
reading more than :data:`MAX_CLOCK_STEP_S` ahead is skipped as a glitch unless
the next readings confirm it (then time really did leap, and it is kept).
"""

from __future__ import annotations

import math
from dataclasses import replace

from sonarmap.config import SensorConfig
from sonarmap.record.protocols.base import Problem, Reading

MAX_POSITION_M = 1e6  # |x|, |y| beyond this is a wild odometry value, not a place
MAX_MOUNT_M = 100.0
MAX_CLOCK_STEP_S = 3600.0
CLOCK_CONFIRM = 3


class ReadingGuard:
    """Accepts or rejects readings one by one, in arrival order."""

    def __init__(self, sensors: SensorConfig) -> None:
        self.sensors = sensors
        self.last_time = -math.inf
        self.last_scan = -1
        self.offset_s = 0.0
        self.shape: tuple[bool, bool] | None = None  # (has mounts, has scan) of the first reading
        self._behind = 0
        self._ahead = 0

    def check(self, reading: Reading) -> tuple[Reading | None, Problem | None, str | None]:
        """(the reading to record or None, why it was skipped, a note for the user)."""
        problem = self._values(reading)
        if problem is not None:
            return None, problem, None
        note = None
        time_s = reading.time_s + self.offset_s
        if time_s < self.last_time:
            self._ahead = 0
            self._behind += 1
            if self._behind < CLOCK_CONFIRM:
                return None, Problem("clock_jump", f"time {reading.time_s!r} s is before the last "
                                                   f"reading's {self.last_time - self.offset_s!r} s"), None
            self.offset_s = self.last_time - reading.time_s
            time_s = self.last_time
            note = (f"the device clock went back {CLOCK_CONFIRM} times in a row (a restart?); its "
                    f"times from now on are shifted by {self.offset_s:+.3f} s")
        elif self.last_time > -math.inf and time_s - self.last_time > MAX_CLOCK_STEP_S:
            self._ahead += 1
            if self._ahead < CLOCK_CONFIRM:
                return None, Problem("clock_jump", f"time {reading.time_s!r} s is more than "
                                                   f"{MAX_CLOCK_STEP_S:g} s after the last reading's "
                                                   f"{self.last_time - self.offset_s!r} s"), None
            note = f"the device clock leapt {time_s - self.last_time:.3f} s forward"
        self._behind = self._ahead = 0
        if reading.scan is not None:
            self.last_scan = reading.scan
        self.last_time = time_s
        if self.shape is None:
            self.shape = (reading.mount is not None, reading.scan is not None)
        if time_s != reading.time_s:
            reading = replace(reading, time_s=time_s)
        return reading, None, note

    def _values(self, r: Reading) -> Problem | None:
        where = f"sensor {r.sensor} at {r.time_s!r} s"
        shape = (r.mount is not None, r.scan is not None)
        if self.shape is not None and shape != self.shape:
            def names(s: tuple[bool, bool]) -> str:
                return "+".join(["pose, sensor, range", *(["mounts"] if s[0] else []),
                                 *(["scan"] if s[1] else [])])
            return Problem("columns_changed", f"{where}: has {names(shape)}, but the recording "
                                              f"has {names(self.shape)}")
        if not math.isfinite(r.time_s):
            return Problem("out_of_range", f"{where}: time {r.time_s!r} is not finite")
        for name, value in (("x", r.x_m), ("y", r.y_m)):
            if not math.isfinite(value) or abs(value) > MAX_POSITION_M:
                return Problem("out_of_range", f"{where}: {name} = {value!r} m is not a position "
                                               f"(finite, within {MAX_POSITION_M:g} m)")
        if not math.isfinite(r.theta_rad):
            return Problem("out_of_range", f"{where}: theta = {r.theta_rad!r} is not finite")
        if math.isfinite(r.range_m) and r.range_m < 0:
            return Problem("out_of_range", f"{where}: range {r.range_m!r} m is negative (use -inf "
                                           f"for 'too close', REP 117)")
        if r.sensor < 0:
            return Problem("out_of_range", f"{where}: negative transducer index")
        if r.mount is None and r.sensor >= self.sensors.count:
            return Problem("out_of_range", f"{where}: unknown transducer: the configured ring has "
                                           f"{self.sensors.count} (0..{self.sensors.count - 1})")
        if r.mount is not None and not all(math.isfinite(v) for v in r.mount) or (
                r.mount is not None and max(abs(r.mount[0]), abs(r.mount[1])) > MAX_MOUNT_M):
            return Problem("out_of_range", f"{where}: mount {r.mount!r} is not a place on a robot")
        if r.scan is not None and (r.scan < 0 or r.scan < self.last_scan):
            return Problem("out_of_range", f"{where}: scan {r.scan} is negative or below the last "
                                           f"scan {self.last_scan}")
        return None


__all__ = ["CLOCK_CONFIRM", "MAX_CLOCK_STEP_S", "ReadingGuard"]

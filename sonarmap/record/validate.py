"""The checks a reading passes before it is recorded: the CSV contract's, the clock's, the scan's.

A recording must stay readable by ``fuse``: every value finite where the
contract wants it, ranges that are metres or REP 117's ±inf and NaN, known
transducers, the same columns throughout, and time and scan numbers that never
go backwards.  :class:`ReadingGuard` turns a bad value into a :class:`Problem`
and the reading is skipped, never written.

Time and scan discontinuities are judged, not dropped.  A reading whose time
(``--stamp device``) or scan number goes back, or whose time leaps ahead, is
*held* (at most :data:`CLOCK_CONFIRM` readings) until the following readings
decide what happened:

- they continue from the held reading: the device really restarted its clock
  (or its scan count), or its time really leapt.  The held readings and all
  later ones are written; after a restart they are shifted to continue from the
  last recorded time (one recent step later) and scan (one later).  Counted as a
  ``clock_restart``, ``scan_restart`` or ``clock_leap`` event, said once in a note;
- they continue from the last recorded reading instead: the held reading was a
  glitch (a garbled time), skipped and counted as ``clock_jump``.

A forward step is a leap when it is more than :data:`LEAP_FACTOR` times the
median of the recent steps and more than :data:`MIN_LEAP_S` (before enough
steps are known: more than :data:`MAX_CLOCK_STEP_S`), so a single garbled time
a few hundred seconds ahead cannot shift every later reading.  Readings still
held when the recording ends (:meth:`ReadingGuard.finish`) had no confirmation
and are counted as ``clock_jump``.
"""

from __future__ import annotations

import math
import statistics
from collections import deque
from dataclasses import dataclass, field, replace

from sonarmap.config import SensorConfig
from sonarmap.record.protocols.base import Problem, Reading

MAX_POSITION_M = 1e6  # |x|, |y| beyond this is a wild odometry value, not a place
MAX_MOUNT_M = 100.0
MAX_TIME_S = 1.8e10  # MCAP log times are u64 nanoseconds: 2**64 ns is 1.8e10 s (the year 2554)
MAX_CLOCK_STEP_S = 3600.0  # a step this long is a leap even before the step size is known
CLOCK_CONFIRM = 3  # readings, the odd one included, that make a restart or a leap real
LEAP_FACTOR = 20.0  # a leap: this many recent median steps ...
MIN_LEAP_S = 5.0  # ... and at least this long (a device pausing a few seconds is no leap)
RECENT_STEPS = 32  # the time steps the median is taken over
MIN_STEPS = 4  # steps needed before the median is trusted


@dataclass
class Checked:
    """What one call of the guard decided: readings to record (in order), skips, notes, events."""

    readings: list[Reading] = field(default_factory=list)
    problems: list[Problem] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    events: list[str] = field(default_factory=list)  # clock_restart, scan_restart, clock_leap


class ReadingGuard:
    """Accepts, holds or rejects readings one by one, in arrival order; see the module docstring."""

    def __init__(self, sensors: SensorConfig) -> None:
        self.sensors = sensors
        self.last_time = -math.inf  # of the last recorded reading, shifted
        self.last_scan: int | None = None
        self.offset_s = 0.0  # added to the device's times after a clock restart
        self.scan_offset = 0  # added to the device's scan numbers after a scan restart
        self.shape: tuple[bool, bool] | None = None  # (has mounts, has scan) of the first reading
        self.held: list[Reading] = []  # as received, not shifted
        self._steps: deque[float] = deque(maxlen=RECENT_STEPS)

    def check(self, reading: Reading) -> Checked:
        """Judge ``reading``: what to record now (held readings too, once decided)."""
        out = Checked()
        problem = self._values(reading)
        if problem is not None:
            out.problems.append(problem)
            return out
        if self.shape is None:
            self.shape = (reading.mount is not None, reading.scan is not None)
        shifted = self._shifted(reading)
        if self._follows(shifted, self.last_time, self.last_scan):
            for glitch in self.held:
                out.problems.append(Problem("clock_jump", self._odd(glitch)))
            self.held.clear()
            self._record(shifted, out)
        elif not self.held or self._follows(reading, self.held[-1].time_s, self.held[-1].scan):
            self.held.append(reading)
            if len(self.held) >= CLOCK_CONFIRM:
                self._confirm(out)
        elif len(self.held) == 1:  # a lone odd reading, then one fitting neither: the first was odd
            out.problems.append(Problem("clock_jump", self._odd(self.held[0])))
            self.held = [reading]
        else:
            out.problems.append(Problem("clock_jump", self._odd(reading)))
        return out

    def finish(self) -> Checked:
        """The end of the recording: readings still held had no confirmation."""
        out = Checked()
        for glitch in self.held:
            out.problems.append(Problem("clock_jump", self._odd(glitch) + "; not confirmed "
                                        "before the recording ended"))
        self.held.clear()
        return out

    # --- time and scan -------------------------------------------------------------------------

    def _shifted(self, r: Reading) -> Reading:
        scan = None if r.scan is None else r.scan + self.scan_offset
        if self.offset_s == 0.0 and scan == r.scan:
            return r
        return replace(r, time_s=r.time_s + self.offset_s, scan=scan)

    def _follows(self, r: Reading, time_s: float, scan: int | None) -> bool:
        """Whether ``r`` continues a timeline whose last reading was at ``time_s``, ``scan``."""
        if time_s == -math.inf:
            return True
        step = r.time_s - time_s
        if step < 0 or self._is_leap(step):
            return False
        return r.scan is None or scan is None or r.scan >= scan

    def _is_leap(self, step_s: float) -> bool:
        if step_s > MAX_CLOCK_STEP_S:
            return True
        if len(self._steps) < MIN_STEPS:
            return False
        return step_s > MIN_LEAP_S and step_s > LEAP_FACTOR * statistics.median(self._steps)

    def _confirm(self, out: Checked) -> None:
        first = self.held[0]
        step = statistics.median(self._steps) if self._steps else 0.0
        if first.time_s + self.offset_s < self.last_time:
            self.offset_s = self.last_time + step - first.time_s
            out.events.append("clock_restart")
            out.notes.append(f"the device clock went back ({first.time_s!r} s after "
                             f"{self.last_time!r} s) and the next readings agree: a restart; its "
                             f"times from now on are shifted by {self.offset_s:+.3f} s")
        elif self.last_time > -math.inf and first.time_s + self.offset_s > self.last_time:
            leap = first.time_s + self.offset_s - self.last_time
            if self._is_leap(leap):
                out.events.append("clock_leap")
                out.notes.append(f"the device clock leapt {leap:.3f} s forward and the next "
                                 f"readings agree: kept")
        if (first.scan is not None and self.last_scan is not None
                and first.scan + self.scan_offset < self.last_scan):
            out.events.append("scan_restart")
            out.notes.append(f"the device's scan count went back ({first.scan} after "
                             f"{self.last_scan - self.scan_offset}) and the next readings agree: "
                             f"a restart; its scans from now on are shifted by "
                             f"{self.last_scan + 1 - first.scan:+d}")
            self.scan_offset = self.last_scan + 1 - first.scan
        held, self.held = self.held, []
        for reading in held:
            self._record(self._shifted(reading), out)

    def _record(self, r: Reading, out: Checked) -> None:
        if self.last_time > -math.inf and r.time_s > self.last_time:
            self._steps.append(r.time_s - self.last_time)
        self.last_time = max(self.last_time, r.time_s)
        if r.scan is not None:
            self.last_scan = r.scan
        out.readings.append(r)

    def _odd(self, r: Reading) -> str:
        shifted = self._shifted(r)
        what = (f"time {r.time_s!r} s" + (f" (scan {r.scan})" if r.scan is not None else ""))
        last = (f"the last recorded reading's {self.last_time - self.offset_s!r} s"
                + (f" (scan {self.last_scan - self.scan_offset})" if self.last_scan is not None
                   else ""))
        if shifted.time_s < self.last_time or (
                shifted.scan is not None and self.last_scan is not None
                and shifted.scan < self.last_scan):
            return f"{what} goes back from {last}, and the next readings do not follow it"
        return (f"{what} leaps {shifted.time_s - self.last_time:.3f} s ahead of {last}, and the "
                f"next readings do not follow it")

    # --- values --------------------------------------------------------------------------------

    def _values(self, r: Reading) -> Problem | None:
        where = f"sensor {r.sensor} at {r.time_s!r} s"
        shape = (r.mount is not None, r.scan is not None)
        if self.shape is not None and shape != self.shape:
            def names(s: tuple[bool, bool]) -> str:
                return "+".join(["pose, sensor, range", *(["mounts"] if s[0] else []),
                                 *(["scan"] if s[1] else [])])
            return Problem("columns_changed", f"{where}: has {names(shape)}, but the recording "
                                              f"has {names(self.shape)}")
        if not math.isfinite(r.time_s) or abs(r.time_s) > MAX_TIME_S:
            return Problem("out_of_range", f"{where}: time {r.time_s!r} is not a time a "
                                           f"recording can hold (finite, within {MAX_TIME_S:g} s)")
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
        if r.scan is not None and r.scan < 0:
            return Problem("out_of_range", f"{where}: scan {r.scan} is negative")
        return None


__all__ = ["CLOCK_CONFIRM", "LEAP_FACTOR", "MAX_CLOCK_STEP_S", "MIN_LEAP_S", "Checked",
           "ReadingGuard"]

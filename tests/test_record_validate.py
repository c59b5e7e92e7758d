"""ReadingGuard's time and scan judgement: restarts and leaps confirmed, glitches skipped, nothing
good lost."""

from __future__ import annotations

import pytest

from sonarmap.config import SensorConfig
from sonarmap.record.protocols import Reading
from sonarmap.record.validate import CLOCK_CONFIRM, Checked, ReadingGuard


def feed(guard: ReadingGuard, readings: list[Reading]) -> Checked:
    out = Checked()
    for reading in readings:
        one = guard.check(reading)
        out.readings += one.readings
        out.problems += one.problems
        out.notes += one.notes
        out.events += one.events
    end = guard.finish()
    out.readings += end.readings
    out.problems += end.problems
    return out


def at(time_s: float, scan: int | None = None, sensor: int = 1) -> Reading:
    return Reading(time_s, 1.0, 2.0, 0.0, sensor, 2.0, scan=scan)


def steady(start_s: float, count: int, step_s: float = 0.1, scan0: int | None = None,
           per_scan: int = 1) -> list[Reading]:
    return [at(round(start_s + k // per_scan * step_s, 6),
               None if scan0 is None else scan0 + k // per_scan) for k in range(count)]


def test_a_scan_count_that_restarts_is_followed_and_nothing_is_lost() -> None:
    before = steady(10.0, 40, scan0=0, per_scan=4)  # scans 0..9
    after = steady(11.0, 40, scan0=0, per_scan=4)  # the device restarted its count, not its clock
    out = feed(ReadingGuard(SensorConfig()), before + after)
    assert not out.problems and out.events == ["scan_restart"]
    assert len(out.readings) == 80
    assert [r.scan for r in out.readings] == [k // 4 for k in range(80)]  # 0..19: continues


def test_a_clock_and_scan_restart_together_keeps_every_reading() -> None:
    before = steady(50.0, 30, scan0=100, per_scan=3)
    after = steady(0.0, 30, scan0=0, per_scan=3)
    out = feed(ReadingGuard(SensorConfig()), before + after)
    assert not out.problems and sorted(out.events) == ["clock_restart", "scan_restart"]
    times = [r.time_s for r in out.readings]
    assert len(times) == 60 and times == sorted(times)
    assert times[30] == pytest.approx(times[29] + 0.1)  # one recent step after the last
    scans = [r.scan or 0 for r in out.readings]
    assert scans == sorted(scans) and scans[30] == scans[29] + 1


def test_a_single_garbled_time_a_few_hundred_seconds_ahead_is_skipped() -> None:
    readings = steady(100.0, 20)
    readings.insert(12, at(1001.2))  # 101.1 garbled
    out = feed(ReadingGuard(SensorConfig()), readings)
    assert [p.kind for p in out.problems] == ["clock_jump"]
    assert [r.time_s for r in out.readings] == [r.time_s for r in steady(100.0, 20)]


def test_a_real_leap_forward_is_kept_once_the_next_readings_confirm_it() -> None:
    readings = steady(100.0, 20) + steady(1000.0, 20)
    out = feed(ReadingGuard(SensorConfig()), readings)
    assert not out.problems and out.events == ["clock_leap"]
    assert [r.time_s for r in out.readings] == [r.time_s for r in readings]


def test_a_pause_of_a_few_seconds_is_no_leap() -> None:
    readings = steady(100.0, 20) + steady(104.0, 5)
    guard = ReadingGuard(SensorConfig())
    out = Checked()
    for reading in readings:
        out.readings += guard.check(reading).readings
    assert len(out.readings) == 25 and not guard.held  # written at once, nothing held


def test_a_glitch_back_in_time_is_skipped_without_moving_the_clock() -> None:
    readings = steady(100.0, 10)
    readings.insert(5, at(3.0))
    out = feed(ReadingGuard(SensorConfig()), readings)
    assert [p.kind for p in out.problems] == ["clock_jump"]
    assert [r.time_s for r in out.readings] == [r.time_s for r in steady(100.0, 10)]


def test_held_readings_are_bounded_and_decided() -> None:
    guard = ReadingGuard(SensorConfig())
    feed_only = steady(100.0, 10) + steady(0.0, 100)
    for reading in feed_only:
        guard.check(reading)
        assert len(guard.held) < CLOCK_CONFIRM


def test_readings_held_at_the_end_are_counted() -> None:
    out = feed(ReadingGuard(SensorConfig()), steady(100.0, 10) + [at(1.0)])
    assert len(out.readings) == 10
    assert [p.kind for p in out.problems] == ["clock_jump"] and "ended" in out.problems[0].message


def test_a_time_no_recording_can_hold_is_out_of_range() -> None:
    checked = ReadingGuard(SensorConfig()).check(at(1e300))
    assert not checked.readings and checked.problems[0].kind == "out_of_range"

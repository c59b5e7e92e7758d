"""Reading an MCAP log: sonarmap's native recordings, or ROS 2 recordings.

Every message of the file goes, in file order, to a collector of each kind in
:data:`MCAP_COLLECTORS` (a collector takes the messages of its kind and makes a
:class:`SonarLog` of them); the one that found readings makes the log.
Messages no collector takes are counted by schema in ``ignored_messages``.
Damage (a file cut short, a bad chunk) is handled by
:mod:`sonarmap.io.mcap_records` and reported in ``warnings``.

A collector gives its readings as they come when it can (a native recording:
one pass).  One that can place a reading only once it has seen the whole file
(a ROS 2 recording: the pose timeline and the tf tree) gives none in this pass;
its :meth:`~Collector.second_pass` then takes every message once more and
gives them as they come (:mod:`sonarmap.io.ros2_mcap`).  Either way memory is
bounded by a chunk, not by the file.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Protocol

from sonarmap.errors import InputError
from sonarmap.io.csv_log import LogOptions
from sonarmap.io.mcap_records import McapMessage, McapReadReport, iter_mcap_messages
from sonarmap.io.native_collector import NativeCollector
from sonarmap.io.ros2_mcap import Ros2Collector
from sonarmap.readings import SonarLog


class Collector(Protocol):
    """Gathers the readings of one kind of recording from its messages."""

    def accept(self, message: McapMessage) -> bool:
        """Take ``message`` if it is of this kind; False leaves it to the others."""
        ...

    @property
    def pending(self) -> int:
        """Readings gathered that :meth:`take` would give now (0 for a collector that makes
        its readings only at the end)."""
        ...

    def take(self) -> SonarLog:
        """The readings gathered since the last take, in order (when ``pending``)."""
        ...

    def second_pass(self) -> Collector | None:
        """After every message was accepted: the collector to feed them all once more, which
        gives the readings (and at its :meth:`finish` the file's accounting); None when
        :meth:`finish` gives them, or the file had none of this kind."""
        ...

    def finish(self) -> SonarLog | None:
        """The readings gathered since the last take, or None when the file had none of
        this kind."""
        ...


class CollectorFactory(Protocol):
    def __call__(self, path: Path, options: LogOptions) -> Collector: ...


MCAP_COLLECTORS: dict[str, CollectorFactory] = {
    "sonarmap": NativeCollector,
    "ROS 2": Ros2Collector,
}


def iter_mcap_log(path: Path, options: LogOptions, chunk_readings: int) -> Iterator[SonarLog]:
    """Read the readings of the MCAP file ``path``; see the module docstring.

    A collector's readings are given out in chunks of about ``chunk_readings``
    as they come; the last chunk carries the file's accounting.
    """
    report = McapReadReport()
    collectors = {kind: make(path, options) for kind, make in MCAP_COLLECTORS.items()}
    ignored: Counter[str] = Counter()
    messages = iter_mcap_messages(path, report, skip_bad=options.skip_bad)
    yield from _chunks(messages, tuple(collectors.values()), chunk_readings, ignored)
    found: dict[str, SonarLog | Collector] = {}
    for kind, collector in collectors.items():
        again = collector.second_pass()
        if again is not None:
            found[kind] = again
        elif (log := collector.finish()) is not None:
            found[kind] = log
    if not found:
        held = ", ".join(f"{count:,} {name}" for name, count in ignored.most_common(5))
        raise InputError(f"{path}: no sonar readings: neither sonarmap readings nor ROS 2 "
                         f"sensor_msgs/msg/Range messages" + (f" (it holds {held})" if held else ""))
    if len(found) > 1:
        raise InputError(f"{path}: holds readings of several kinds ({', '.join(found)}); "
                         f"fuse them from separate files")
    [result] = found.values()
    if isinstance(result, SonarLog):
        log = result
    else:
        # Damage was reported by the first pass; the second meets the same, and skips it alike.
        again_messages = iter_mcap_messages(path, McapReadReport(), skip_bad=options.skip_bad)
        yield from _chunks(again_messages, (result,), chunk_readings, None)
        last = result.finish()
        assert last is not None  # a second pass gives its readings, or raises
        log = last
    skipped = Counter(log.skipped)
    if report.skipped_records:
        skipped["damaged_record"] += report.skipped_records
    problems = (*log.problems, *(f"{path}: {problem}" for problem in report.problems))
    yield dataclasses.replace(log, skipped=skipped, problems=problems, ignored_messages=ignored,
                              warnings=(*log.warnings, *report.warnings(path)))


def _chunks(messages: Iterable[McapMessage], takers: tuple[Collector, ...], chunk_readings: int,
            ignored: Counter[str] | None) -> Iterator[SonarLog]:
    """Feed ``messages`` to the collectors, giving a chunk whenever one has enough pending;
    messages none takes are counted by schema in ``ignored`` (when given)."""
    for message in messages:
        for collector in takers:  # a loop, not any(generator): this runs once a message
            if collector.accept(message):
                if collector.pending >= chunk_readings:
                    yield collector.take()
                break
        else:
            if ignored is not None:
                ignored[message.schema.name if message.schema else "(no schema)"] += 1

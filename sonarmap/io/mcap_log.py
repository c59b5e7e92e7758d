"""Reading an MCAP log: sonarmap's native recordings, or ROS 2 recordings.

Every message of the file goes, in file order, to a collector of each kind in
:data:`MCAP_COLLECTORS` (a collector takes the messages of its kind and makes a
:class:`SonarLog` of them); the one that found readings makes the log.
Messages no collector takes are counted by schema in ``ignored_messages``.
Damage (a file cut short, a bad chunk) is handled by
:mod:`sonarmap.io.mcap_records` and reported in ``warnings``.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Protocol

from sonarmap.errors import InputError
from sonarmap.io.csv_log import LogOptions
from sonarmap.io.mcap_records import McapMessage, McapReadReport, iter_mcap_messages
from sonarmap.io.native_mcap import NativeCollector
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

    A collector's readings are given out in chunks of ``chunk_readings`` as they come
    (a collector that needs the whole file first gives them all at the end); the
    last chunk carries the file's accounting.
    """
    report = McapReadReport()
    collectors = {kind: make(path, options) for kind, make in MCAP_COLLECTORS.items()}
    ignored: Counter[str] = Counter()
    takers = tuple(collectors.values())
    for message in iter_mcap_messages(path, report, skip_bad=options.skip_bad):
        for collector in takers:  # a loop, not any(generator): this runs once a message
            if collector.accept(message):
                if collector.pending >= chunk_readings:
                    yield collector.take()
                break
        else:
            ignored[message.schema.name if message.schema else "(no schema)"] += 1
    found = {kind: log for kind, collector in collectors.items()
             if (log := collector.finish()) is not None}
    if not found:
        held = ", ".join(f"{count:,} {name}" for name, count in ignored.most_common(5))
        raise InputError(f"{path}: no sonar readings: neither sonarmap readings nor ROS 2 "
                         f"sensor_msgs/msg/Range messages" + (f" (it holds {held})" if held else ""))
    if len(found) > 1:
        raise InputError(f"{path}: holds readings of several kinds ({', '.join(found)}); "
                         f"fuse them from separate files")
    [log] = found.values()
    skipped = Counter(log.skipped)
    if report.skipped_records:
        skipped["damaged_record"] += report.skipped_records
    problems = (*log.problems, *(f"{path}: {problem}" for problem in report.problems))
    yield dataclasses.replace(log, skipped=skipped, problems=problems, ignored_messages=ignored,
                              warnings=(*log.warnings, *report.warnings(path)))

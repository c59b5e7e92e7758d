"""What a log holds, without fusing it: topics, counts, time span, transducers and their mounts.

For an MCAP file one pass over its messages (:func:`iter_mcap_messages`) both
counts every topic and feeds the collectors of :data:`MCAP_COLLECTORS`, exactly
as reading it for ``fuse`` would (a ROS 2 recording's collector then reads its
Range messages once more, in its ``finish``); the summary section is not needed, so a file a
recorder left without one is described the same way.  A log whose readings
cannot be used (no pose, a message that does not decode) is still described:
the reason is in :attr:`LogInfo.error`.  Messages no reader uses are counted by
schema in :attr:`LogInfo.ignored_messages`.  A CSV log has no topics; the rest is
the same.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from sonarmap.errors import InputError
from sonarmap.io import read_log
from sonarmap.io.csv_log import LogOptions
from sonarmap.io.mcap_log import MCAP_COLLECTORS, Collector
from sonarmap.io.mcap_records import McapReadReport, iter_mcap_messages
from sonarmap.io.ros2_mcap import Ros2Collector
from sonarmap.readings import SonarLog


@dataclass(frozen=True)
class TopicInfo:
    """One topic of a recording: its schema, encodings and message count."""

    topic: str
    schema: str
    encoding: str  # schema encoding / message encoding, e.g. ros2msg/cdr
    messages: int


@dataclass(frozen=True)
class TransducerInfo:
    """One transducer: its index, its readings and where its mount comes from."""

    sensor: int
    readings: int
    mount: str


@dataclass(frozen=True)
class LogInfo:
    """What :func:`log_info` found in one log."""

    path: str
    kind: str
    topics: tuple[TopicInfo, ...] = ()
    log_time_ns: tuple[int, int] | None = None  # first and last message log time (MCAP)
    readings: int = 0
    time_s: tuple[float, float] | None = None  # first and last reading
    transducers: tuple[TransducerInfo, ...] = ()
    pose: str | None = None
    skipped: dict[str, int] = field(default_factory=dict)
    ignored_messages: dict[str, int] = field(default_factory=dict)  # by schema: used by no reader
    warnings: tuple[str, ...] = ()
    problems: tuple[str, ...] = ()
    error: str | None = None


def log_info(path: str | Path, options: LogOptions) -> LogInfo:
    """Describe the log ``path``; raises :class:`InputError` only when it cannot be read at all."""
    path = Path(path)
    if path.suffix.lower() != ".mcap":
        return _with_log(LogInfo(str(path), "CSV log"), read_log(path, options))
    return _mcap_info(path, options)


def _mcap_info(path: Path, options: LogOptions) -> LogInfo:
    report = McapReadReport()
    collectors = {kind: make(path, options) for kind, make in MCAP_COLLECTORS.items()}
    counts: Counter[tuple[str, str, str]] = Counter()
    first = last = None
    ignored: Counter[str] = Counter()
    error: str | None = None
    try:
        for message in iter_mcap_messages(path, report, skip_bad=options.skip_bad):
            schema = message.schema
            counts[(message.channel.topic, schema.name if schema else "(no schema)",
                    f"{schema.encoding if schema else '-'}/{message.channel.message_encoding}")] += 1
            first = message.log_time_ns if first is None else min(first, message.log_time_ns)
            last = message.log_time_ns if last is None else max(last, message.log_time_ns)
            if not any(collector.accept(message) for collector in collectors.values()):
                ignored[schema.name if schema else "(no schema)"] += 1
    except InputError as err:
        if not counts:
            raise
        error = str(err)
    topics = tuple(TopicInfo(topic, schema, encoding, n)
                   for (topic, schema, encoding), n in sorted(counts.items()))
    span = (first, last) if first is not None and last is not None else None
    info = LogInfo(str(path), "MCAP", topics, span, ignored_messages=dict(ignored.most_common()),
                   warnings=tuple(report.warnings(path)), error=error)
    if error is not None:
        return info
    found, error = _finish(collectors)
    if error is not None or len(found) != 1:
        error = error or (f"holds readings of several kinds ({', '.join(found)})" if found else
                          "no sonar readings: neither sonarmap readings nor ROS 2 "
                          "sensor_msgs/msg/Range messages")
        return replace(info, error=error)
    [(kind, log)] = found.items()
    ros2 = collectors.get("ROS 2")
    pose = ros2.pose.description if isinstance(ros2, Ros2Collector) and ros2.pose else None
    skipped = Counter(log.skipped)
    if report.skipped_records:
        skipped["damaged_record"] += report.skipped_records
    return _with_log(replace(info, kind=f"MCAP, {kind} recording", pose=pose), log, skipped)


def _finish(collectors: dict[str, Collector]) -> tuple[dict[str, SonarLog], str | None]:
    found: dict[str, SonarLog] = {}
    for kind, collector in collectors.items():
        try:
            log = collector.finish()
        except InputError as err:
            return found, str(err)
        if log is not None:
            found[kind] = log
    return found, None


def _with_log(info: LogInfo, log: SonarLog, skipped: Counter[str] | None = None) -> LogInfo:
    sources = dict(log.mount_sources)
    has_mounts = log.mount_x_m is not None
    transducers = []
    for sensor, count in zip(*np.unique(log.sensor, return_counts=True), strict=True):
        mount = sources.get(int(sensor)) or ("the log's sensor_x, sensor_y, sensor_yaw"
                                             if has_mounts else "configured ring")
        transducers.append(TransducerInfo(int(sensor), int(count), mount))
    time_s = (float(log.time_s.min()), float(log.time_s.max())) if len(log) else None
    skipped = log.skipped if skipped is None else skipped
    return replace(info, readings=len(log), time_s=time_s, transducers=tuple(transducers),
                   skipped=dict(sorted(skipped.items())),
                   warnings=(*log.warnings, *info.warnings), problems=log.problems)

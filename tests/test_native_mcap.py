"""sonarmap's native MCAP recording: the CSV contract's fields, lossless, checked on reading."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from sonarmap.errors import LogFormatError, OutputError
from sonarmap.io import LogOptions
from sonarmap.io.mcap_records import McapReadReport, iter_mcap_messages
from sonarmap.io.native_collector import NativeCollector
from sonarmap.io.native_mcap import (
    READING_SCHEMA,
    SCHEMA_NAME,
    TOPIC,
    NativeMcapWriter,
    write_native_mcap,
)
from sonarmap.readings import SonarLog

OPTIONS = LogOptions(sensor_count=20)


def sample_log(n: int = 12, *, mounts: bool = True, scans: bool = True) -> SonarLog:
    rng = np.random.default_rng(7)
    ranges = rng.uniform(0.2, 7.0, n)
    ranges[1], ranges[2], ranges[3] = math.inf, -math.inf, math.nan
    return SonarLog(
        "test", np.cumsum(rng.uniform(0, 0.1, n)), rng.normal(size=n), rng.normal(size=n),
        rng.uniform(-math.pi, math.pi, n), rng.integers(0, 20, n), ranges,
        mount_x_m=rng.normal(size=n) if mounts else None,
        mount_y_m=rng.normal(size=n) if mounts else None,
        mount_yaw_rad=rng.normal(size=n) if mounts else None,
        scan=np.arange(n) // 4 if scans else None,
    )


def collect(path: Path, options: LogOptions = OPTIONS) -> SonarLog:
    collector = NativeCollector(path, options)
    for message in iter_mcap_messages(path, McapReadReport()):
        assert collector.accept(message)
    log = collector.finish()
    assert log is not None
    return log


def assert_same_readings(a: SonarLog, b: SonarLog) -> None:
    for name in ("time_s", "robot_x_m", "robot_y_m", "robot_theta_rad", "sensor", "range_m",
                 "mount_x_m", "mount_y_m", "mount_yaw_rad", "scan"):
        left, right = getattr(a, name), getattr(b, name)
        assert (left is None) == (right is None), name
        if left is not None:
            np.testing.assert_array_equal(left, right, err_msg=name)  # NaN == NaN here, bits otherwise


@pytest.mark.parametrize("mounts, scans", [(True, True), (False, False)])
def test_round_trip_is_exact(tmp_path: Path, mounts: bool, scans: bool) -> None:
    log = sample_log(mounts=mounts, scans=scans)
    path = write_native_mcap(tmp_path / "r.mcap", log)
    assert_same_readings(collect(path), log)


def test_the_file_is_self_describing_for_foxglove(tmp_path: Path) -> None:
    path = write_native_mcap(tmp_path / "r.mcap", sample_log(4))
    with path.open("rb") as handle:
        reader = make_reader(handle)
        summary = reader.get_summary()
        assert summary is not None
        [channel] = summary.channels.values()
        schema = summary.schemas[channel.schema_id]
        assert (channel.topic, channel.message_encoding) == (TOPIC, "json")
        assert (schema.name, schema.encoding) == (SCHEMA_NAME, "jsonschema")
        assert json.loads(schema.data) == READING_SCHEMA
        [metadata] = list(reader.iter_metadata())
        assert metadata.name == "sonarmap" and metadata.metadata["schema_version"] == "1"
        messages = [json.loads(m.data) for _, _, m in reader.iter_messages()]
    assert messages[1]["range"] == "inf" and messages[2]["range"] == "-inf"
    assert messages[3]["range"] == "nan" and isinstance(messages[0]["range"], float)
    assert set(messages[0]) == set(READING_SCHEMA["properties"])


def test_refuses_to_overwrite_and_leaves_nothing_on_failure(tmp_path: Path) -> None:
    path = write_native_mcap(tmp_path / "r.mcap", sample_log(4))
    with pytest.raises(OutputError, match="exists; pass --overwrite"):
        write_native_mcap(path, sample_log(4))
    before = path.read_bytes()
    with pytest.raises(RuntimeError), NativeMcapWriter(path, overwrite=True) as writer:
        writer.write(sample_log(5))
        raise RuntimeError("interrupted")
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["r.mcap"]


def write_messages(path: Path, *messages: dict[str, object]) -> Path:
    from mcap.writer import Writer

    with path.open("wb") as handle:
        writer = Writer(handle)
        writer.start()
        schema = writer.register_schema(SCHEMA_NAME, "jsonschema", json.dumps(READING_SCHEMA).encode())
        channel = writer.register_channel(TOPIC, "json", schema)
        for i, message in enumerate(messages):
            writer.add_message(channel, log_time=i, publish_time=i, data=json.dumps(message).encode())
        writer.finish()
    return path


GOOD = {"time": 0.0, "x": 0.0, "y": 0.0, "theta": 0.0, "sensor": 1, "range": 2.0}


@pytest.mark.parametrize("bad, match", [
    ({**GOOD, "range": -1.0}, "field 'range' = -1.0: a range cannot be negative"),
    ({**GOOD, "range": "far"}, "field 'range' = \"far\": must be a finite number or 'inf'"),
    ({**GOOD, "sensor": 20}, "unknown transducer: the configured ring has 20"),
    ({**GOOD, "sensor": 1.5}, "must be a non-negative integer"),
    ({**GOOD, "x": None}, "field 'x' = null: must be a finite number"),
    ({**GOOD, "colour": 1}, "fields colour unknown"),
    ({k: v for k, v in GOOD.items() if k != "theta"}, "lacks theta"),
    ({**GOOD, "sensor_x": 0.1}, "give all of sensor_x, sensor_y, sensor_yaw or none"),
])
def test_a_bad_message_names_topic_message_field_and_value(tmp_path: Path, bad: dict[str, object],
                                                           match: str) -> None:
    path = write_messages(tmp_path / "bad.mcap", GOOD, bad)
    with pytest.raises(LogFormatError, match=match) as raised:
        collect(path)
    assert f"{TOPIC} message 2" in str(raised.value) and "bad.mcap" in str(raised.value)
    log = collect(path, LogOptions(sensor_count=20, skip_bad=True))
    assert len(log) == 1 and log.skipped["malformed_message"] == 1 and log.problems


def test_time_must_not_go_backwards(tmp_path: Path) -> None:
    path = write_messages(tmp_path / "bad.mcap", {**GOOD, "time": 1.0}, {**GOOD, "time": 0.5})
    with pytest.raises(LogFormatError, match="time goes backwards"):
        collect(path)


def test_other_messages_are_not_taken(tmp_path: Path) -> None:
    from mcap.writer import Writer

    path = tmp_path / "other.mcap"
    with path.open("wb") as handle:
        writer = Writer(handle)
        writer.start()
        channel = writer.register_channel("/x", "json", writer.register_schema("x", "jsonschema", b"{}"))
        writer.add_message(channel, log_time=0, publish_time=0, data=b"{}")
        writer.finish()
    collector = NativeCollector(path, OPTIONS)
    assert not any(collector.accept(m) for m in iter_mcap_messages(path, McapReadReport()))
    assert collector.finish() is None


WRITER_THAT_DIES = """
import os, sys, time
from sonarmap.io.native_mcap import NativeMcapWriter
with NativeMcapWriter(sys.argv[1], streaming=True) as writer:
    for i in range(int(sys.argv[2])):
        writer.write_reading({"time": i * 0.1, "x": 0.0, "y": 0.0, "theta": 0.0, "sensor": i % 20,
                              "range": 1.0 + i * 0.001})
    writer.flush()
    writer.write_reading({"time": 99.0, "x": 0.0, "y": 0.0, "theta": 0.0, "sensor": 0, "range": 1.0})
    os.kill(os.getpid(), 9)
"""


def test_a_streaming_writer_killed_after_a_flush_keeps_every_flushed_reading(tmp_path: Path) -> None:
    path = tmp_path / "rec.mcap"
    done = subprocess.run([sys.executable, "-c", WRITER_THAT_DIES, str(path), "500"], check=False,
                          env={**os.environ, "PYTHONPATH": str(Path(__file__).parents[1])})
    assert done.returncode == -9
    report = McapReadReport()
    collector = NativeCollector(path, OPTIONS)
    for message in iter_mcap_messages(path, report):
        collector.accept(message)
    log = collector.finish()
    assert log is not None and len(log) == 500  # the unflushed last reading is lost, nothing else
    np.testing.assert_array_equal(log.range_m, 1.0 + np.arange(500) * 0.001)
    assert not report.complete and "did not finish" in report.warnings(path)[0]


def test_a_streaming_writer_closes_a_complete_file_after_an_error(tmp_path: Path) -> None:
    path = tmp_path / "rec.mcap"
    with pytest.raises(KeyboardInterrupt), NativeMcapWriter(path, streaming=True) as writer:
        writer.write_reading(GOOD)
        raise KeyboardInterrupt
    report = McapReadReport()
    assert len(list(iter_mcap_messages(path, report))) == 1 and report.complete


def test_unusual_but_valid_messages_read_as_the_plain_ones(tmp_path: Path) -> None:
    plain = [{**GOOD, "time": 0.5 * i, "range": 1.0 + i, "sensor": i % 20} for i in range(8)]
    unusual = [dict(m) for m in plain]
    unusual[2]["x"] = 0  # an integer where the writer writes a float
    unusual[3]["range"] = "inf"
    unusual[4] = {k: unusual[4][k] for k in reversed(list(unusual[4]))}  # other key order
    unusual[5]["time"] = unusual[4]["time"]  # a repeated time
    unusual[6]["range"] = 1e308
    unusual[7]["theta"] = -0.0
    log = collect(write_messages(tmp_path / "u.mcap", *unusual))
    assert log.range_m[3] == math.inf and log.robot_x_m[2] == 0.0 and log.range_m[6] == 1e308
    np.testing.assert_array_equal(log.time_s, [m["time"] for m in unusual])
    assert math.copysign(1.0, log.robot_theta_rad[7]) == -1.0


@pytest.mark.parametrize("bad, match", [
    ({**GOOD, "time": math.inf}, "must be a finite number"),
    ({**GOOD, "sensor": -1}, "must be a non-negative integer"),
    ({**GOOD, "sensor": True}, "must be a non-negative integer"),
    ({**GOOD, "range": 1e400}, "must be a finite number"),
    ({**GOOD, "scan": 3}, "differ from the first reading's"),
])
def test_a_bad_message_after_good_ones_is_caught_and_named(tmp_path: Path, bad: dict[str, object],
                                                           match: str) -> None:
    good = [{**GOOD, "time": 0.1 * i} for i in range(5)]
    path = write_messages(tmp_path / "bad.mcap", *good, {**bad, "time": bad["time"] + 1.0}, GOOD)
    with pytest.raises(LogFormatError, match=match) as raised:
        collect(path)
    assert f"{TOPIC} message 6" in str(raised.value)
    log = collect(path, LogOptions(sensor_count=20, skip_bad=True))
    assert len(log) == 5
    assert log.skipped["malformed_message"] == 2  # the bad one, and the last: time goes backwards


def test_skip_bad_checks_time_against_the_last_reading_taken(tmp_path: Path) -> None:
    times = [0.0, 1.0, 5.0, 2.0, 3.0, 6.0]  # 5.0 has a bad range: skipped, so 2.0 is fine
    messages = [{**GOOD, "time": t} for t in times]
    messages[2]["range"] = -1.0
    log = collect(write_messages(tmp_path / "s.mcap", *messages),
                  LogOptions(sensor_count=20, skip_bad=True))
    np.testing.assert_array_equal(log.time_s, [0.0, 1.0, 2.0, 3.0, 6.0])
    assert log.skipped["malformed_message"] == 1

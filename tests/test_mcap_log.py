"""MCAP logs through every command: kinds, ignored messages, damage reported to the user."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner, Result
from mcap.writer import CompressionType, Writer

from sonarmap.cli import main
from sonarmap.errors import InputError
from sonarmap.io import LogOptions, iter_log, read_log
from sonarmap.io.native_mcap import READING_SCHEMA, SCHEMA_NAME, TOPIC
from sonarmap.readings import concat_logs

ROOT = Path(__file__).resolve().parents[1]
OPTIONS = LogOptions(sensor_count=20)


def run(*args: str) -> Result:
    result = CliRunner().invoke(main, list(args))
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    return result


def native_with_extras(path: Path, readings: int = 60, *, finish: bool = True,
                       compression: CompressionType = CompressionType.ZSTD) -> Path:
    """A native recording with a foreign channel interleaved (chunks of ~1 kB)."""
    with path.open("wb") as handle:
        writer = Writer(handle, chunk_size=1024, compression=compression)
        writer.start()
        native = writer.register_channel(
            TOPIC, "json", writer.register_schema(SCHEMA_NAME, "jsonschema",
                                                  json.dumps(READING_SCHEMA).encode()))
        other = writer.register_channel("/battery", "json",
                                        writer.register_schema("acme.Battery", "jsonschema", b"{}"))
        for i in range(readings):
            t = i * 0.05
            reading = {"time": t, "x": 1.0, "y": 1.0, "theta": 0.0, "sensor": i % 20,
                       "range": 1.5 + 0.01 * (i % 20)}
            writer.add_message(native, log_time=round(t * 1e9), publish_time=0,
                               data=json.dumps(reading).encode())
            if i % 10 == 0:
                writer.add_message(other, log_time=round(t * 1e9), publish_time=0, data=b"{}")
        if finish:
            writer.finish()
        else:
            writer.flush()
    return path


@pytest.mark.parametrize("compression", list(CompressionType))
def test_foreign_messages_are_counted_not_fatal(tmp_path: Path, compression: CompressionType) -> None:
    log = read_log(native_with_extras(tmp_path / "r.mcap", compression=compression), OPTIONS)
    assert len(log) == 60 and not log.skipped and log.ignored_messages == {"acme.Battery": 6}
    assert log.warnings == ()


def test_a_file_without_sonar_readings_says_what_it_holds(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    with path.open("wb") as handle:
        writer = Writer(handle)
        writer.start()
        channel = writer.register_channel("/battery", "json",
                                          writer.register_schema("acme.Battery", "jsonschema", b"{}"))
        writer.add_message(channel, log_time=0, publish_time=0, data=b"{}")
        writer.finish()
    with pytest.raises(InputError, match=r"no sonar readings.*it holds 1 acme\.Battery"):
        read_log(path, OPTIONS)


def test_fusing_a_crashed_recording_warns_and_keeps_what_is_there(tmp_path: Path) -> None:
    whole = native_with_extras(tmp_path / "whole.mcap").read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(whole[:len(whole) * 2 // 5])
    log = read_log(cut, OPTIONS)
    assert 0 < len(log) < 60
    np.testing.assert_array_equal(log.time_s, np.arange(len(log)) * 0.05)
    result = run("fuse", str(cut), "--out", str(tmp_path / "out"))
    assert result.exit_code == 0, result.output
    assert f"warning: {cut}: the recording ends inside a record at byte" in result.stderr
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert len(summary["warnings"]) == 1 and summary["readings"]["read"] == len(log)
    assert summary["ignored_messages"] == {"acme.Battery": log.ignored_messages["acme.Battery"]}
    assert "ignored messages that are not sonar readings or poses: acme.Battery" in result.stderr


def test_a_corrupt_chunk_is_one_line_naming_the_offset_or_a_counted_skip(tmp_path: Path) -> None:
    path = native_with_extras(tmp_path / "r.mcap", compression=CompressionType.NONE)
    data = bytearray(path.read_bytes())
    at = data.index(b'"sensor": 7')  # inside the first chunk's uncompressed data
    data[at + 10] = ord("8")
    path.write_bytes(bytes(data))
    failed = run("fuse", str(path), "--out", str(tmp_path / "out"))
    assert failed.exit_code == 1
    assert "damaged chunk: CRC mismatch" in failed.stderr and "Traceback" not in failed.output
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())
    skipped = run("fuse", str(path), "--out", str(tmp_path / "out2"), "--skip-bad")
    assert skipped.exit_code == 0, skipped.output
    summary = json.loads((tmp_path / "out2" / "summary.json").read_text())
    readings = summary["readings"]
    assert readings["skipped"]["damaged_record"] == 1
    # a record, not a reading: what was read is what was used or skipped as readings
    assert readings["read"] == readings["used"] + sum(
        count for kind, count in readings["skipped"].items() if kind != "damaged_record")
    assert "skipped 1 damaged record" in summary["warnings"][0]


def test_detect_doors_reads_mcap_samples(tmp_path: Path) -> None:
    result = run("detect-doors", str(ROOT / "samples" / "laboratory.mcap"), "--out", str(tmp_path / "d"))
    assert result.exit_code == 0, result.output
    assert (tmp_path / "d" / "doors.csv").read_text().count("\n") > 1


def test_a_native_recording_is_read_in_chunks_as_it_comes(tmp_path: Path) -> None:
    path = native_with_extras(tmp_path / "r.mcap", readings=60)
    chunks = list(iter_log(path, OPTIONS, chunk_readings=25))
    assert [len(c) for c in chunks] == [25, 25, 10]
    assert chunks[-1].ignored_messages == {"acme.Battery": 6} and not chunks[0].ignored_messages
    whole = read_log(path, OPTIONS)
    np.testing.assert_array_equal(concat_logs(chunks).time_s, whole.time_s)

"""The recorder against a full disk and a device sending faster than readings are parsed."""

from __future__ import annotations

import errno
import tracemalloc
from pathlib import Path
from typing import IO, Any

import pytest

from sonarmap.config import SensorConfig
from sonarmap.errors import OutputError
from sonarmap.io import LogOptions, read_log
from sonarmap.io.native_mcap import NativeMcapWriter
from sonarmap.record import ProtocolOptions, ReadingGuard, Recorder, RecordOptions, make_protocol
from sonarmap.record.protocols.csv_lines import MAX_LINE_BYTES, CsvLineProtocol
from sonarmap.record.source import READ_CHUNK, SerialSource

HEADER = b"time,x,y,theta,sensor,range,scan\n"


def stream(rounds: int) -> bytes:
    """``rounds`` scans of four readings, 0.1 s apart."""
    return HEADER + b"".join(f"{k * 0.1:.1f},1,2,0,{s},1.5,{k}\n".encode()
                             for k in range(rounds) for s in range(4))


class FloodSource(SerialSource):
    """A device that always has a full read (64 kB) ready, until ``data`` is all sent."""

    def __init__(self, data: bytes) -> None:
        super().__init__("flood://")
        self.data, self.at, self._open = data, 0, False

    def open(self) -> None:
        self._open = True

    @property
    def is_open(self) -> bool:
        return self._open

    def read(self) -> bytes:
        chunk = self.data[self.at:self.at + READ_CHUNK]
        self.at += len(chunk)
        return chunk

    def write(self, data: bytes) -> None:
        pass

    def close(self) -> None:
        self._open = False


class Clock:
    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        self.now += 0.01
        return self.now


def recorder(source: FloodSource, tmp_path: Path, **options: Any) -> Recorder:
    return Recorder(source, make_protocol("csv", ProtocolOptions()), ReadingGuard(SensorConfig()),
                    RecordOptions(tmp_path / "r.mcap", protocol="csv", **options),
                    should_stop=lambda: source.at >= len(source.data), clock=Clock())


def test_a_flooding_device_is_read_in_bounded_pieces_and_every_reading_is_accounted_for(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The recorder has no queue of its own and never drops: it reads one bounded piece,
    parses all of it, and reads again; what the device sends meanwhile waits in the
    operating system's buffer (here: in the source).  The protocol keeps at most a
    partial line between pieces.  Two lines are damaged: they are counted, not lost."""
    data = bytearray(stream(4000))  # 16,000 readings, about 0.4 MB: seven full reads
    damaged = [data.index(b"\n", 100_000) + 1, data.index(b"\n", 300_000) + 1]
    for at in reversed(damaged):
        data[at:at] = b"\xff\xfe not a reading\n"
    held = []
    feed = CsvLineProtocol.feed

    def watched(self: CsvLineProtocol, chunk: bytes, now_s: float) -> Any:
        decoded = feed(self, chunk, now_s)
        held.append(len(self.buffer))
        return decoded

    monkeypatch.setattr(CsvLineProtocol, "feed", watched)
    source = FloodSource(bytes(data))
    tracemalloc.start()
    try:
        stats = recorder(source, tmp_path).run()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert len(held) >= len(data) // READ_CHUNK and max(held) <= MAX_LINE_BYTES
    assert peak < 12 * 2**20  # a read, a partial line and the MCAP chunk being filled
    lines = data.count(b"\n") - 1  # less the header
    assert stats.readings + stats.bad == lines and stats.problems == {"garbage": 2}
    log = read_log(tmp_path / "r.mcap", LogOptions(sensor_count=SensorConfig().count))
    assert len(log) == stats.readings == 16_000
    assert log.time_s[-1] == pytest.approx(399.9)


class FullDisk:
    """A file whose disk fills after ``room`` bytes: the bytes that fit are written, then ENOSPC."""

    def __init__(self, handle: IO[bytes], room: int) -> None:
        self.handle, self.room = handle, room

    def write(self, data: bytes) -> int:
        fits = max(0, min(len(data), self.room))
        self.handle.write(bytes(data[:fits]))
        self.room -= fits
        if fits < len(data):
            self.handle.flush()
            raise OSError(errno.ENOSPC, "No space left on device")
        return fits

    def __getattr__(self, name: str) -> Any:
        return getattr(self.handle, name)


def test_a_full_disk_is_reported_and_the_recording_so_far_reads_back(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    target = tmp_path / "r.mcap"
    real_open = Path.open
    flush = NativeMcapWriter.flush
    durable: list[int] = []

    def on_a_small_disk(path: Path, mode: str = "r", *args: Any, **kwargs: Any) -> Any:
        handle = real_open(path, mode, *args, **kwargs)
        writes = path == target and "b" in mode and "r" not in mode
        return FullDisk(handle, room=400_000) if writes else handle

    def counted(self: NativeMcapWriter) -> None:
        flush(self)
        durable.append(self.readings)

    monkeypatch.setattr(Path, "open", on_a_small_disk)
    monkeypatch.setattr(NativeMcapWriter, "flush", counted)
    source = FloodSource(stream(20_000))
    with pytest.raises(OutputError) as raised:
        recorder(source, tmp_path, flush_interval_s=0.05).run()
    message = str(raised.value)
    assert str(tmp_path / "r.mcap") in message and "disk is full (ENOSPC)" in message
    assert "free some space" in message
    assert durable and durable[-1] > 0
    assert (tmp_path / "r.mcap").stat().st_size == 400_000
    log = read_log(tmp_path / "r.mcap", LogOptions(sensor_count=SensorConfig().count))
    assert len(log) >= durable[-1]  # every reading flushed before the disk filled
    assert log.time_s[0] == 0.0 and all(log.time_s[1:] >= log.time_s[:-1])

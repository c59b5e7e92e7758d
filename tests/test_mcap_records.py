"""The MCAP record walker: every compression, files cut short, damaged chunks."""

from __future__ import annotations

import io
import struct
from pathlib import Path

import pytest
from mcap.writer import CompressionType, Writer

from sonarmap.errors import InputError
from sonarmap.io.mcap_records import McapReadReport, iter_mcap_messages


def recording(compression: CompressionType = CompressionType.ZSTD, *, count: int = 40,
              chunk_size: int = 256, chunked: bool = True, finish: bool = True) -> bytes:
    buffer = io.BytesIO()
    writer = Writer(buffer, compression=compression, chunk_size=chunk_size, use_chunking=chunked)
    writer.start()
    schema = writer.register_schema("test.Number", "jsonschema", b"{}")
    channel = writer.register_channel("/numbers", "json", schema)
    for i in range(count):
        writer.add_message(channel, log_time=1_000 * i, publish_time=1_000 * i,
                           data=b'{"i": %d}' % i)
    if finish:
        writer.finish()
    else:
        writer.flush()
    return buffer.getvalue()


def read(path: Path, *, skip_bad: bool = False) -> tuple[list[int], McapReadReport]:
    report = McapReadReport()
    times = [m.log_time_ns for m in iter_mcap_messages(path, report, skip_bad=skip_bad)]
    return times, report


@pytest.mark.parametrize("compression", list(CompressionType))
@pytest.mark.parametrize("chunked", [True, False])
def test_reads_every_message_of_every_compression(tmp_path: Path, compression: CompressionType,
                                                  chunked: bool) -> None:
    path = tmp_path / "r.mcap"
    path.write_bytes(recording(compression, chunked=chunked))
    times, report = read(path)
    assert times == [1_000 * i for i in range(40)]
    assert report.complete and report.truncated_at is None and report.warnings(path) == []


def test_messages_carry_channel_and_schema(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    path.write_bytes(recording(count=1))
    [message] = iter_mcap_messages(path, McapReadReport())
    assert message.channel.topic == "/numbers" and message.channel.message_encoding == "json"
    assert message.schema is not None and message.schema.name == "test.Number"
    assert message.data == b'{"i": 0}'


def test_a_chunk_is_yielded_in_log_time_order(tmp_path: Path) -> None:
    buffer = io.BytesIO()
    writer = Writer(buffer, chunk_size=1 << 20)
    writer.start()
    channel = writer.register_channel("/n", "json", writer.register_schema("n", "jsonschema", b"{}"))
    for t in (3, 1, 2):
        writer.add_message(channel, log_time=t, publish_time=t, data=b"{}")
    writer.finish()
    path = tmp_path / "r.mcap"
    path.write_bytes(buffer.getvalue())
    assert read(path)[0] == [1, 2, 3]


@pytest.mark.parametrize("cut", [0.3, 0.5, 0.9])
def test_a_file_cut_short_is_read_to_its_last_complete_record(tmp_path: Path, cut: float) -> None:
    data = recording()
    path = tmp_path / "cut.mcap"
    path.write_bytes(data[:int(len(data) * cut)])
    times, report = read(path)
    assert times == [1_000 * i for i in range(len(times))]  # a prefix, in order
    assert not report.complete
    [warning] = report.warnings(path)
    assert str(path) in warning and f"{len(times):,} complete messages" in warning


def test_a_recording_flushed_but_never_finished_is_read_whole(tmp_path: Path) -> None:
    path = tmp_path / "crashed.mcap"
    path.write_bytes(recording(finish=False))
    times, report = read(path)
    assert len(times) == 40 and report.truncated_at is None and not report.complete
    assert "no footer" in report.warnings(path)[0]


def first_chunk_data_offset(data: bytes) -> int:
    """Byte offset of the first chunk's compressed data (after its header fields)."""
    offset = 8
    while True:
        opcode, length = struct.unpack_from("<BQ", data, offset)
        if opcode == 0x06:  # Chunk
            body = offset + 9
            compression_length = struct.unpack_from("<I", data, body + 28)[0]
            return body + 32 + compression_length + 8
        offset += 9 + length


def test_a_crc_mismatch_names_the_chunk_offset(tmp_path: Path) -> None:
    data = bytearray(recording(CompressionType.NONE))
    data[first_chunk_data_offset(bytes(data)) + 20] ^= 0xFF
    path = tmp_path / "bad.mcap"
    path.write_bytes(bytes(data))
    with pytest.raises(InputError, match=r"bad\.mcap: byte \d+: damaged chunk: CRC mismatch"):
        read(path)
    times, report = read(path, skip_bad=True)
    assert report.skipped_records == 1 and 0 < len(times) < 40
    assert "skipped 1 damaged record" in report.warnings(path)[-1]


def test_corrupt_compressed_data_is_an_error_not_a_traceback(tmp_path: Path) -> None:
    data = bytearray(recording(CompressionType.ZSTD))
    start = first_chunk_data_offset(bytes(data))
    data[start:start + 8] = b"\x00" * 8
    path = tmp_path / "bad.mcap"
    path.write_bytes(bytes(data))
    with pytest.raises(InputError, match="damaged chunk: its zstd data do not decompress"):
        read(path)


def test_a_huge_declared_length_is_refused_before_allocating(tmp_path: Path) -> None:
    data = bytearray(recording())
    struct.pack_into("<Q", data, 8 + 1, 2**40)  # the header record's length
    path = tmp_path / "huge.mcap"
    path.write_bytes(bytes(data))
    times, report = read(path)
    assert times == [] and report.truncated_at == 8


@pytest.mark.parametrize("content", [b"", b"time,x,y\n", b"\x89MCAP"])
def test_not_an_mcap_file(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "not.mcap"
    path.write_bytes(content)
    with pytest.raises(InputError, match="not an MCAP file"):
        read(path)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such file"):
        read(tmp_path / "absent.mcap")


@pytest.mark.parametrize("compression", ["lz4", "zstd"])
def test_a_frame_without_its_size_that_expands_past_the_chunks_is_stopped(compression: str) -> None:
    """Found in review: an lz4 frame that does not state its size was decompressed whole
    (3 GB for a 6.6 MB chunk) before its size was compared; now piece by piece."""
    import lz4.frame
    import zstandard
    from mcap.records import Chunk

    from sonarmap.io.mcap_records import _Damaged, _decompress

    zeros = bytes(20 << 20)
    data = (lz4.frame.compress(zeros, store_size=False) if compression == "lz4"
            else zstandard.ZstdCompressor(write_content_size=False).compress(zeros))
    chunk = Chunk(compression=compression, data=data, message_start_time=0, message_end_time=0,
                  uncompressed_crc=0, uncompressed_size=1000)
    with pytest.raises(_Damaged, match="decompresses to more than the 1,000 bytes"):
        _decompress(chunk)

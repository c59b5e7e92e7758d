"""The messages of an MCAP file, read record by record, robust to damage.

An MCAP file (https://mcap.dev/spec) is a magic, then records framed by an
opcode byte and a little-endian u64 length; messages live in top-level Message
records or inside Chunk records (compressed with ``""``, ``"zstd"`` or
``"lz4"``, the three the spec allows).  :func:`iter_mcap_messages` walks the
records in file order, one at a time, so memory is bounded by the largest chunk,
and it never trusts a declared length before checking it against the bytes
that are there:

- a file cut short (a recorder that crashed: no footer, perhaps half a record)
  is read up to its last complete record and ``report.truncated_at`` says where
  it ends; the caller warns with the count;
- a chunk whose CRC does not match, that does not decompress to its declared
  size, or whose records do not parse is an :class:`InputError` naming its byte
  offset, or with ``skip_bad`` a skipped chunk counted in the report.

Of the summary section only the schemas and channels are read (so that a
message whose declaring chunk was damaged stays readable); a file without one
is read the same way.  The record classes and their field layouts
are ``mcap.records``'; the walk over them is ours.
"""

from __future__ import annotations

import io
import operator
import os
import struct
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

import lz4.frame
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, Message, Schema

from sonarmap.errors import InputError
from sonarmap.io.atomic import open_input

MAGIC = b"\x89MCAP0\r\n"
_RECORD_PREFIX = struct.Struct("<BQ")  # opcode, length
_FOOTER = struct.Struct("<BQQQI")  # opcode, length 20, summary start, summary offset start, CRC
_MESSAGE_HEADER = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
MAX_CHUNK_BYTES = 1 << 30  # a declared uncompressed size beyond this is damage, not data
MAX_PROBLEMS_KEPT = 20


@dataclass(frozen=True)
class McapMessage:
    """One message with its channel and schema; ``offset`` is the byte offset of its record
    (the chunk holding it, for a chunked file)."""

    channel: Channel
    schema: Schema | None
    log_time_ns: int
    publish_time_ns: int
    data: bytes
    offset: int


_new_object = object.__new__
_set_attribute = object.__setattr__
_log_time = operator.attrgetter("log_time_ns")


def _make_message(channel: Channel, schema: Schema | None, log_time_ns: int, publish_time_ns: int,
                  data: bytes, offset: int) -> McapMessage:
    """``McapMessage(...)`` at half the cost, for the per-message loop of a chunk.

    A frozen dataclass's ``__init__`` sets each field through ``object.__setattr__``
    (about 1 µs for six); setting the instance dictionary at once makes the same
    object (equal, same hash, same repr).
    """
    message = _new_object(McapMessage)
    _set_attribute(message, "__dict__", {
        "channel": channel, "schema": schema, "log_time_ns": log_time_ns,
        "publish_time_ns": publish_time_ns, "data": data, "offset": offset})
    return message


@dataclass
class McapReadReport:
    """What :func:`iter_mcap_messages` met besides messages."""

    messages: int = 0
    truncated_at: int | None = None  # byte offset of the incomplete record, when cut short
    complete: bool = False  # the footer and closing magic were read
    skipped_records: int = 0
    problems: list[str] = field(default_factory=list)

    def warnings(self, path: Path) -> list[str]:
        """Sentences for the user about damage that did not stop the read."""
        notes = []
        if self.truncated_at is not None:
            notes.append(f"{path}: the recording ends inside a record at byte {self.truncated_at} "
                         f"(a recorder that did not finish?); read the {self.messages:,} complete "
                         f"messages before it")
        elif not self.complete:
            notes.append(f"{path}: the recording has no footer (a recorder that did not finish?); "
                         f"read all {self.messages:,} messages")
        if self.skipped_records:
            notes.append(f"{path}: skipped {self.skipped_records} damaged record(s): "
                         + "; ".join(self.problems[:3]))
        return notes


def iter_mcap_messages(path: Path, report: McapReadReport, *, skip_bad: bool = False
                       ) -> Iterator[McapMessage]:
    """Every message of the MCAP file ``path`` in file order (a chunk's in log-time order).

    Raises
    ------
    InputError
        The file is missing or not an MCAP file, or a record is damaged (unless
        ``skip_bad``, which skips and counts damaged chunks).
    """
    with open_input(path, "rb") as handle:
        walker = _RecordWalker(path, handle, report, skip_bad)
        yield from walker.messages()


class _RecordWalker:
    def __init__(self, path: Path, handle: IO[bytes], report: McapReadReport, skip_bad: bool) -> None:
        self.path = path
        self.handle = handle
        self.report = report
        self.skip_bad = skip_bad
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}

    def messages(self) -> Iterator[McapMessage]:
        magic = self.handle.read(len(MAGIC))
        if magic != MAGIC:
            raise InputError(f"{self.path}: not an MCAP file (it does not start with the MCAP "
                             f"magic bytes)")
        size = os.fstat(self.handle.fileno()).st_size
        self._read_summary_declarations(size)
        records = _records(self.handle, len(MAGIC), size)
        try:
            for offset, opcode, body in records:
                if opcode == Opcode.FOOTER:
                    self.report.complete = True
                    return
                if opcode == Opcode.CHUNK:
                    yield from self._chunk_messages(body, offset)
                    continue
                try:
                    message = self._record(opcode, body, offset)
                except _Damaged as err:
                    self._damaged(f"byte {offset}: {err}", "records")
                    continue
                if message is not None:
                    yield message
        except _Overrun as cut:
            self.report.truncated_at = cut.offset

    def _read_summary_declarations(self, size: int) -> None:
        """Schemas and channels from the summary section, when the file has one.

        They repeat the data section's, so a message stays readable when the chunk
        that declared its channel is damaged and skipped.  A missing or damaged
        summary is not an error: the data section declares them too.
        """
        footer_at = size - len(MAGIC) - _FOOTER.size
        if footer_at < len(MAGIC):
            return
        self.handle.seek(footer_at)
        tail = self.handle.read(_FOOTER.size + len(MAGIC))
        opcode, length, summary_start, _, _ = _FOOTER.unpack(tail[:_FOOTER.size])
        if tail[_FOOTER.size:] == MAGIC and opcode == Opcode.FOOTER and length == 20 \
                and len(MAGIC) <= summary_start < footer_at:
            self.handle.seek(summary_start)
            try:
                for offset, kind, body in _records(self.handle, summary_start, footer_at):
                    if kind in (Opcode.SCHEMA, Opcode.CHANNEL):
                        self._record(kind, body, offset)
            except (_Overrun, _Damaged):
                pass
        self.handle.seek(len(MAGIC))

    def _record(self, opcode: int, body: bytes, offset: int) -> McapMessage | None:
        """Register a schema or channel, or return a message; other records are not needed."""
        try:
            stream = ReadDataStream(io.BytesIO(body))
            if opcode == Opcode.SCHEMA:
                schema = Schema.read(stream)
                self.schemas[schema.id] = schema
            elif opcode == Opcode.CHANNEL:
                channel = Channel.read(stream)
                self.channels[channel.id] = channel
            elif opcode == Opcode.MESSAGE:
                return self._message(Message.read(stream, len(body)), offset)
        except (McapError, struct.error, UnicodeDecodeError, ValueError, OverflowError) as err:
            raise _Damaged(f"a {_opcode_name(opcode)} record that does not parse ({err})") from err
        return None

    def _message(self, record: Message, offset: int) -> McapMessage:
        channel = self.channels.get(record.channel_id)
        if channel is None:
            raise _undeclared_channel(record.channel_id)
        self.report.messages += 1
        return McapMessage(channel, self.schemas.get(channel.schema_id), record.log_time,
                           record.publish_time, record.data, offset)

    def _chunk_messages(self, body: bytes, offset: int) -> Iterator[McapMessage]:
        try:
            messages = self._chunk_contents(body, offset)
        except _Damaged as err:
            self._damaged(f"byte {offset}: damaged chunk: {err}", "chunks")
            return
        messages.sort(key=_log_time)  # stable: ties keep file order
        yield from messages

    def _damaged(self, problem: str, what: str) -> None:
        """Raise for a damaged record, or with ``skip_bad`` count it as skipped."""
        if not self.skip_bad:
            raise InputError(f"{self.path}: {problem}; the file is corrupt (--skip-bad skips "
                             f"damaged {what}, counting them)")
        self.report.skipped_records += 1
        if len(self.report.problems) < MAX_PROBLEMS_KEPT:
            self.report.problems.append(problem)

    def _chunk_contents(self, body: bytes, offset: int) -> list[McapMessage]:
        chunk = _parse_chunk(body)
        data = _decompress(chunk)
        if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
            raise _Damaged(f"CRC mismatch (the chunk says {chunk.uncompressed_crc:#010x}, its "
                           f"data have {zlib.crc32(data):#010x})")
        before = self.report.messages
        try:
            messages = self._chunk_records(data, offset)
        except _Overrun as cut:
            self.report.messages = before
            raise _Damaged(f"a record at byte {cut.offset} of its data overruns them") from None
        except _Damaged:
            self.report.messages = before
            raise
        return messages


    def _chunk_records(self, data: bytes, offset: int) -> list[McapMessage]:
        """The messages of a chunk's decompressed ``data``; ``offset`` is the chunk's.

        The same walk as :func:`_records` over the buffer itself: a chunk holds
        thousands of small messages, and a stream and a parser object per record
        cost more than the message.  Every declared length is checked against the
        data before use; a Message record too short for its header, and every
        other record, is parsed by :meth:`_record` (its errors, its wording).
        """
        messages: list[McapMessage] = []
        append = messages.append
        unpack_prefix = _RECORD_PREFIX.unpack_from
        unpack_header = _MESSAGE_HEADER.unpack_from
        prefix_size, header_size = _RECORD_PREFIX.size, _MESSAGE_HEADER.size
        channels, schemas = self.channels, self.schemas
        end = len(data)
        at = 0
        taken = 0
        while at < end:
            if at + prefix_size > end:
                raise _Overrun(at)
            opcode, length = unpack_prefix(data, at)
            body_at = at + prefix_size
            next_at = body_at + length
            if next_at > end:
                raise _Overrun(at)
            if opcode == Opcode.MESSAGE and length >= header_size:
                channel_id, _, log_time_ns, publish_time_ns = unpack_header(data, body_at)
                channel = channels.get(channel_id)
                if channel is None:
                    raise _undeclared_channel(channel_id)
                append(_make_message(channel, schemas.get(channel.schema_id), log_time_ns,
                                     publish_time_ns, data[body_at + header_size:next_at], offset))
                taken += 1
            else:
                message = self._record(opcode, data[body_at:next_at], offset)
                if message is not None:
                    append(message)
            at = next_at
        self.report.messages += taken
        return messages


def _records(stream: IO[bytes], offset: int, end: int) -> Iterator[tuple[int, int, bytes]]:
    """(offset, opcode, body) of each record from ``offset``; :class:`_Overrun` at an incomplete one.

    A record's declared length is checked against ``end`` before it is read, so a
    damaged length never allocates.
    """
    while True:
        prefix = stream.read(_RECORD_PREFIX.size)
        if not prefix:
            return
        if len(prefix) < _RECORD_PREFIX.size:
            raise _Overrun(offset)
        opcode, length = _RECORD_PREFIX.unpack(prefix)
        if offset + _RECORD_PREFIX.size + length > end:
            raise _Overrun(offset)
        body = stream.read(length)
        if len(body) < length:  # the file shrank while being read
            raise _Overrun(offset)
        yield offset, opcode, body
        offset += _RECORD_PREFIX.size + length


class _Overrun(Exception):
    """A record starting at ``offset`` runs past the end of the data."""

    def __init__(self, offset: int) -> None:
        super().__init__(offset)
        self.offset = offset


class _Damaged(Exception):
    """A record's contents are inconsistent; the message says how."""


def _undeclared_channel(channel_id: int) -> _Damaged:
    return _Damaged(f"a message on channel {channel_id}, which no Channel record declared before it")


_CHUNK_HEAD = struct.Struct("<QQQII")  # start, end, uncompressed size, CRC, compression's length


def _parse_chunk(body: bytes) -> Chunk:
    """A Chunk record's fields (MCAP spec, "Chunk"), every length checked against ``body``."""
    if len(body) < _CHUNK_HEAD.size:
        raise _Damaged("its header is cut short")
    start, end, size, crc, name_length = _CHUNK_HEAD.unpack_from(body)
    at = _CHUNK_HEAD.size + name_length
    if at + 8 > len(body):
        raise _Damaged("its compression name runs past the record")
    (data_length,) = struct.unpack_from("<Q", body, at)
    if at + 8 + data_length != len(body):
        raise _Damaged(f"it declares {data_length:,} bytes of data, the record holds "
                       f"{len(body) - at - 8:,}")
    try:
        compression = body[_CHUNK_HEAD.size:at].decode()
    except UnicodeDecodeError as err:
        raise _Damaged(f"its compression name is not text ({err})") from err
    return Chunk(compression=compression, data=body[at + 8:], message_start_time=start,
                 message_end_time=end, uncompressed_crc=crc, uncompressed_size=size)


def _decompress(chunk: Chunk) -> bytes:
    """The chunk's records; a declared size is checked before anything that size is allocated."""
    if chunk.uncompressed_size > MAX_CHUNK_BYTES:
        raise _Damaged(f"it declares {chunk.uncompressed_size:,} bytes uncompressed, more than "
                       f"any sane chunk ({MAX_CHUNK_BYTES:,})")
    try:
        if chunk.compression == "":
            data = chunk.data
        elif chunk.compression == "zstd":
            _check_declared(zstandard.frame_content_size(chunk.data), chunk)
            data = _bounded(zstandard.ZstdDecompressor().stream_reader(chunk.data).read, chunk)
        elif chunk.compression == "lz4":
            _check_declared(lz4.frame.get_frame_info(chunk.data)["content_size"] or -1, chunk)
            data = _bounded(lz4.frame.LZ4FrameFile(io.BytesIO(chunk.data)).read, chunk)
        else:
            raise _Damaged(f"unknown compression {chunk.compression!r} (the MCAP spec allows "
                           f"'', 'zstd' and 'lz4')")
    except (zstandard.ZstdError, RuntimeError, ValueError, EOFError, OSError) as err:
        raise _Damaged(f"its {chunk.compression} data do not decompress ({err})") from err
    if len(data) != chunk.uncompressed_size:
        raise _Damaged(f"it decompresses to {len(data):,} bytes, not the {chunk.uncompressed_size:,} "
                       f"it declares")
    return data


_PIECE = 1 << 20


def _bounded(read: Callable[[int], bytes], chunk: Chunk) -> bytes:
    """Decompress piece by piece, stopping as soon as the output outgrows the declared size
    (a frame need not state its own size, and a small frame can expand enormously)."""
    out = bytearray()
    while piece := read(_PIECE):
        out += piece
        if len(out) > chunk.uncompressed_size:
            raise _Damaged(f"it decompresses to more than the {chunk.uncompressed_size:,} bytes it "
                           f"declares")
    return bytes(out)


def _check_declared(frame_size: int, chunk: Chunk) -> None:
    """A compressed frame's own declared size (-1: none) must be the chunk's."""
    if frame_size >= 0 and frame_size != chunk.uncompressed_size:
        raise _Damaged(f"its {chunk.compression} frame declares {frame_size:,} bytes, the chunk "
                       f"{chunk.uncompressed_size:,}")


def _opcode_name(opcode: int) -> str:
    try:
        return Opcode(opcode).name.title().replace("_", "")
    except ValueError:
        return f"opcode {opcode:#04x}"


__all__ = ["McapMessage", "McapReadReport", "iter_mcap_messages"]

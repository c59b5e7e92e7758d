"""sonarmap's own MCAP recordings: the CSV contract's fields, one JSON message a reading.

Written by ``sonarmap record`` and ``sonarmap convert``, read by every command
that takes a log.  The layout (schema version 1):

- profile ``""`` (not a ROS recording); a metadata record ``sonarmap`` with the
  writer's version and the schema version;
- one channel, topic ``/sonarmap/readings``, message encoding ``json``, schema
  ``sonarmap.SonarReading`` (encoding ``jsonschema``, :data:`READING_SCHEMA`), so
  Foxglove shows and plots the fields;
- one message a reading, with the CSV contract's columns as fields: ``time``
  (s), ``x``, ``y`` (m), ``theta`` (rad), ``sensor``, ``range`` (m) and,
  when the log has them, ``sensor_x``, ``sensor_y``, ``sensor_yaw`` and ``scan``.
  JSON has no infinities, so the REP 117 ranges are the strings ``"inf"`` (no
  echo), ``"-inf"`` (too close) and ``"nan"`` (error).  Numbers are written in the
  shortest form that reads back to the same float, so CSV -> MCAP -> CSV is lossless.
- a message's log time is its ``time`` in integer nanoseconds (clamped at 0, as
  MCAP times are unsigned); the ``time`` field, not the log time, is the reading's time.

Chunks are ZSTD-compressed (mcap's default).  :class:`NativeMcapWriter` either
writes atomically (``convert``: the file appears complete or not at all) or
streams (``record``: every :meth:`~NativeMcapWriter.flush` makes what was written
so far durable and readable, even if the process dies before closing).
"""

from __future__ import annotations

import json
import math
import operator
import os
from array import array
from collections import Counter
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import IO, Any

import numpy as np
from mcap.records import Channel, Schema
from mcap.writer import CompressionType, Writer

from sonarmap import __version__
from sonarmap.errors import InputError, LogFormatError, OutputError
from sonarmap.io.atomic import fsync_directory, temporary_beside, write_error
from sonarmap.io.csv_log import MAX_INDEX, MOUNT_COLUMNS, REQUIRED_COLUMNS, SCAN_COLUMN, LogOptions
from sonarmap.io.mcap_records import McapMessage
from sonarmap.readings import FloatArray, SonarLog

TOPIC = "/sonarmap/readings"
MAX_TIME_S = 2**64 / 1e9  # an MCAP log time is a u64 of nanoseconds
SCHEMA_NAME = "sonarmap.SonarReading"
SCHEMA_VERSION = "1"
MAX_PROBLEMS_KEPT = 20
_NON_FINITE = {"inf": math.inf, "-inf": -math.inf, "nan": math.nan}

_NUMBER = {"type": "number"}
READING_SCHEMA: dict[str, Any] = {
    "title": SCHEMA_NAME,
    "description": "One sonar reading in sonarmap's CSV log contract (metres, radians, REP 103 "
                   "world frame; REP 117 ranges as strings).",
    "type": "object",
    "properties": {
        "time": {**_NUMBER, "description": "seconds, non-decreasing"},
        "x": {**_NUMBER, "description": "robot x in the world frame, m"},
        "y": {**_NUMBER, "description": "robot y in the world frame, m"},
        "theta": {**_NUMBER, "description": "robot heading, rad, counter-clockwise from +x"},
        "sensor": {"type": "integer", "minimum": 0, "description": "transducer index"},
        "range": {"description": "m; 'inf' no echo, '-inf' too close, 'nan' error (REP 117)",
                  "oneOf": [{"type": "number"}, {"enum": list(_NON_FINITE)}]},
        "sensor_x": {**_NUMBER, "description": "transducer mount x in the robot frame, m"},
        "sensor_y": {**_NUMBER, "description": "transducer mount y in the robot frame, m"},
        "sensor_yaw": {**_NUMBER, "description": "transducer mount yaw in the robot frame, rad"},
        "scan": {"type": "integer", "minimum": 0, "description": "readings fired together"},
    },
    "required": list(REQUIRED_COLUMNS),
    "additionalProperties": False,
}
_FIELDS = (*REQUIRED_COLUMNS, *MOUNT_COLUMNS, SCAN_COLUMN)
_INTEGER_FIELDS = frozenset(("sensor", SCAN_COLUMN))
_ENCODER = json.JSONEncoder(separators=(",", ":"))  # json.dumps(..., separators=...) makes one a call


class NativeMcapWriter:
    """Context manager writing a native recording; see the module docstring.

    Parameters
    ----------
    path
        The recording to write; its directory must exist.
    overwrite
        Replace an existing file; without it an existing file is an :class:`OutputError`.
    streaming
        Write into ``path`` itself as readings arrive (for a recorder), instead of
        into a temporary file renamed into place on a clean close.
    """

    def __init__(self, path: str | Path, *, overwrite: bool = False, streaming: bool = False) -> None:
        self.path = Path(path)
        self.overwrite = overwrite
        self.streaming = streaming
        self.readings = 0
        self._handle: IO[bytes] | None = None
        self._temp: Path | None = None
        self._writer: Writer | None = None
        self._channel = 0
        self._columns: tuple[str, ...] | None = None

    def __enter__(self) -> NativeMcapWriter:
        _refuse_overwrite(self.path, self.overwrite)
        if not self.path.parent.is_dir():
            raise OutputError(f"{self.path}: directory {self.path.parent} does not exist")
        try:
            if self.streaming:
                self._handle = self.path.open("wb" if self.overwrite else "xb")
            else:
                fd, self._temp = temporary_beside(self.path)
                self._handle = os.fdopen(fd, "wb")
        except FileExistsError as err:
            raise OutputError(f"{self.path}: exists; pass --overwrite to replace it") from err
        except OSError as err:
            raise OutputError(f"{self.path}: cannot write there: {err.strerror}") from err
        writer = Writer(self._handle, compression=CompressionType.ZSTD)
        writer.start(profile="", library=f"sonarmap {__version__}")
        writer.add_metadata("sonarmap", {"version": __version__, "schema_version": SCHEMA_VERSION})
        schema = writer.register_schema(SCHEMA_NAME, "jsonschema",
                                        json.dumps(READING_SCHEMA).encode())
        self._channel = writer.register_channel(TOPIC, "json", schema)
        self._writer = writer
        return self

    def write_reading(self, reading: Mapping[str, float | int]) -> None:
        """Append one reading: the CSV contract's fields by name (ranges as floats, ±inf, NaN).

        Raises :class:`InputError` for a time no MCAP log time can hold (beyond 2^64 ns).
        """
        assert self._writer is not None, "use NativeMcapWriter as a context manager"
        message = {name: _json_value(name, reading[name]) for name in _FIELDS if name in reading}
        time_s = float(reading["time"])
        if not time_s < MAX_TIME_S:
            raise InputError(f"{self.path}: reading {self.readings + 1}: time {time_s!r} s is beyond "
                             f"what an MCAP log time can hold ({MAX_TIME_S:.4g} s, 2**64 ns)")
        time_ns = min(max(0, round(time_s * 1e9)), 2**64 - 1)
        try:  # a chunk that fills up is written out here
            self._writer.add_message(self._channel, log_time=time_ns, publish_time=time_ns,
                                     data=_ENCODER.encode(message).encode())
        except OSError as err:
            raise write_error(self.path, err) from err
        self.readings += 1

    def write(self, log: SonarLog) -> None:
        """Append every reading of ``log``; every log written must have the same columns."""
        columns: dict[str, list[Any]] = {
            "time": log.time_s.tolist(), "x": log.robot_x_m.tolist(), "y": log.robot_y_m.tolist(),
            "theta": log.robot_theta_rad.tolist(), "sensor": log.sensor.tolist(),
            "range": log.range_m.tolist(),
        }
        if log.mount_x_m is not None and log.mount_y_m is not None and log.mount_yaw_rad is not None:
            columns.update(sensor_x=log.mount_x_m.tolist(), sensor_y=log.mount_y_m.tolist(),
                           sensor_yaw=log.mount_yaw_rad.tolist())
        if log.scan is not None:
            columns[SCAN_COLUMN] = log.scan.tolist()
        if self._columns is None:
            self._columns = tuple(columns)
        elif self._columns != tuple(columns):
            raise ValueError(f"columns {list(columns)} differ from the log's {list(self._columns)}")
        for row in zip(*columns.values(), strict=True):
            self.write_reading(dict(zip(columns, row, strict=True)))

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """Append an MCAP metadata record ``name`` (e.g. a recording's start, a gap in it).

        Readers list them with ``mcap.reader.make_reader(stream).iter_metadata()``
        (a file cut short, without a summary: ``NonSeekingReader(stream).iter_metadata()``).
        """
        assert self._writer is not None, "use NativeMcapWriter as a context manager"
        try:
            self._writer.add_metadata(name, dict(data))
        except OSError as err:
            raise write_error(self.path, err) from err

    def flush(self) -> None:
        """Close the chunk in progress and make everything written so far durable (fsync)."""
        assert self._writer is not None and self._handle is not None
        try:
            self._writer.flush()  # type: ignore[no-untyped-call]
            os.fsync(self._handle.fileno())
        except OSError as err:
            raise write_error(self.path, err) from err

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 trace: TracebackType | None) -> None:
        assert self._writer is not None and self._handle is not None
        try:
            if kind is None or self.streaming:  # a recording keeps what it received
                self._finish(self._writer, self._handle)
        finally:
            if not self._handle.closed:
                self._handle.close()
            if self._temp is not None:
                self._temp.unlink(missing_ok=True)

    def _finish(self, writer: Writer, handle: IO[bytes]) -> None:
        try:
            writer.finish()  # type: ignore[no-untyped-call]
            handle.flush()
            os.fsync(handle.fileno())
            handle.close()
            if self._temp is not None:
                _refuse_overwrite(self.path, self.overwrite)
                os.replace(self._temp, self.path)
            fsync_directory(self.path.parent)
        except OSError as err:
            raise write_error(self.path, err) from err


def write_native_mcap(path: str | Path, log: SonarLog, *, overwrite: bool = False) -> Path:
    """Write ``log`` to ``path`` atomically as a native recording; returns the path."""
    with NativeMcapWriter(path, overwrite=overwrite) as writer:
        writer.write(log)
    return writer.path


class NativeCollector:
    """Gathers the readings of a native recording from its messages, in order.

    Each message is checked against the schema's rules: the field names, the
    types, finite numbers, non-decreasing time and scan, a sensor index the ring
    has (unless the mounts are given).  A bad message raises
    :class:`LogFormatError` naming the topic, the message's number and log time,
    the field and the value, or with ``options.skip_bad`` is counted and skipped.

    Speed: a message like the first good one (the same fields, each of the type
    the writer writes, every value plainly valid) is taken by :meth:`_take_plain`,
    a few comparisons on the whole message.  Anything else goes through the
    field-by-field checks of :meth:`_parse` and :meth:`_add`, which decide and word
    every error; the plain path only ever takes messages they would take, so
    both paths give the same readings, errors and skips.
    """

    def __init__(self, path: Path, options: LogOptions) -> None:
        self.path = path
        self.options = options
        self.columns: tuple[str, ...] | None = None  # the first good reading's fields, _FIELDS order
        self.values = array("d")  # the readings' values, row after row; 8 bytes a value
        self.last_time = -math.inf
        self.last_scan = -math.inf
        self.count = 0
        self.skipped: Counter[str] = Counter()
        self.problems: list[str] = []
        self.kept = 0  # problems kept over the whole recording
        self._channel: Channel | None = None  # the channel and schema of the last reading taken
        self._schema: Schema | None = None
        self._plain: _PlainReading | None = None

    def accept(self, message: McapMessage) -> bool:
        """Take ``message`` if it is a native reading; False for any other message."""
        if message.channel is not self._channel or message.schema is not self._schema:
            schema = message.schema
            if (schema is None or schema.name != SCHEMA_NAME
                    or message.channel.message_encoding != "json"):
                return False
            self._channel, self._schema = message.channel, schema
        self.count += 1
        if self._plain is not None and self._take_plain(self._plain, message.data):
            return True
        try:
            self._add(self._parse(message))
        except LogFormatError as err:
            if not self.options.skip_bad:
                raise
            self.skipped["malformed_message"] += 1
            if self.kept < MAX_PROBLEMS_KEPT:
                self.problems.append(str(err))
                self.kept += 1
        return True

    def _take_plain(self, plain: _PlainReading, data: bytes) -> bool:
        """Take ``data`` if it is plainly a good reading; False leaves it to the full checks.

        ``raw_decode`` of the UTF-8 text is what ``json.loads`` does for such bytes,
        without its encoding detection; the sum of the values is finite only when
        every value is (a sum that overflows goes to the full checks, which take it).
        """
        try:
            text = data.decode()
            fields, end = _DECODER.raw_decode(text)
            if end != len(text) or type(fields) is not dict or fields.keys() != plain.names:
                return False
            values = plain.get(fields)
            if tuple(map(type, values)) != plain.types:
                return False
            time_s, sensor, range_m = values[0], values[_SENSOR_AT], values[_RANGE_AT]
            total = sum(values)
        except (UnicodeDecodeError, ValueError, OverflowError):  # JSONDecodeError is a ValueError
            return False
        if not (total - total == 0.0 and time_s >= self.last_time and 0 <= sensor < plain.sensors
                and range_m >= 0.0):
            return False
        if plain.scan_at is not None:
            scan = values[plain.scan_at]
            if not scan >= self.last_scan or scan < 0 or scan > MAX_INDEX:
                return False
            self.last_scan = scan
        self.last_time = time_s
        self.values.extend(values)
        return True

    def _error(self, message: McapMessage, problem: str, name: str | None = None,
               value: object = None) -> LogFormatError:
        where = (f"{self.path}: {message.channel.topic} message {self.count} "
                 f"(log time {message.log_time_ns} ns, record at byte {message.offset})")
        if name is not None:
            problem = f"field '{name}' = {json.dumps(value)}: {problem}"
        return LogFormatError(where, 0, problem)

    def _parse(self, message: McapMessage) -> dict[str, float]:
        try:
            fields = json.loads(message.data)
        except (UnicodeDecodeError, json.JSONDecodeError) as err:
            raise self._error(message, f"not JSON ({err})") from None
        if not isinstance(fields, dict):
            raise self._error(message, "not a JSON object")
        unknown = sorted(set(fields) - set(_FIELDS))
        missing = [name for name in REQUIRED_COLUMNS if name not in fields]
        if unknown or missing:
            raise self._error(message, f"fields {', '.join(unknown)} unknown" if unknown
                              else f"lacks {', '.join(missing)}")
        mounts = [name for name in MOUNT_COLUMNS if name in fields]
        if mounts and len(mounts) != len(MOUNT_COLUMNS):
            raise self._error(message, f"give all of {', '.join(MOUNT_COLUMNS)} or none")
        return {name: self._value(message, name, value, bool(mounts)) for name, value in fields.items()}

    def _value(self, message: McapMessage, name: str, value: object, has_mounts: bool) -> float:
        if name == "range" and isinstance(value, str) and value in _NON_FINITE:
            return _NON_FINITE[value]
        if name in ("sensor", SCAN_COLUMN):
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise self._error(message, "must be a non-negative integer", name, value)
            if value > MAX_INDEX:
                raise self._error(message, f"too large: an index is at most {MAX_INDEX:,} "
                                           f"(2**53 - 1)", name, value)
            count = self.options.sensor_count
            if name == "sensor" and not has_mounts and value >= count:
                raise self._error(message, f"unknown transducer: the configured ring has {count} "
                                           f"(0..{count - 1}); set sensors.count", name, value)
            return value
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise self._error(message, "must be a finite number" + (
                " or 'inf', '-inf', 'nan'" if name == "range" else ""), name, value)
        if name == "range" and value < 0:
            raise self._error(message, "a range cannot be negative; use '-inf' for 'too close' "
                                       "(REP 117)", name, value)
        return float(value)

    def _add(self, fields: dict[str, float]) -> None:
        if fields["time"] < self.last_time:
            raise LogFormatError(str(self.path), 0, f"{TOPIC} message {self.count}: time goes "
                                 f"backwards (the previous reading has {self.last_time!r})", "time",
                                 repr(fields["time"]))
        if fields.get(SCAN_COLUMN, self.last_scan) < self.last_scan:
            raise LogFormatError(str(self.path), 0, f"{TOPIC} message {self.count}: scan numbers "
                                 f"must not decrease", SCAN_COLUMN, repr(fields[SCAN_COLUMN]))
        if self.columns is None:
            self.columns = tuple(name for name in _FIELDS if name in fields)
            self._plain = _PlainReading.of(self.columns, self.options)
        if set(fields) != set(self.columns):
            raise LogFormatError(str(self.path), 0, f"{TOPIC} message {self.count}: fields "
                                 f"{sorted(fields)} differ from the first reading's "
                                 f"{sorted(self.columns)}")
        self.last_time = fields["time"]
        self.last_scan = fields.get(SCAN_COLUMN, self.last_scan)
        self.values.extend([fields[name] for name in self.columns])

    @property
    def pending(self) -> int:
        """Readings gathered and not yet taken."""
        return len(self.values) // len(self.columns) if self.columns else 0

    def take(self) -> SonarLog:
        """The readings and skips gathered since the last take (there must be readings)."""
        log = self._log()
        self.values = array("d")
        self.skipped, self.problems = Counter(), []
        return log

    def second_pass(self) -> None:
        """None: a native recording's readings need no second pass over the file."""
        return None

    def finish(self) -> SonarLog | None:
        """The readings gathered since the last take, or None when there were no native messages."""
        if self.count == 0:
            return None
        if self.columns is None:
            raise InputError(f"{self.path}: no usable readings: all {self.skipped.total()} "
                             f"messages are malformed; the first: {self.problems[0]}")
        return self._log()

    def _log(self) -> SonarLog:
        columns = self.columns
        assert columns is not None
        table = np.frombuffer(self.values, dtype=np.float64).reshape(-1, len(columns))

        def column(name: str) -> FloatArray:
            return np.ascontiguousarray(table[:, columns.index(name)])

        def optional(name: str) -> FloatArray | None:
            return column(name) if name in columns else None

        return SonarLog(
            source=str(self.path), time_s=column("time"), robot_x_m=column("x"),
            robot_y_m=column("y"), robot_theta_rad=column("theta"),
            sensor=column("sensor").astype(np.int64), range_m=column("range"),
            mount_x_m=optional("sensor_x"), mount_y_m=optional("sensor_y"),
            mount_yaw_rad=optional("sensor_yaw"),
            scan=column(SCAN_COLUMN).astype(np.int64) if SCAN_COLUMN in columns else None,
            skipped=self.skipped, problems=tuple(self.problems),
        )


_DECODER = json.JSONDecoder()  # json.loads' own decoder: the same objects for the same text
_SENSOR_AT = _FIELDS.index("sensor")  # the required fields come first, in _FIELDS order
_RANGE_AT = _FIELDS.index("range")


@dataclass(frozen=True)
class _PlainReading:
    """What a plainly good reading looks like, given the first good reading's ``columns``.

    ``names`` its fields; ``get`` their values in ``columns`` order; ``types`` the
    types :class:`NativeMcapWriter` writes (integers for ``sensor`` and ``scan``,
    floats otherwise: an integer ``x`` or a string range is valid but takes the
    full checks); ``sensors`` the bound on ``sensor`` (none when mounts are given).
    """

    names: frozenset[str]
    get: Callable[[dict[str, Any]], tuple[Any, ...]]
    types: tuple[type, ...]
    sensors: float
    scan_at: int | None

    @classmethod
    def of(cls, columns: tuple[str, ...], options: LogOptions) -> _PlainReading:
        return cls(
            names=frozenset(columns), get=operator.itemgetter(*columns),
            types=tuple(int if name in ("sensor", SCAN_COLUMN) else float for name in columns),
            sensors=MAX_INDEX + 1 if MOUNT_COLUMNS[0] in columns else options.sensor_count,
            scan_at=columns.index(SCAN_COLUMN) if SCAN_COLUMN in columns else None,
        )


def _json_value(name: str, value: float | int) -> float | int | str:
    if name in _INTEGER_FIELDS:
        return int(value)
    value = float(value)
    if value - value == 0.0:  # finite; math.isfinite costs a call
        return value
    if name != "range":
        raise ValueError(f"{name} must be finite, got {value!r}")
    return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")


def _refuse_overwrite(path: Path, overwrite: bool) -> None:
    if path.is_dir():
        raise OutputError(f"{path}: is a directory, not a log file")
    if path.exists() and not overwrite:
        raise OutputError(f"{path}: exists; pass --overwrite to replace it")


__all__ = ["READING_SCHEMA", "SCHEMA_NAME", "TOPIC", "NativeCollector", "NativeMcapWriter",
           "write_native_mcap"]

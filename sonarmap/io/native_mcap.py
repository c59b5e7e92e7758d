"""sonarmap's own MCAP recordings: the CSV contract's fields, one JSON message a reading.

Written by ``sonarmap record`` and ``sonarmap convert`` (this module), read by every
command that takes a log (:mod:`sonarmap.io.native_collector`).  The layout (schema version 1):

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
import os
from collections.abc import Mapping
from pathlib import Path
from types import TracebackType
from typing import IO, Any

from mcap.writer import CompressionType, Writer

from sonarmap import __version__
from sonarmap.errors import InputError, OutputError
from sonarmap.io.atomic import fsync_directory, temporary_beside, write_error
from sonarmap.io.csv_log import MOUNT_COLUMNS, REQUIRED_COLUMNS, SCAN_COLUMN
from sonarmap.readings import SonarLog

TOPIC = "/sonarmap/readings"
MAX_TIME_S = 2**64 / 1e9  # an MCAP log time is a u64 of nanoseconds
SCHEMA_NAME = "sonarmap.SonarReading"
SCHEMA_VERSION = "1"
NON_FINITE = {"inf": math.inf, "-inf": -math.inf, "nan": math.nan}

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
                  "oneOf": [{"type": "number"}, {"enum": list(NON_FINITE)}]},
        "sensor_x": {**_NUMBER, "description": "transducer mount x in the robot frame, m"},
        "sensor_y": {**_NUMBER, "description": "transducer mount y in the robot frame, m"},
        "sensor_yaw": {**_NUMBER, "description": "transducer mount yaw in the robot frame, rad"},
        "scan": {"type": "integer", "minimum": 0, "description": "readings fired together"},
    },
    "required": list(REQUIRED_COLUMNS),
    "additionalProperties": False,
}
FIELDS = (*REQUIRED_COLUMNS, *MOUNT_COLUMNS, SCAN_COLUMN)
INTEGER_FIELDS = frozenset(("sensor", SCAN_COLUMN))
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
        message = {name: _json_value(name, reading[name]) for name in FIELDS if name in reading}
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


def _json_value(name: str, value: float | int) -> float | int | str:
    if name in INTEGER_FIELDS:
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


__all__ = ["FIELDS", "INTEGER_FIELDS", "MAX_TIME_S", "NON_FINITE", "READING_SCHEMA", "SCHEMA_NAME",
           "SCHEMA_VERSION", "TOPIC", "NativeMcapWriter", "write_native_mcap"]

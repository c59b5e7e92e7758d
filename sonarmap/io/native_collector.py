"""Reading sonarmap's own MCAP recordings (the layout of :mod:`sonarmap.io.native_mcap`): each
message checked against the schema's rules, readings gathered in order, bad ones refused or
counted and skipped with the topic, message number, log time, field and value.
"""

from __future__ import annotations

import json
import math
import operator
from array import array
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from mcap.records import Channel, Schema

from sonarmap.errors import InputError, LogFormatError
from sonarmap.io.csv_log import MAX_INDEX, MOUNT_COLUMNS, REQUIRED_COLUMNS, SCAN_COLUMN, LogOptions
from sonarmap.io.mcap_records import McapMessage
from sonarmap.io.native_mcap import FIELDS, NON_FINITE, SCHEMA_NAME, TOPIC
from sonarmap.readings import FloatArray, SonarLog

MAX_PROBLEMS_KEPT = 20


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
        self.columns: tuple[str, ...] | None = None  # the first good reading's fields, FIELDS order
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
        unknown = sorted(set(fields) - set(FIELDS))
        missing = [name for name in REQUIRED_COLUMNS if name not in fields]
        if unknown or missing:
            raise self._error(message, f"fields {', '.join(unknown)} unknown" if unknown
                              else f"lacks {', '.join(missing)}")
        mounts = [name for name in MOUNT_COLUMNS if name in fields]
        if mounts and len(mounts) != len(MOUNT_COLUMNS):
            raise self._error(message, f"give all of {', '.join(MOUNT_COLUMNS)} or none")
        return {name: self._value(message, name, value, bool(mounts)) for name, value in fields.items()}

    def _value(self, message: McapMessage, name: str, value: object, has_mounts: bool) -> float:
        if name == "range" and isinstance(value, str) and value in NON_FINITE:
            return NON_FINITE[value]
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
            self.columns = tuple(name for name in FIELDS if name in fields)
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
_SENSOR_AT = FIELDS.index("sensor")  # the required fields come first, in FIELDS order
_RANGE_AT = FIELDS.index("range")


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


__all__ = ["MAX_PROBLEMS_KEPT", "NativeCollector"]

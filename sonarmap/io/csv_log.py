"""The CSV log contract: one reading a row.

Columns (a header row names them, in any order; ``#`` lines are comments):

=============  =============================================================
``time``       seconds, finite, non-decreasing
``x``, ``y``   robot position in the world frame, metres
``theta``      robot heading, radians, counter-clockwise from +x (REP 103)
``sensor``     integer index of the transducer (0-based)
``range``      metres; empty or ``inf``: no echo, ``-inf``: too close, ``nan``:
               erroneous (REP 117)
=============  =============================================================

Optional: ``sensor_x``, ``sensor_y``, ``sensor_yaw`` (all three: the
transducer's mount in the robot frame, metres and radians, overriding the
configured ring) and ``scan`` (an integer grouping readings fired together,
non-decreasing).  Any other column is an error unless unknown columns are allowed.
"""

from __future__ import annotations

import math
import re
from array import array
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from sonarmap.config import RosConfig, SensorConfig
from sonarmap.errors import InputError, LogFormatError
from sonarmap.io.atomic import open_input
from sonarmap.io.csv_blocks import BLOCK_BYTES, Floats, parse_block
from sonarmap.readings import SonarLog

POSE_COLUMNS = ("time", "x", "y", "theta")
REQUIRED_COLUMNS = (*POSE_COLUMNS, "sensor", "range")
MOUNT_COLUMNS = ("sensor_x", "sensor_y", "sensor_yaw")
SCAN_COLUMN = "scan"
KNOWN_COLUMNS = (*REQUIRED_COLUMNS, *MOUNT_COLUMNS, SCAN_COLUMN)
MAX_PROBLEMS_KEPT = 20
MAX_INDEX = 2**53 - 1  # sensor and scan numbers live in float64 columns, exact up to here
_UNDECODABLE = re.compile("[\udc80-\udcff]")  # bytes the UTF-8 decoder could not read


@dataclass(frozen=True)
class LogOptions:
    """How to read a log: how strictly, and what a ROS 2 recording's topics and frames are.

    ``sensors`` is the configured ring (``None``: the default ring with
    ``sensor_count`` transducers), which places transducers a recording gives
    no mount for; ``ros`` chooses topics, frames and the pose source.
    """

    sensor_count: int
    allow_unknown_columns: bool = False
    skip_bad: bool = False
    sensors: SensorConfig | None = None
    ros: RosConfig = field(default_factory=RosConfig)

    def ring(self) -> SensorConfig:
        """The configured ring."""
        return self.sensors if self.sensors is not None else SensorConfig(count=self.sensor_count)


def iter_csv_log(path: Path, options: LogOptions, chunk_readings: int, *,
                 by_blocks: bool = True) -> Iterator[SonarLog]:
    """Read a CSV log in chunks of ``chunk_readings`` readings (the last one carries the rest).

    Raises :class:`LogFormatError` naming the line, column and value, or
    :class:`InputError` for a log without readings.  ``by_blocks=False`` reads
    it row by row only (the reference the block parser, :mod:`csv_blocks`, is
    tested against); the result is the same.
    """
    if chunk_readings < 1:
        raise ValueError(f"chunk_readings must be at least 1, not {chunk_readings}")
    units = _units(path) if by_blocks else _reference_units(path)
    first = next(units, None)
    if first is None:
        raise InputError(f"{path}: empty log (no header row, no readings)")
    assert isinstance(first, list)  # both start with the header row alone
    header = first[0]
    columns = _parse_header(path, *header, options)
    parser = _RowParser(str(path), columns, options)
    readings = 0
    for unit in units:
        if isinstance(unit, _Block):
            values = parser.parse_block(unit.data)
            if values is not None:
                for chunk in parser.extend(values, unit.number, chunk_readings):
                    readings += len(chunk)
                    yield chunk
                continue
            unit = _text_lines(path, unit.data, unit.number, "utf-8")
        for number, text in unit:
            try:
                parser.parse(number, text)
            except LogFormatError as err:
                if not options.skip_bad:
                    raise
                parser.skip(err)
            if len(parser.rows["time"]) >= chunk_readings:
                readings += chunk_readings
                yield parser.take()
    if not readings and not parser.rows["time"]:
        if parser.problems:
            raise InputError(f"{path}: no usable readings: all {parser.skipped.total()} rows "
                             f"are malformed; the first: {parser.problems[0]}")
        raise InputError(f"{path}: no readings after the header (line {header[0]})")
    yield parser.take()


def _reference_units(path: Path) -> Iterator[list[tuple[int, str]] | Iterator[tuple[int, str]]]:
    """The header row, then the other rows, read row by row by :func:`_numbered_lines`."""
    lines = _numbered_lines(path)
    header = next(lines, None)
    if header is not None:
        yield [header]
        yield lines


def _numbered_lines(path: Path) -> Iterator[tuple[int, str]]:
    """(line number, text) of each non-blank, non-comment line, read row by row (the reference).

    Any line ending (LF, CRLF, CR) is accepted; bytes that are not UTF-8 are kept
    as surrogates by the decoder so the error can name their line.
    """
    with open_input(path, encoding="utf-8-sig", errors="surrogateescape", newline=None) as handle:
        for number, raw in enumerate(handle, start=1):
            yield from _line(path, number, raw)


def _line(path: Path, number: int, raw: str) -> Iterator[tuple[int, str]]:
    """The line, unless it is blank or a comment; an error if it holds undecodable bytes."""
    text = raw.strip()
    if _UNDECODABLE.search(text):
        raise LogFormatError(str(path), number, "not UTF-8 text")
    if text and not text.startswith("#"):
        yield number, text


@dataclass(frozen=True)
class _Block:
    """Whole lines of the file from line ``number`` on, ending in ``\\n``, with no ``\\r``."""

    number: int
    data: bytes


def _units(path: Path) -> Iterator[list[tuple[int, str]] | Iterator[tuple[int, str]] | _Block]:
    """The file's header row, then its other rows as :func:`_numbered_lines` reads them, in blocks.

    A block holding a ``\\r`` (a CR ends a line too) comes as its lines, and so
    do the blocks up to the header row; the rest of the header's block is a block.
    """
    number = 1
    header = None
    for data in _blocks(path):
        if header is not None and b"\r" not in data:
            yield _Block(number, data)
            number += data.count(b"\n")
            continue
        encoding = "utf-8" if number > 1 else "utf-8-sig"
        lines = _text_lines(path, data, number, encoding)
        if header is None:
            header = next(lines, None)
            if header is None:
                number += len(_translated(data, encoding))
                continue
            yield [header]
            if b"\r" not in data:
                cut = 0
                for _ in range(header[0] - number + 1):
                    cut = data.index(b"\n", cut) + 1
                if cut < len(data):
                    yield _Block(header[0] + 1, data[cut:])
                number += data.count(b"\n")
                continue
        yield lines
        number += len(_translated(data, encoding))


def _blocks(path: Path) -> Iterator[bytes]:
    """The file in blocks of whole lines, about :data:`BLOCK_BYTES` each; each ends in a line end.

    A block is cut after the last LF, or after the last CR not ending what was read
    (it may be the first half of a CRLF).  Only the bytes just read are searched, so a
    file with no line end for a long stretch is gathered in pieces, not copied again
    and again.
    """
    with open_input(path, "rb") as handle:
        pieces: list[bytes] = []
        while data := handle.read(BLOCK_BYTES):
            cut = max(data.rfind(b"\n"), data.rfind(b"\r", 0, len(data) - 1)) + 1
            if cut:
                yield b"".join((*pieces, data[:cut]))
                pieces = [data[cut:]]
            else:
                pieces.append(data)
        rest = b"".join(pieces)
        if rest:
            yield rest + b"\n"  # the same lines: a line end at the end of the file adds none


def _translated(data: bytes, encoding: str) -> list[str]:
    """The block's lines as text, line ends (LF, CRLF, CR) dropped."""
    text = data.decode(encoding, "surrogateescape").replace("\r\n", "\n").replace("\r", "\n")
    return text.split("\n")[:-1]  # data ends in a line end


def _text_lines(path: Path, data: bytes, number: int, encoding: str) -> Iterator[tuple[int, str]]:
    """:func:`_numbered_lines` of a block whose first line is line ``number``."""
    for offset, raw in enumerate(_translated(data, encoding)):
        yield from _line(path, number + offset, raw)


def _parse_header(path: Path, number: int, text: str, options: LogOptions) -> list[str | None]:
    """Column names in file order; ``None`` for an allowed unknown column."""
    names = [name.strip() for name in text.split(",")]
    where = str(path)
    seen: set[str] = set()
    for name in names:
        if name in seen:
            raise LogFormatError(where, number, f"column '{name}' appears twice in the header")
        seen.add(name)
    missing = [c for c in REQUIRED_COLUMNS if c not in seen]
    if missing:
        raise LogFormatError(
            where, number,
            f"header lacks {', '.join(missing)}; a log needs {','.join(REQUIRED_COLUMNS)}"
            f" (optional: {','.join((*MOUNT_COLUMNS, SCAN_COLUMN))}); got {text!r}",
        )
    mounts = [c for c in MOUNT_COLUMNS if c in seen]
    if mounts and len(mounts) != len(MOUNT_COLUMNS):
        raise LogFormatError(where, number, f"give all of {', '.join(MOUNT_COLUMNS)} or none; "
                                            f"got only {', '.join(mounts)}")
    unknown = [name for name in names if name not in KNOWN_COLUMNS]
    if unknown and not options.allow_unknown_columns:
        raise LogFormatError(
            where, number,
            f"unknown column(s) {', '.join(repr(u) for u in unknown)}; known columns are "
            f"{', '.join(KNOWN_COLUMNS)} (set input.allow_unknown_columns=true to ignore others)",
        )
    return [name if name in KNOWN_COLUMNS else None for name in names]


class _RowParser:
    """Parses rows one by one, keeping the columns and the ordering checks."""

    def __init__(self, path: str, columns: list[str | None], options: LogOptions) -> None:
        self.path = path
        self.columns = columns
        self.options = options
        self.has_mounts = MOUNT_COLUMNS[0] in columns
        # 8 bytes a value (a list of floats would hold ~32): logs of millions of rows
        self.rows: dict[str, array[float]] = {c: array("d") for c in columns if c is not None}
        self.last_time = -math.inf
        self.last_time_line = 0
        self.last_scan = -math.inf
        self.skipped: Counter[str] = Counter()
        self.problems: list[str] = []
        self.kept = 0  # problems kept over the whole log

    def parse(self, number: int, text: str) -> None:
        fields = text.split(",")
        if len(fields) != len(self.columns):
            raise LogFormatError(self.path, number, f"expected {len(self.columns)} fields, "
                                                    f"got {len(fields)}")
        values: dict[str, float] = {}
        for name, raw in zip(self.columns, fields, strict=True):
            if name is not None:
                values[name] = self._value(number, name, raw.strip())
        if values["time"] < self.last_time:
            raise LogFormatError(self.path, number, f"time goes backwards (line "
                                 f"{self.last_time_line} has {self.last_time!r})", "time",
                                 fields[self.columns.index("time")].strip())
        if SCAN_COLUMN in values and values[SCAN_COLUMN] < self.last_scan:
            raise LogFormatError(self.path, number, "scan numbers must not decrease", SCAN_COLUMN,
                                 fields[self.columns.index(SCAN_COLUMN)].strip())
        self.last_time, self.last_time_line = values["time"], number
        self.last_scan = values.get(SCAN_COLUMN, self.last_scan)
        for name, value in values.items():
            self.rows[name].append(value)

    def _value(self, number: int, name: str, raw: str) -> float:
        if name == "range":
            return self._range(number, raw)
        if name in ("sensor", SCAN_COLUMN):
            return self._index(number, name, raw)
        try:
            value = float(raw)
        except ValueError:
            raise LogFormatError(self.path, number, "not a number", name, raw) from None
        if not math.isfinite(value):
            raise LogFormatError(self.path, number, "must be a finite number", name, raw)
        return value

    def _range(self, number: int, raw: str) -> float:
        if not raw:
            return math.inf
        try:
            value = float(raw)
        except ValueError:
            raise LogFormatError(self.path, number, "not a number; expected metres, or empty, "
                                 "inf, -inf or nan (REP 117)", "range", raw) from None
        if value < 0 and value != -math.inf:
            raise LogFormatError(self.path, number, "a range cannot be negative; use -inf for "
                                 "'too close' (REP 117)", "range", raw)
        return value

    def _index(self, number: int, name: str, raw: str) -> float:
        try:
            value = int(raw)
        except ValueError:
            raise LogFormatError(self.path, number, "not an integer", name, raw) from None
        if value < 0:
            raise LogFormatError(self.path, number, "must not be negative", name, raw)
        if value > MAX_INDEX:
            raise LogFormatError(self.path, number, f"too large: an index is at most {MAX_INDEX:,} "
                                                    f"(2**53 - 1)", name, raw[:40])
        count = self.options.sensor_count
        if name == "sensor" and not self.has_mounts and value >= count:
            raise LogFormatError(
                self.path, number,
                f"unknown transducer: the configured ring has {count} (0..{count - 1}); "
                f"set sensors.count, or give the mount in {','.join(MOUNT_COLUMNS)} columns",
                name, raw,
            )
        return value

    def parse_block(self, data: bytes) -> dict[str, Floats] | None:
        """:func:`~sonarmap.io.csv_blocks.parse_block` of rows following those parsed so far."""
        count = self.options.sensor_count
        return parse_block(data, self.columns, MAX_INDEX + 1 if self.has_mounts else count,
                           MAX_INDEX + 1, self.last_time, self.last_scan)

    def extend(self, values: dict[str, Floats], number: int,
               chunk_readings: int) -> Iterator[SonarLog]:
        """Append a block's rows (lines ``number`` on), yielding a chunk each time one fills up."""
        times = values["time"]
        done = 0
        while done < len(times):
            part = slice(done, done + chunk_readings - len(self.rows["time"]))
            for name, column in values.items():
                self.rows[name].frombytes(column[part].tobytes())
            done = min(part.stop, len(times))
            if len(self.rows["time"]) >= chunk_readings:
                yield self.take()
        self.last_time, self.last_time_line = float(times[-1]), number + len(times) - 1
        if SCAN_COLUMN in values:
            self.last_scan = float(values[SCAN_COLUMN][-1])

    def skip(self, err: LogFormatError) -> None:
        self.skipped["malformed_row"] += 1
        if self.kept < MAX_PROBLEMS_KEPT:
            self.problems.append(str(err))
            self.kept += 1

    def take(self) -> SonarLog:
        """The readings and skips since the last call."""
        rows = self.rows
        floats = {name: np.asarray(values, dtype=np.float64) for name, values in rows.items()}
        log = SonarLog(
            source=self.path,
            time_s=floats["time"],
            robot_x_m=floats["x"],
            robot_y_m=floats["y"],
            robot_theta_rad=floats["theta"],
            sensor=np.asarray(rows["sensor"], dtype=np.int64),
            range_m=floats["range"],
            mount_x_m=floats.get("sensor_x"),
            mount_y_m=floats.get("sensor_y"),
            mount_yaw_rad=floats.get("sensor_yaw"),
            scan=np.asarray(rows[SCAN_COLUMN], dtype=np.int64) if SCAN_COLUMN in rows else None,
            skipped=self.skipped,
            problems=tuple(self.problems),
        )
        self.rows = {name: array("d") for name in rows}
        self.skipped = Counter()
        self.problems = []
        return log

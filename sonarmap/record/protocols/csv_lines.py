"""The ``csv`` device protocol: one reading a line, in the CSV log contract's columns.

This is what a microcontroller driving a ring of ultrasonic modules prints: lines
``time,x,y,theta,sensor,range`` (and optionally ``sensor_x,sensor_y,sensor_yaw``
and ``scan``), ending in LF or CRLF.  A header line naming the columns is
optional and may come again (a device that restarted prints it again); without
one the columns are told by their number: 6 the required ones, 7 with ``scan``,
9 with the mounts, 10 with both, in the contract's order.  ``#`` lines are
comments.  Values follow the contract (:mod:`sonarmap.io.csv_log`): an empty
range is no echo, ``inf``, ``-inf`` and ``nan`` are REP 117's.

A line that does not parse is a problem (its number and what is wrong), a line
longer than :data:`MAX_LINE_BYTES` or not text is garbage up to the next line
end; the semantic checks (finite values, ring indices, time order) are the
recorder's (:mod:`sonarmap.record.validate`).  The device's ``time`` is
recorded, or with ``stamp_host`` the host time the line arrived.

Connecting to a device that is already printing usually lands in the middle
of a line, and a cut line can still parse (``5,1,2,0.1,3,1.5`` from
``0.5,1,2,0.1,3,1.5``), so after :meth:`CsvLineProtocol.start` the input up to
the first line end is skipped (counted as ``partial``) unless that first line
is a valid header or a comment: a device that restarts on connecting (an
Arduino resets when its port opens) begins with one.
"""

from __future__ import annotations

import math
from typing import ClassVar

from sonarmap.io.csv_log import MAX_INDEX, MOUNT_COLUMNS, REQUIRED_COLUMNS, SCAN_COLUMN
from sonarmap.record.protocols.base import Decoded, Problem, ProtocolOptions, Reading

MAX_LINE_BYTES = 1024
KNOWN = (*REQUIRED_COLUMNS, *MOUNT_COLUMNS, SCAN_COLUMN)
DEFAULT_COLUMNS: dict[int, tuple[str, ...]] = {
    6: REQUIRED_COLUMNS,
    7: (*REQUIRED_COLUMNS, SCAN_COLUMN),
    9: (*REQUIRED_COLUMNS, *MOUNT_COLUMNS),
    10: (*REQUIRED_COLUMNS, *MOUNT_COLUMNS, SCAN_COLUMN),
}


class CsvLineProtocol:
    """Lines in, readings out; see the module docstring."""

    default_baud: ClassVar[int] = 115200  # what Arduino sketches printing readings use
    default_stamp_host: ClassVar[bool] = False  # the device's own clock

    def __init__(self, options: ProtocolOptions) -> None:
        self.options = options
        self.buffer = bytearray()
        self.columns: tuple[str, ...] | None = None
        self.line = 0
        self._discarding = False
        self._first_line = False  # the first line after start() may be cut
        self._last_group: float | None = None

    @property
    def ready(self) -> bool:
        return True

    def start(self, now_s: float) -> bytes:
        self.buffer.clear()
        self._discarding = False
        self._first_line = True
        return b""

    def stop(self) -> bytes:
        return b""

    def poll(self, now_s: float) -> Decoded:
        return Decoded()

    def pending(self) -> Problem | None:
        if not self.buffer or self._discarding:
            return None
        return Problem("partial", f"line {self.line + 1}: {len(self.buffer)} bytes without a "
                                  f"line end: {bytes(self.buffer[:40])!r}")

    def feed(self, data: bytes, now_s: float) -> Decoded:
        out = Decoded()
        self.buffer += data
        while True:
            end = self.buffer.find(b"\n")
            if end < 0:
                if len(self.buffer) > MAX_LINE_BYTES:
                    self._overlong(out)
                    self.buffer.clear()
                return out
            raw = bytes(self.buffer[:end])
            del self.buffer[:end + 1]
            if self._discarding:  # the end of an overlong line already reported
                self._discarding = False
                continue
            if len(raw) > MAX_LINE_BYTES:
                self._overlong(out)
                self._discarding = False
                continue
            self.line += 1
            if self._first_line:
                self._first_line = False
                if not self._whole_first_line(raw):
                    out.problems.append(Problem("partial", f"line {self.line}: the first line "
                                                f"after connecting, probably cut, skipped: "
                                                f"{raw[:40]!r}"))
                    continue
            self._line(raw, now_s, out)

    def _whole_first_line(self, raw: bytes) -> bool:
        """Whether the first line after connecting is surely whole: a comment or a valid header."""
        text = raw.decode("ascii", errors="replace").strip()
        if not text or text.startswith("#"):
            return True
        names = [f.strip() for f in text.split(",")]
        return (all(c in names for c in REQUIRED_COLUMNS) and all(n in KNOWN for n in names)
                and len(set(names)) == len(names))

    def _overlong(self, out: Decoded) -> None:
        self._first_line = False  # reported as garbage already
        if not self._discarding:
            self.line += 1
            out.problems.append(Problem("garbage", f"line {self.line}: longer than "
                                                   f"{MAX_LINE_BYTES} bytes; skipped to its end"))
        self._discarding = True

    def _line(self, raw: bytes, now_s: float, out: Decoded) -> None:
        try:
            text = raw.decode("ascii").strip()
        except UnicodeDecodeError:
            shown = raw[:24].hex(" ") + (" ..." if len(raw) > 24 else "")
            out.problems.append(Problem("garbage", f"line {self.line}: not text: {shown}"))
            return
        if not text or text.startswith("#"):
            return
        fields = [f.strip() for f in text.split(",")]
        if fields[0] and fields[0][0].isalpha() and fields[0].lower() not in ("inf", "nan"):
            self._header(fields, text, out)
            return
        columns = self.columns or DEFAULT_COLUMNS.get(len(fields))
        if columns is None or len(fields) != len(columns):
            expected = (f"{len(columns)} ({','.join(columns)})" if columns is not None
                        else "6, 7, 9 or 10 (or a header line naming the columns)")
            out.problems.append(Problem("malformed", f"line {self.line}: {len(fields)} fields, "
                                                     f"expected {expected}: {text[:80]!r}"))
            return
        try:
            reading = self._reading(dict(zip(columns, fields, strict=True)), now_s)
        except ValueError as err:
            out.problems.append(Problem("malformed", f"line {self.line}: {err}"))
            return
        out.readings.append(reading)
        out.pose = (reading.x_m, reading.y_m, reading.theta_rad)
        group = float(reading.scan) if reading.scan is not None else reading.time_s
        if group != self._last_group:
            out.scans += 1
            self._last_group = group

    def _header(self, names: list[str], text: str, out: Decoded) -> None:
        missing = [c for c in REQUIRED_COLUMNS if c not in names]
        unknown = [n for n in names if n not in KNOWN]
        mounts = [c for c in MOUNT_COLUMNS if c in names]
        if missing or unknown or len(set(names)) != len(names) or len(mounts) not in (0, 3):
            out.problems.append(Problem("malformed", f"line {self.line}: not a valid header "
                                        f"(needs {','.join(REQUIRED_COLUMNS)}, optional "
                                        f"{','.join((*MOUNT_COLUMNS, SCAN_COLUMN))}): {text[:80]!r}"))
            return
        self.columns = tuple(names)

    def _reading(self, values: dict[str, str], now_s: float) -> Reading:
        mount = None
        if MOUNT_COLUMNS[0] in values:
            mount = (_number(values, "sensor_x"), _number(values, "sensor_y"),
                     _number(values, "sensor_yaw"))
        time_s = now_s if self.options.stamp_host else _number(values, "time")
        return Reading(time_s, _number(values, "x"), _number(values, "y"),
                       _number(values, "theta"), _integer(values, "sensor"),
                       _range(values["range"]), mount,
                       _integer(values, SCAN_COLUMN) if SCAN_COLUMN in values else None)


def _number(values: dict[str, str], name: str) -> float:
    try:
        return float(values[name])
    except ValueError:
        raise ValueError(f"column '{name}' = {values[name]!r}: not a number") from None


def _integer(values: dict[str, str], name: str) -> int:
    try:
        value = int(values[name])
    except ValueError:
        raise ValueError(f"column '{name}' = {values[name]!r}: not an integer") from None
    if abs(value) > MAX_INDEX:  # the log's float64 columns could not hold it
        raise ValueError(f"column '{name}' = {values[name][:40]!r}: too large: an index is at "
                         f"most {MAX_INDEX:,} (2**53 - 1)")
    return value


def _range(raw: str) -> float:
    if not raw:
        return math.inf
    try:
        return float(raw)
    except ValueError:
        raise ValueError(f"column 'range' = {raw!r}: not a number; expected metres, or empty, "
                         f"inf, -inf or nan (REP 117)") from None


__all__ = ["DEFAULT_COLUMNS", "MAX_LINE_BYTES", "CsvLineProtocol"]

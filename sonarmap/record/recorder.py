"""The recording loop: bytes from a device -> protocol -> checked readings -> files.

Every reading that passes :class:`~sonarmap.record.validate.ReadingGuard` is
written at once (a reading the guard holds, once it is decided) to the native MCAP recording (a streaming
:class:`~sonarmap.io.native_mcap.NativeMcapWriter`) and, when asked, to a CSV
log and the raw bytes to a file; all of them are flushed and synced at least
every ``flush_interval_s``, so a recorder killed at any moment leaves files
holding every reading received up to the last flush.  A clean stop (the
``should_stop`` callback, a limit reached, the device gone without
``reconnect``) finishes them completely, and reports what was left unfinished
(a partial line or packet, readings the guard still held).  The files are
created once the protocol's session is set up (:attr:`DeviceProtocol.ready`,
e.g. after the ARCOS handshake), so a device that never answers leaves none;
the raw bytes received before are kept for the raw file, which gets every byte
before the protocol sees it.

Bytes the protocol cannot use and readings that fail the checks are counted by
kind, told to ``report`` (the first :data:`PROBLEMS_SHOWN` of each kind, with
what was wrong) and skipped.  A device that disappears is reported; with
``reconnect`` the recorder retries every ``reconnect_wait_s`` and resumes into
the same files, and the gap is marked (a ``sonarmap.gap`` metadata record in the
recording, a ``# gap`` comment in the CSV log, the summary's gap count, and the
time gap between the readings either side).  The recording's start, port,
protocol and baud rate are its ``sonarmap.recording`` metadata record.

The host clock is ``wall clock at start + monotonic time since``: seconds since
the UNIX epoch that never go backwards.
"""

from __future__ import annotations

import contextlib
import datetime
import os
import time
from collections import Counter
from collections.abc import Callable
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO

from sonarmap.errors import OutputError
from sonarmap.io.atomic import write_error
from sonarmap.io.csv_stream import CsvStreamWriter
from sonarmap.io.native_mcap import NativeMcapWriter
from sonarmap.record.errors import DeviceError, DeviceLost, WriteTimeout
from sonarmap.record.protocols.base import Decoded, DeviceProtocol, Reading
from sonarmap.record.source import SerialSource
from sonarmap.record.validate import Checked, ReadingGuard

PROBLEMS_SHOWN = 20
MAX_EARLY_RAW_BYTES = 1 << 20  # raw bytes kept until the files exist (a handshake is far less)


@dataclass(frozen=True)
class RecordOptions:
    """Where to write and when to stop.  Times in seconds."""

    out: Path
    csv: Path | None = None
    raw: Path | None = None
    overwrite: bool = False
    flush_interval_s: float = 1.0
    duration_s: float | None = None
    max_readings: int | None = None
    reconnect: bool = False
    reconnect_wait_s: float = 0.5
    status_interval_s: float = 1.0
    comments: tuple[str, ...] = ()
    protocol: str = ""  # its name, for the recording's metadata


@dataclass
class RecordStats:
    """What a recording received so far."""

    started_s: float
    now_s: float = 0.0
    readings: int = 0
    scans: int = 0
    problems: Counter[str] = field(default_factory=Counter)
    last_pose: tuple[float, float, float] | None = None
    events: Counter[str] = field(default_factory=Counter)  # restarts and leaps of the device
    gaps: int = 0
    ended_by: str = ""
    device_lost: bool = False
    created: bool = False  # the output files exist

    @property
    def elapsed_s(self) -> float:
        return max(0.0, self.now_s - self.started_s)

    @property
    def bad(self) -> int:
        return self.problems.total()

    def status_line(self) -> str:
        """Elapsed time, readings, scans, rate, bad frames, last pose."""
        rate = self.readings / self.elapsed_s if self.elapsed_s > 0 else 0.0
        pose = ("-" if self.last_pose is None else
                "x {:.3f} y {:.3f} th {:.3f}".format(*self.last_pose))
        return (f"{self.elapsed_s:7.1f} s  {self.readings:,} readings  {self.scans:,} scans  "
                f"{rate:.1f}/s  {self.bad:,} bad  pose {pose}")

    def summary_line(self, out: Path) -> str:
        why = ", ".join(f"{kind} {n:,}" for kind, n in sorted(self.problems.items()))
        return (f"recorded {self.readings:,} readings in {self.scans:,} scans over "
                f"{self.elapsed_s:.1f} s into {out}; skipped {self.bad:,}"
                + (f" ({why})" if why else "") + (f"; {self.gaps} gap(s)" if self.gaps else "")
                + ("; device " + ", ".join(f"{kind} {n:,}" for kind, n in sorted(self.events.items()))
                   if self.events else "")
                + (f"; ended: {self.ended_by}" if self.ended_by else ""))


class _HostClock:
    def __init__(self) -> None:
        self.wall0 = time.time()
        self.mono0 = time.monotonic()

    def __call__(self) -> float:
        return self.wall0 + (time.monotonic() - self.mono0)


class Recorder:
    """Records from ``source`` speaking ``protocol``; see the module docstring.

    ``report`` gets sentences for the user (problems, notes, device events),
    ``status`` the statistics every ``options.status_interval_s``, and
    ``should_stop`` is asked every loop turn (a signal handler sets it).
    """

    def __init__(self, source: SerialSource, protocol: DeviceProtocol, guard: ReadingGuard,
                 options: RecordOptions, *, report: Callable[[str], None] = lambda _: None,
                 status: Callable[[RecordStats], None] = lambda _: None,
                 should_stop: Callable[[], bool] = lambda: False,
                 clock: Callable[[], float] | None = None) -> None:
        self.source = source
        self.protocol = protocol
        self.guard = guard
        self.options = options
        self.report = report
        self.status = status
        self.should_stop = should_stop
        self.clock = clock or _HostClock()
        self.stats = RecordStats(started_s=self.clock())
        self._shown: Counter[str] = Counter()
        self._mcap: NativeMcapWriter | None = None
        self._csv: CsvStreamWriter | None = None
        self._raw: IO[bytes] | None = None
        self._early_raw = bytearray()
        self._outputs: ExitStack | None = None

    def run(self) -> RecordStats:
        """Record until stopped; the files are complete when this returns or raises."""
        with ExitStack() as stack:
            self.source.open()  # first: a device that is not there leaves no empty recording
            stack.callback(self.source.close)
            self._outputs = stack.enter_context(ExitStack())
            stack.callback(self._say_goodbye)
            self._send(self.protocol.start(self.clock()))
            self._loop()
            self._finish_input()
        self.stats.now_s = self.clock()
        return self.stats

    def _create_outputs(self) -> None:
        """The files, once the session is set up; the raw bytes received so far go first."""
        options, outputs = self.options, self._outputs
        assert outputs is not None
        self._mcap = outputs.enter_context(NativeMcapWriter(options.out, overwrite=options.overwrite,
                                                            streaming=True))
        if options.csv is not None:
            self._csv = outputs.enter_context(CsvStreamWriter(
                options.csv, overwrite=options.overwrite, comments=options.comments))
        if options.raw is not None:
            self._raw = outputs.enter_context(_open_raw(options.raw, options.overwrite))
            self._raw.write(self._early_raw)
            self._early_raw.clear()
        outputs.callback(self._flush)
        self.stats.created = True
        started = self.stats.started_s
        self._mcap.add_metadata("sonarmap.recording", {
            "start_s": repr(started), "start_time": _iso(started), "port": self.source.url,
            "baud": str(self.source.baud), "protocol": options.protocol})

    def _loop(self) -> None:
        options, stats = self.options, self.stats
        last_flush = last_status = self.clock()
        while True:
            now = stats.now_s = self.clock()
            if self.should_stop():
                stats.ended_by = "stopped"
                return
            if options.duration_s is not None and now - stats.started_s >= options.duration_s:
                stats.ended_by = f"--duration {options.duration_s:g} s"
                return
            if options.max_readings is not None and stats.readings >= options.max_readings:
                stats.ended_by = f"--readings {options.max_readings}"
                return
            try:
                data = self.source.read()
                now = self.clock()
                self._keep_raw(data)
                decoded = self.protocol.feed(data, now) if data else Decoded()
                decoded.extend(self.protocol.poll(now))
                if self._mcap is None and self.protocol.ready:
                    self._create_outputs()
                self._take(decoded)
                self._send(decoded.reply)
            except DeviceLost as err:
                if not self._lost(err):
                    return
            if now - last_flush >= options.flush_interval_s:
                self._flush()
                last_flush = now
            if now - last_status >= options.status_interval_s:
                self.status(stats)
                last_status = now

    def _keep_raw(self, data: bytes) -> None:
        if not data or self.options.raw is None:
            return
        if self._raw is not None:
            try:
                self._raw.write(data)
            except OSError as err:
                raise write_error(self.options.raw or Path(), err) from err
        elif len(self._early_raw) + len(data) <= MAX_EARLY_RAW_BYTES:
            self._early_raw += data

    def _take(self, decoded: Decoded) -> None:
        stats = self.stats
        for skipped in decoded.problems:
            self._problem(skipped.kind, skipped.message)
        for told in decoded.notes:
            self.report(told)
        stats.scans += decoded.scans
        stats.last_pose = decoded.pose or stats.last_pose
        for reading in decoded.readings:
            self._checked(self.guard.check(reading))

    def _checked(self, checked: Checked) -> None:
        for note in checked.notes:
            self.report(note)
        self.stats.events.update(checked.events)
        for problem in checked.problems:
            self._problem(problem.kind, problem.message)
        for reading in checked.readings:
            self._write(reading)

    def _finish_input(self) -> None:
        """A clean end: what is left unfinished is reported and counted."""
        partial = self.protocol.pending()
        if partial is not None:
            self._problem(partial.kind, partial.message)
        self._checked(self.guard.finish())

    def _write(self, reading: Reading) -> None:
        limit = self.options.max_readings
        if limit is not None and self.stats.readings >= limit:
            return
        if self._mcap is None:  # a protocol that decodes before it says it is ready
            self._create_outputs()
        assert self._mcap is not None
        fields = reading.fields()
        self._mcap.write_reading(fields)
        if self._csv is not None:
            self._csv.write_reading(fields)
        self.stats.readings += 1

    def _problem(self, kind: str, message: str) -> None:
        self.stats.problems[kind] += 1
        self._shown[kind] += 1
        if self._shown[kind] <= PROBLEMS_SHOWN:
            self.report(f"skipped ({kind}): {message}")
        if self._shown[kind] == PROBLEMS_SHOWN:
            self.report(f"further '{kind}' problems are counted, not shown")

    def _send(self, data: bytes) -> None:
        if not data:
            return
        try:
            self.source.write(data)
        except WriteTimeout as err:  # the device is there but not taking bytes: not a loss
            self._problem("write_timeout", str(err))

    def _lost(self, err: DeviceLost) -> bool:
        """Report a lost device; True when recording goes on (it came back)."""
        stats = self.stats
        partial = self.protocol.pending()
        if partial is not None:
            self._problem(partial.kind, partial.message)
        stats.device_lost = True
        self.report(f"device lost: {err}")
        self._flush()
        if not self.options.reconnect:
            stats.ended_by = "device lost"
            return False
        lost_at = self.clock()
        self.report(f"waiting for {self.source.url} to come back (--reconnect; Ctrl-C stops)")
        while not self.should_stop():
            time.sleep(self.options.reconnect_wait_s)
            try:
                self.source.open()
                self._send(self.protocol.start(self.clock()))
            except DeviceError:
                self.source.close()
                continue
            back_at = self.clock()
            stats.gaps += 1
            self.report(f"device back after {back_at - lost_at:.1f} s; recording resumes")
            if self._mcap is not None:
                self._mcap.add_metadata("sonarmap.gap", {
                    "start_s": repr(lost_at), "end_s": repr(back_at), "start_time": _iso(lost_at),
                    "end_time": _iso(back_at), "reason": str(err)})
            if self._csv is not None:
                self._csv.comment(f"gap: device lost at {lost_at:.3f} s, back at {back_at:.3f} s "
                                  f"(host clock): {err}")
            return True
        stats.ended_by = "stopped while waiting for the device"
        return False

    def _say_goodbye(self) -> None:
        if self.source.is_open:
            with contextlib.suppress(DeviceError):  # gone first: nothing left to close
                self._send(self.protocol.stop())

    def _flush(self) -> None:
        if self._mcap is not None:
            self._mcap.flush()
        if self._csv is not None:
            self._csv.flush()
        if self._raw is not None:
            try:
                self._raw.flush()
                os.fsync(self._raw.fileno())
            except OSError as err:
                raise write_error(self.options.raw or Path(), err) from err


def _iso(time_s: float) -> str:
    """Seconds since the UNIX epoch as ISO 8601 UTC, to the millisecond."""
    return datetime.datetime.fromtimestamp(time_s, datetime.UTC).isoformat(timespec="milliseconds")


def _open_raw(path: Path, overwrite: bool) -> IO[bytes]:
    try:
        return path.open("wb" if overwrite else "xb")
    except FileExistsError as err:
        raise OutputError(f"{path}: exists; pass --overwrite to replace it") from err
    except OSError as err:
        raise OutputError(f"{path}: cannot write there: {err.strerror}") from err


__all__ = ["PROBLEMS_SHOWN", "RecordOptions", "RecordStats", "Recorder"]

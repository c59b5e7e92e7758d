"""``sonarmap record``: a serial device (or any pyserial URL) in, a streaming MCAP recording out."""

from __future__ import annotations

import contextlib
import datetime
import os
import signal
import sys
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from types import FrameType

import click

from sonarmap.cli.errors import BadInput, reports_errors
from sonarmap.cli.options import config_options
from sonarmap.config import load_config
from sonarmap.errors import OutputError
from sonarmap.record import (
    PROTOCOLS,
    ProtocolOptions,
    ReadingGuard,
    Recorder,
    RecordOptions,
    RecordStats,
    SerialSource,
    list_serial_ports,
    make_protocol,
)
from sonarmap.record.protocols import protocol_class
from sonarmap.record.protocols.arcos import NAME as ARCOS
from sonarmap.record.protocols.arcos import ArcosSettings, Mounts
from sonarmap.record.protocols.arcos_wire import ROBOTS


class _ProtocolChoice(click.Choice[str]):
    """The names in PROTOCOLS when the command runs, so a protocol registered later is one too."""

    def __init__(self) -> None:
        super().__init__(())

    @property
    def choices(self) -> tuple[str, ...]:
        return tuple(PROTOCOLS)

    @choices.setter
    def choices(self, _: object) -> None:
        pass


@click.command("record")
@click.option("--port", "-p", metavar="PORT",
              help="Device path or pyserial URL (/dev/ttyUSB0, COM3, socket://host:port, loop://, "
                   "rfc2217://host:port).  Without it, list the serial ports found.")
@click.option("--baud", type=click.IntRange(min=1), metavar="N",
              help="Baud rate (default: 115200 for csv, 9600 for arcos).")
@click.option("--protocol", type=_ProtocolChoice(), default="csv", show_default=True,
              help="What the device speaks.")
@click.option("--out", "-o", "out_text", metavar="REC.mcap", type=click.Path(readable=False),
              help="The recording (native MCAP); its directory must exist.")
@click.option("--csv", "csv_text", metavar="REC.csv", type=click.Path(readable=False),
              help="Also append every reading to this CSV log (flushed like the recording).")
@click.option("--raw", "raw_text", metavar="FILE", type=click.Path(readable=False),
              help="Also keep every byte received, for diagnosis.")
@click.option("--duration", type=click.FloatRange(min=0, min_open=True), metavar="S",
              help="Stop after S seconds.")
@click.option("--readings", "max_readings", type=click.IntRange(min=1), metavar="N",
              help="Stop after N readings.")
@click.option("--stamp", type=click.Choice(["device", "host"]),
              help="Time of each reading: the device's clock (default for csv; ARCOS: SIP number "
                   "x --sip-cycle-ms) or the host's receive time (default for arcos).")
@click.option("--robot", type=click.Choice(list(ROBOTS)),
              help="arcos: the robot model whose units and sonar poses apply (default: the one "
                   "the robot reports).")
@click.option("--mounts", type=click.Choice([m.value for m in Mounts]),
              help="arcos: record the model's sonar poses as mounts (robot, the default), or map "
                   "sonar k to transducer k of the configured ring (ring).")
@click.option("--sip-cycle-ms", type=click.IntRange(min=1),
              help="arcos: the robot's SIP cycle, for --stamp device (default: 100).")
@click.option("--flush-interval", type=click.FloatRange(min=0.01), default=1.0, show_default=True,
              metavar="S", help="Make the files durable at least every S seconds.")
@click.option("--reconnect", is_flag=True,
              help="When the device disappears, wait for it and resume into the same files.")
@config_options
@click.option("--overwrite", is_flag=True, help="Replace existing output files.")
@click.option("--quiet", "-q", is_flag=True, help="No live status and no skipped-data messages.")
@reports_errors
def record_command(port: str | None, baud: int | None, protocol: str, out_text: str | None,
                   csv_text: str | None, raw_text: str | None, duration: float | None,
                   max_readings: int | None, stamp: str | None, robot: str | None,
                   mounts: str | None, sip_cycle_ms: int | None, flush_interval: float,
                   reconnect: bool,
                   config_path: Path | None, thresholds_path: Path | None,
                   overrides: Sequence[str], overwrite: bool, quiet: bool) -> None:
    """Record sonar readings from a serial device into a log `sonarmap fuse` reads.

    \b
    Protocols:
      csv    one reading a line in the CSV log contract's columns
             (time,x,y,theta,sensor,range[,sensor_x,sensor_y,sensor_yaw][,scan];
             header line optional, # comments ignored): an Arduino or other
             microcontroller driving a ring of ultrasonic modules
      arcos  a Pioneer 2/3 robot (ARCOS/P2OS): SYNC handshake, OPEN, sonars on,
             PULSE keep-alive; odometry and sonar ranges of each standard SIP in
             metres and radians, each sonar with the model's own pose
             (--mounts robot) or as transducer k of the configured ring

    \b
    Every reading is written as it arrives; the files are made durable every
    --flush-interval seconds, so after a crash `sonarmap fuse REC.mcap` reads
    everything up to the last flush.  Garbage bytes, partial lines or packets,
    bad checksums, out-of-range values and clock jumps are counted, reported on
    stderr with what was wrong, and skipped.  Ctrl-C or SIGTERM ends the
    recording cleanly (a second Ctrl-C exits at once, the files holding what
    was flushed).  Live status on stderr: elapsed time, readings, scans,
    rate, bad frames, last pose.  No hardware?  `sonarmap fake-device WORLD`
    plays a simulated robot on a pseudo-terminal or TCP port.

    \b
    Exit status: 0 done (also after Ctrl-C); 1 the device cannot be opened or
    was lost (the recording is kept), or an output exists (without --overwrite);
    2 bad usage or config.
    """
    if port is None:
        _list_ports()
        return
    if out_text is None:
        raise click.UsageError("--out REC.mcap is required with --port")
    if duration is not None and max_readings is not None:
        raise click.UsageError("give --duration or --readings, not both")
    arcos_given = [name for name, value in (("--robot", robot), ("--mounts", mounts),
                                            ("--sip-cycle-ms", sip_cycle_ms)) if value is not None]
    if arcos_given and protocol != ARCOS:
        raise click.UsageError(f"{', '.join(arcos_given)}: for --protocol arcos only")
    outputs = _outputs(out_text, csv_text, raw_text, overwrite)
    config = load_config(config_path, overrides, thresholds_path)
    chosen = protocol_class(protocol)
    stamp = stamp or ("host" if chosen.default_stamp_host else "device")
    settings: dict[str, object] = {}
    if protocol == ARCOS:
        settings[ARCOS] = ArcosSettings(robot=robot, mounts=Mounts(mounts or Mounts.ROBOT.value),
                                        sip_cycle_s=(sip_cycle_ms or 100) / 1000.0)
    options = ProtocolOptions(sensors=config.sensors, stamp_host=stamp == "host",
                              settings=settings)
    started = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    comments = (f"recorded by `sonarmap record --port {port} --protocol {protocol}` from {started}",
                "time: " + ("the host's receive time, s since the UNIX epoch" if stamp == "host"
                            else "the device's clock, s"))
    record_options = RecordOptions(outputs[0], outputs[1], outputs[2], overwrite, flush_interval,
                                   duration, max_readings, reconnect, comments=comments,
                                   protocol=protocol)
    status = _Status(enabled=not quiet)
    source = SerialSource(port, baud or chosen.default_baud)
    with _stop_on_signals() as stopped:
        recorder = Recorder(source, make_protocol(protocol, options), ReadingGuard(config.sensors),
                            record_options, report=status.report, status=status.update,
                            should_stop=lambda: bool(stopped))
        status.report(f"recording {port} ({protocol}) into {outputs[0]}; Ctrl-C stops")
        try:
            stats = recorder.run()
        finally:
            status.done()
    click.echo(stats.summary_line(outputs[0]), err=True)
    if stats.device_lost and stats.ended_by == "device lost":
        held = (f"{outputs[0]} holds the {stats.readings:,} readings received before"
                if stats.created else "no recording was made")
        raise BadInput(f"{port}: the device was lost; {held} (use --reconnect to wait for it)")
    if stats.created:
        click.echo(f"recording: {outputs[0]}")
    else:
        click.echo("no recording: the device's session never started", err=True)


def _list_ports() -> None:
    ports = list_serial_ports()
    if not ports:
        click.echo("no serial ports found.")
    else:
        click.echo("serial ports found:")
        for info in ports:
            click.echo(f"  {info.device}  {info.description}  {info.hardware}".rstrip())
    click.echo("choose one with --port PORT (a device path, or a pyserial URL such as "
               "socket://host:port); `sonarmap fake-device WORLD` makes one without hardware.")


def _outputs(out_text: str, csv_text: str | None, raw_text: str | None,
             overwrite: bool) -> tuple[Path, Path | None, Path | None]:
    """The output paths, checked before the device is opened: suffixes, existence, distinct."""
    out = Path(out_text)
    if out.suffix.lower() != ".mcap":
        raise click.BadParameter(f"{out_text!r}: the recording is native MCAP (.mcap)",
                                 param_hint="'--out'")
    csv = Path(csv_text) if csv_text is not None else None
    if csv is not None and csv.suffix.lower() != ".csv":
        raise click.BadParameter(f"{csv_text!r}: a CSV log (.csv)", param_hint="'--csv'")
    raw = Path(raw_text) if raw_text is not None else None
    paths = [p for p in (out, csv, raw) if p is not None]
    if len({p.resolve() for p in paths}) != len(paths):
        raise click.UsageError("--out, --csv and --raw must be different files")
    for path in paths:
        if path.is_dir():
            raise OutputError(f"{path}: is a directory, not a file sonarmap can write")
        if path.exists() and not overwrite:
            raise OutputError(f"{path}: exists; pass --overwrite to replace it")
        if not path.parent.is_dir():
            raise OutputError(f"{path}: directory {path.parent} does not exist")
    return out, csv, raw


def _exit_now() -> None:
    click.echo("\ninterrupted again: exiting without finishing the files (they hold everything "
               "up to the last flush; `sonarmap fuse` reads them)", err=True)
    os._exit(130)


@contextlib.contextmanager
def _stop_on_signals(force_exit: Callable[[], None] = _exit_now) -> Iterator[list[int]]:
    """SIGINT and SIGTERM end the recording cleanly: the list gets the signal's number.

    A second one while the files are being finished (a device or disk that
    blocks) calls ``force_exit``.
    """
    stopped: list[int] = []

    def handler(number: int, frame: FrameType | None) -> None:
        if stopped:
            force_exit()
        stopped.append(number)

    previous = {sig: signal.signal(sig, handler) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stopped
    finally:
        for sig, old in previous.items():
            signal.signal(sig, old)


class _Status:
    """The live status on stderr: one rewritten line on a terminal, a line every 10 s otherwise."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self.tty = sys.stderr.isatty()
        self.shown = False
        self.last = -1e9

    def report(self, message: str) -> None:
        if self.enabled:
            self._clear()
            click.echo(message, err=True)

    def update(self, stats: RecordStats) -> None:
        if not self.enabled:
            return
        if self.tty:
            click.echo("\r\x1b[K" + stats.status_line(), err=True, nl=False)
            self.shown = True
        elif stats.now_s - self.last >= 10.0:
            click.echo(stats.status_line(), err=True)
            self.last = stats.now_s

    def done(self) -> None:
        self._clear()

    def _clear(self) -> None:
        if self.shown:
            click.echo("\r\x1b[K", err=True, nl=False)
            self.shown = False

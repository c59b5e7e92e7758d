"""The recorder loop with a scripted source: what reaches the files, what is reported and counted."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import ClassVar

import pytest
import serial
from click.testing import CliRunner
from mcap.reader import make_reader

from sonarmap.cli import main
from sonarmap.cli.record_cmd import _stop_on_signals
from sonarmap.config import SensorConfig
from sonarmap.devices.fake_arcos import ArcosRobot, ArcosSession
from sonarmap.errors import InputError
from sonarmap.io import LogOptions, read_log
from sonarmap.record import (
    PROTOCOLS,
    ProtocolOptions,
    ReadingGuard,
    Recorder,
    RecordOptions,
    SerialSource,
    make_protocol,
)
from sonarmap.record.errors import DeviceLost
from sonarmap.record.protocols import Decoded, Problem, Reading
from sonarmap.record.protocols import arcos_wire as wire
from sonarmap.record.protocols.arcos import ArcosProtocol
from sonarmap.record.source import SerialSource as Source


def metadata(path: Path) -> list[tuple[str, dict[str, str]]]:
    with path.open("rb") as stream:
        return [(m.name, dict(m.metadata)) for m in make_reader(stream).iter_metadata()]


class ScriptedSource(SerialSource):
    """Hands out ``chunks`` one a read; ``None`` in the script is an unplugged device."""

    def __init__(self, chunks: list[bytes | None], write: Callable[[bytes], None] = lambda _: None
                 ) -> None:
        super().__init__("script://")
        self.chunks = list(chunks)
        self.sent: list[bytes] = []
        self._write = write
        self._open = False

    def open(self) -> None:
        self._open = True

    @property
    def is_open(self) -> bool:
        return self._open

    def read(self) -> bytes:
        if not self.chunks:
            return b""
        chunk = self.chunks.pop(0)
        if chunk is None:
            self._open = False
            raise DeviceLost("script://: unplugged")
        return chunk

    def write(self, data: bytes) -> None:
        self.sent.append(data)
        self._write(data)

    def close(self) -> None:
        self._open = False


class Ticker:
    def __init__(self, step_s: float = 0.01) -> None:
        self.now, self.step = 1000.0, step_s

    def __call__(self) -> float:
        self.now += self.step
        return self.now


def run(tmp_path: Path, source: SerialSource, protocol: str = "csv", *, turns: int = 200,
        raw: bool = False, reconnect: bool = False,
        options: ProtocolOptions | None = None) -> tuple[Recorder, list[str]]:
    messages: list[str] = []
    left = [turns]

    def stop() -> bool:
        left[0] -= 1
        return left[0] < 0

    recorder = Recorder(source, make_protocol(protocol, options or ProtocolOptions()),
                        ReadingGuard(SensorConfig()),
                        RecordOptions(tmp_path / "r.mcap", csv=tmp_path / "r.csv",
                                      raw=tmp_path / "r.bin" if raw else None,
                                      reconnect=reconnect, reconnect_wait_s=0.0,
                                      protocol=protocol),
                        report=messages.append, should_stop=stop, clock=Ticker())
    recorder.run()
    return recorder, messages


HEADER = b"time,x,y,theta,sensor,range,scan\n"


def lines(start_s: float, scan0: int, rounds: int) -> bytes:
    return b"".join(f"{start_s + k * 0.1:.1f},1,2,0,{s},1.5,{scan0 + k}\n".encode()
                    for k in range(rounds) for s in range(4))


def test_a_csv_device_that_restarts_its_scan_count_loses_no_reading(tmp_path: Path) -> None:
    restart = HEADER + lines(0.0, 0, 5)  # the device restarted: clock and scan count from 0
    source = ScriptedSource([HEADER + lines(10.0, 40, 10), restart])
    recorder, messages = run(tmp_path, source)
    assert recorder.stats.readings == 60 and recorder.stats.bad == 0
    assert recorder.stats.events == {"scan_restart": 1, "clock_restart": 1}
    log = read_log(tmp_path / "r.csv", LogOptions(sensor_count=16))
    assert log.scan is not None and list(log.scan) == sorted(log.scan)
    assert list(log.scan[-4:]) == [54] * 4  # 40..49, then 50..54
    assert any("scan count went back" in m for m in messages)


def test_raw_bytes_are_written_before_they_are_decoded_even_when_decoding_fails(
        tmp_path: Path) -> None:
    chunks = [HEADER, b"0.1,1,2,0,1,1.5,0\n", b"\xff\xfe garbage\n", b"0.2,1,2,0,1,1.5,1\n"]
    source = ScriptedSource(list(chunks))
    recorder, _ = run(tmp_path, source, raw=True)
    assert (tmp_path / "r.bin").read_bytes() == b"".join(chunks)
    assert recorder.stats.problems == {"garbage": 1}


def test_a_partial_last_line_at_a_clean_stop_is_reported_and_counted(tmp_path: Path) -> None:
    source = ScriptedSource([HEADER, b"0.1,1,2,0,1,1.5,0\n0.2,1,2"])
    recorder, messages = run(tmp_path, source)
    assert recorder.stats.problems == {"partial": 1} and recorder.stats.readings == 1
    assert any("partial" in m and "without a line end" in m for m in messages)


def test_the_first_line_after_connecting_is_skipped_unless_it_is_a_header(tmp_path: Path) -> None:
    cut = b"5,1,2,0.1,3,1.5,7\n"  # the end of "0.5,1,2,0.1,3,1.5,7": parses, with the wrong time
    recorder, messages = run(tmp_path, ScriptedSource([cut, b"0.6,1,2,0,3,1.5,8\n"]))
    assert recorder.stats.readings == 1 and recorder.stats.problems == {"partial": 1}
    assert any("first line after connecting" in m for m in messages)


def test_the_start_port_protocol_and_each_gap_are_metadata(tmp_path: Path) -> None:
    source = ScriptedSource([HEADER + lines(0.0, 0, 3), None, HEADER + lines(0.3, 3, 3)])
    recorder, _ = run(tmp_path, source, reconnect=True)
    assert recorder.stats.gaps == 1 and recorder.stats.readings == 24
    found = dict(metadata(tmp_path / "r.mcap"))
    assert found["sonarmap.recording"]["port"] == "script://"
    assert found["sonarmap.recording"]["protocol"] == "csv"
    assert "start_time" in found["sonarmap.recording"]
    gap = found["sonarmap.gap"]
    assert float(gap["start_s"]) < float(gap["end_s"]) and "unplugged" in gap["reason"]


def test_a_failed_handshake_leaves_no_file(tmp_path: Path) -> None:
    source = ScriptedSource([])
    recorder = Recorder(source, make_protocol("arcos", ProtocolOptions()),
                        ReadingGuard(SensorConfig()),
                        RecordOptions(tmp_path / "r.mcap", csv=tmp_path / "r.csv",
                                      raw=tmp_path / "r.bin"),
                        clock=Ticker(step_s=0.5))
    with pytest.raises(InputError, match="no ARCOS robot answered"):
        recorder.run()
    assert list(tmp_path.iterdir()) == []


def test_a_write_timeout_is_reported_not_a_lost_device(tmp_path: Path) -> None:
    class Stuck(ScriptedSource):
        def write(self, data: bytes) -> None:
            self.port = _PortThatTimesOut()
            Source.write(self, data)  # the real SerialSource.write

    recorder, messages = run(tmp_path, Stuck([]), "arcos", turns=5)
    assert recorder.stats.problems["write_timeout"] >= 1 and not recorder.stats.device_lost
    assert any("did not take" in m for m in messages)


class _PortThatTimesOut:
    is_open = True

    def write(self, data: bytes) -> int:
        raise serial.SerialTimeoutException("Write timeout")

    def flush(self) -> None:
        pass

    def close(self) -> None:
        pass


def test_a_second_signal_forces_the_exit() -> None:
    import os
    import signal
    forced: list[bool] = []
    with _stop_on_signals(force_exit=lambda: forced.append(True)) as stopped:
        os.kill(os.getpid(), signal.SIGTERM)
        assert stopped and not forced
        os.kill(os.getpid(), signal.SIGTERM)
        assert forced == [True]


class TinyProtocol:
    """A third protocol: ``sensor range_m`` lines; it sends them itself, and loop:// echoes them."""

    default_baud: ClassVar[int] = 4800
    default_stamp_host: ClassVar[bool] = True
    bauds: ClassVar[list[int]] = []

    def __init__(self, options: ProtocolOptions) -> None:
        self.options = options

    @property
    def ready(self) -> bool:
        return True

    def start(self, now_s: float) -> bytes:
        return b"0 1.5\n1 2.5\n"

    def feed(self, data: bytes, now_s: float) -> Decoded:
        out = Decoded()
        for line in data.decode().splitlines():
            sensor, range_m = line.split()
            out.readings.append(Reading(now_s, 0.0, 0.0, 0.0, int(sensor), float(range_m)))
        return out

    def poll(self, now_s: float) -> Decoded:
        return Decoded()

    def stop(self) -> bytes:
        return b""

    def pending(self) -> Problem | None:
        return None


def test_a_third_protocol_is_one_class_and_one_registry_entry(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(PROTOCOLS, "tiny", TinyProtocol)
    bauds: list[int] = []
    real_open = Source.open

    def open_and_note(self: Source) -> None:
        bauds.append(self.baud)
        real_open(self)

    monkeypatch.setattr(Source, "open", open_and_note)
    out = tmp_path / "r.mcap"
    result = CliRunner().invoke(main, ["record", "--port", "loop://", "--protocol", "tiny",
                                       "--out", str(out), "--readings", "2", "--quiet"])
    assert result.exit_code == 0, result.output
    assert bauds == [4800]
    log = read_log(out, LogOptions(sensor_count=16))
    assert list(log.range_m) == [1.5, 2.5] and log.time_s[0] > 1e9  # host time, the default
    assert dict(metadata(out))["sonarmap.recording"]["protocol"] == "tiny"
    assert "tiny" in CliRunner().invoke(main, ["record", "--help"]).output


def test_arcos_options_are_refused_for_other_protocols(tmp_path: Path) -> None:
    result = CliRunner().invoke(main, ["record", "--port", "loop://", "--out",
                                       str(tmp_path / "r.mcap"), "--mounts", "ring"])
    assert result.exit_code == 2 and "arcos only" in result.output


def test_arcos_handshake_survives_a_robot_that_answers_later_than_the_retry() -> None:
    """The client re-sends a SYNC the robot answered late; robot and client must still meet."""
    client = ArcosProtocol(ProtocolOptions())
    robot = ArcosRobot(wire.ROBOTS["p3dx"], "late", SensorConfig(), 0.1)
    session = ArcosSession()
    delay_s, step_s = 0.7, 0.05
    to_robot: list[tuple[float, bytes]] = []
    to_client: list[tuple[float, bytes]] = []
    reader = wire.PacketReader()
    now = 0.0
    to_robot.append((now + delay_s, client.start(now)))
    while not client.ready:
        now += step_s
        assert now < 9.0, "the handshake did not finish"
        for when, data in [m for m in to_robot if m[0] <= now]:
            to_robot.remove((when, data))
            for frame in reader.feed(data):
                if frame.payload is not None:
                    reply = robot.command(frame.payload, session)
                    if reply:
                        to_client.append((now + delay_s, reply))
        decoded = client.poll(now)
        for when, data in [m for m in to_client if m[0] <= now]:
            to_client.remove((when, data))
            decoded.extend(client.feed(data, now))
        if decoded.reply:
            to_robot.append((now + delay_s, decoded.reply))


def _sip(x: int, y: int, sonars: tuple[tuple[int, int], ...] = ()) -> bytes:
    return wire.packet(wire.StandardSip(wire.SIP_MOVING, x, y, 0, sonars).encode())


def _synced(protocol: ArcosProtocol, now: float = 0.0) -> None:
    protocol.start(now)
    protocol.feed(wire.packet(b"\x00"), now)
    protocol.feed(wire.packet(b"\x01"), now)
    protocol.feed(wire.packet(wire.sync2_reply("r", wire.ROBOTS["p3dx"])), now)


def test_arcos_negative_poses_and_a_reconnect_keep_the_pose() -> None:
    conv = wire.ROBOTS["p3dx"].dist_conv
    protocol = ArcosProtocol(ProtocolOptions(stamp_host=True))
    _synced(protocol)
    minus_10cm = round(-100 / conv) % wire.POSITION_MODULUS  # 32561: a robot at x = -0.1 m
    first = protocol.feed(_sip(minus_10cm, 0, ((3, 500),)), 1.0).readings[0]
    assert (first.x_m, first.y_m) == (0.0, 0.0)  # the origin, not +15.79 m
    back = protocol.feed(_sip(minus_10cm - 20, 5, ((3, 500),)), 1.1).readings[0]
    assert back.x_m == -20 * conv / 1000 and back.y_m == 5 * conv / 1000
    _synced(protocol, 2.0)  # a reconnect; the robot kept its counters and moved a little
    after = protocol.feed(_sip(minus_10cm - 30, 5, ((3, 500),)), 3.0).readings[0]
    assert after.x_m == -30 * conv / 1000
    _synced(protocol, 4.0)  # the robot was reset meanwhile: its counters start from 0
    reset = protocol.feed(_sip(0, 0, ((3, 500),)), 5.0)
    assert reset.readings[0].x_m == -30 * conv / 1000 and reset.notes  # the pose stays


def test_arcos_device_time_goes_on_over_a_reconnect_and_shows_the_gap() -> None:
    from sonarmap.record.protocols.arcos import ArcosSettings
    protocol = ArcosProtocol(ProtocolOptions(settings={"arcos": ArcosSettings(sip_cycle_s=0.1)}))
    _synced(protocol)
    times = [protocol.feed(_sip(0, 0, ((1, 500),)), 1.0 + k * 0.1).readings[0].time_s
             for k in range(3)]
    _synced(protocol, 1.5)
    times += [protocol.feed(_sip(0, 0, ((1, 500),)), 3.2 + k * 0.1).readings[0].time_s
              for k in range(2)]
    assert times[:3] == [0.0, 0.1, 0.2]
    assert times[3] == pytest.approx(2.2) and times[4] == pytest.approx(2.3)  # 3 s later on host


def test_a_hand_built_sip_from_the_p2os_offsets_decodes_to_known_values() -> None:
    """Laid out from p2os ``SIP::ParseStandard`` (sip.cpp), not from arcos_wire.

    type 0x33; x u16 @1; y u16 @3; heading i16 @5; left, right velocity i16 @7, @9;
    battery u8 @11; left stall/rear bumpers u8 @12; right stall/front bumpers u8 @13;
    control i16 @14; ptu u16 @16 (motors enabled, sonar flag); compass u8 @18;
    sonar count u8 @19; then (number u8, range u16) each; timer u16, analog, digin, digout.
    """
    payload = bytes.fromhex(
        "33" "3412" "f07f" "00fc" "6400" "9cff" "79" "00" "00" "0000" "0101" "00" "02"
        "03" "f401" "0c" "8813" "0000" "00" "00" "00")
    sip = wire.StandardSip.decode(payload)
    assert (sip.sip_type, sip.x_units, sip.y_units, sip.heading_units) == (0x33, 0x1234, 0x7FF0,
                                                                           -1024)
    assert sip.sonars == ((3, 500), (12, 5000))
    protocol = ArcosProtocol(ProtocolOptions(sensors=SensorConfig(max_range_m=8.0)))
    _synced(protocol)
    a, b = protocol.feed(wire.packet(payload), 1.0).readings
    assert (a.sensor, a.range_m, b.sensor) == (3, 0.5, 12)
    assert b.range_m == math.inf  # 5000 mm: a Pioneer's no echo, though max_range_m is 8
    assert a.theta_rad == pytest.approx(-1024 * 0.001534)

"""The record protocols and checks as pure functions: bytes in, readings and problems out."""

from __future__ import annotations

import math

import pytest

from sonarmap.config import SensorConfig
from sonarmap.errors import InputError
from sonarmap.record.protocols import ProtocolOptions, Reading, make_protocol
from sonarmap.record.protocols import arcos_wire as wire
from sonarmap.record.protocols.arcos import (
    HANDSHAKE_TIMEOUT_S,
    ArcosProtocol,
    ArcosSettings,
    Mounts,
)
from sonarmap.record.protocols.csv_lines import MAX_LINE_BYTES, CsvLineProtocol
from sonarmap.record.validate import CLOCK_CONFIRM, ReadingGuard


def test_packets_match_the_published_examples() -> None:
    assert wire.command(wire.SYNC0) == bytes.fromhex("fafb03000000")
    assert wire.command(wire.SYNC1) == bytes.fromhex("fafb03010001")
    assert wire.command(wire.SYNC2) == bytes.fromhex("fafb03020002")
    assert wire.command(wire.ENABLE, 1) == bytes.fromhex("fafb06043b0100053b")


def test_an_odd_last_byte_is_xored_into_the_checksum() -> None:
    assert wire.checksum(bytes([0x12, 0x34, 0x56])) == 0x1234 ^ 0x56
    assert wire.checksum(bytes([0xFF, 0xFF, 0x00, 0x02])) == 0x0001  # truncated to 16 bits


def test_standard_sip_round_trip_and_wrapping_positions() -> None:
    sip = wire.StandardSip(wire.SIP_MOVING, 32767, 5, -1024, ((0, 1234), (15, 5000)))
    assert wire.StandardSip.decode(sip.encode()) == sip
    assert wire.position_step(32760, 3) == 11
    assert wire.position_step(3, 32760) == -11
    with pytest.raises(ValueError, match="sonar readings"):
        wire.StandardSip.decode(sip.encode()[:-8])


def test_the_packet_reader_resynchronises_after_garbage_and_bad_checksums() -> None:
    good = wire.packet(b"\x32hello")
    bad = bytearray(good)
    bad[5] ^= 0xFF
    stream = b"\x00junk" + good + bytes(bad) + b"\xfa\xfb\x01" + good
    reader = wire.PacketReader()
    frames = [f for byte in stream for f in reader.feed(bytes([byte]))]  # one byte at a time
    assert [f.payload for f in frames if f.payload] == [b"\x32hello", b"\x32hello"]
    kinds = [f.problem[0] for f in frames if f.problem]
    assert "garbage" in kinds and "bad_checksum" in kinds and "bad_frame" in kinds
    assert reader.pending() == 0


def _sync(protocol: ArcosProtocol, subclass: str = "p3dx") -> bytes:
    """Drive the handshake as a robot would; the bytes the client sends after SYNC2."""
    assert protocol.start(0.0) == wire.command(wire.SYNC0)
    assert protocol.feed(wire.packet(b"\x00"), 0.1).reply == wire.command(wire.SYNC1)
    assert protocol.feed(wire.packet(b"\x01"), 0.2).reply == wire.command(wire.SYNC2)
    params = wire.ROBOTS[subclass]
    done = protocol.feed(wire.packet(wire.sync2_reply("robbie", params)), 0.3)
    assert done.notes and "robbie" in done.notes[0]
    return done.reply


def test_arcos_handshake_opens_turns_sonars_on_and_keeps_alive() -> None:
    protocol = ArcosProtocol(ProtocolOptions())
    reply = _sync(protocol)
    assert reply == wire.command(wire.OPEN) + wire.command(wire.SONAR, 1) + wire.command(wire.PULSE)
    assert protocol.poll(0.5).reply == b""
    assert protocol.poll(1.4).reply == wire.command(wire.PULSE)
    assert protocol.stop() == wire.command(wire.CLOSE)


def test_arcos_retries_and_gives_up_with_a_useful_message() -> None:
    protocol = ArcosProtocol(ProtocolOptions())
    protocol.start(0.0)
    assert protocol.poll(0.6).reply == wire.command(wire.SYNC0)
    with pytest.raises(InputError, match="baud rate"):
        protocol.poll(HANDSHAKE_TIMEOUT_S + 1)


def test_arcos_closes_a_session_left_open() -> None:
    protocol = ArcosProtocol(ProtocolOptions())
    protocol.start(0.0)
    sip = wire.packet(wire.StandardSip(wire.SIP_STOPPED, 0, 0, 0, ()).encode())
    out = protocol.feed(sip, 0.1)
    assert out.reply.startswith(wire.command(wire.CLOSE)) and out.notes


def test_arcos_sips_become_readings_in_metres_and_radians_with_the_robots_poses() -> None:
    protocol = ArcosProtocol(ProtocolOptions(sensors=SensorConfig(max_range_m=5.0)))
    _sync(protocol, "p3dx")
    conv = wire.ROBOTS["p3dx"]
    first = protocol.feed(wire.packet(wire.StandardSip(
        wire.SIP_MOVING, 32760, 100, 1024, ((3, 2000), (8, 6000))).encode()), 1.0)
    second = protocol.feed(wire.packet(wire.StandardSip(
        wire.SIP_MOVING, 4, 100, -2048, ((15, 10),)).encode()), 1.1)
    a, b = first.readings
    assert a.x_m == 0.0 and a.y_m == 0.0  # the first SIP is the origin (p2os)
    assert a.theta_rad == pytest.approx(1024 * conv.angle_conv)
    assert (a.sensor, a.range_m, a.mount) == (3, 2.0, (0.21, 0.025, math.radians(10)))
    assert b.range_m == math.inf  # beyond max range: no echo
    [c] = second.readings
    assert c.x_m == 12 * conv.dist_conv / 1000  # wrapped, not jumped back
    assert c.mount == (-0.115, 0.13, math.radians(90))
    assert (a.time_s, c.time_s) == (0.0, 0.1)  # --stamp device: SIP number x cycle


def test_arcos_ring_mapping_and_unknown_sonars() -> None:
    protocol = ArcosProtocol(ProtocolOptions(stamp_host=True,
                                             settings={"arcos": ArcosSettings(mounts=Mounts.RING)}))
    _sync(protocol)
    out = protocol.feed(wire.packet(wire.StandardSip(wire.SIP_MOVING, 0, 0, 0,
                                                     ((3, 500),)).encode()), 7.5)
    assert out.readings[0].mount is None and out.readings[0].time_s == 7.5
    robot = ArcosProtocol(ProtocolOptions())
    _sync(robot)
    bad = robot.feed(wire.packet(wire.StandardSip(wire.SIP_MOVING, 0, 0, 0, ((20, 500),)).encode()), 1)
    assert not bad.readings and bad.problems[0].kind == "out_of_range"


def test_arcos_refuses_an_unknown_model() -> None:
    protocol = ArcosProtocol(ProtocolOptions())
    protocol.start(0.0)
    protocol.feed(wire.packet(b"\x00"), 0.1)
    protocol.feed(wire.packet(b"\x01"), 0.2)
    odd = wire.RobotParams("Pioneer", "p9xx", 1, 1, 1, ())
    with pytest.raises(InputError, match="p9xx.*--robot"):
        protocol.feed(wire.packet(wire.sync2_reply("x", odd)), 0.3)


def test_csv_lines_with_and_without_header_split_anywhere() -> None:
    protocol = make_protocol("csv", ProtocolOptions())
    text = (b"# a comment\r\n0.5,1,2,0.1,3,1.5\n"
            b"time,x,y,theta,sensor,range,scan\n1.0,1,2,0.1,4,,7\n1.0,1,2,0.1,6,nan,7\n")
    readings = [r for byte in text for r in protocol.feed(bytes([byte]), 0.0).readings]
    assert readings == [Reading(0.5, 1.0, 2.0, 0.1, 3, 1.5), Reading(1.0, 1.0, 2.0, 0.1, 4, math.inf,
                                                                     scan=7)] + readings[2:]
    assert math.isnan(readings[2].range_m)
    assert protocol.pending() is None
    protocol.feed(b"2.0,1,2", 0.0)
    partial = protocol.pending()
    assert partial is not None and partial.kind == "partial"


def test_csv_lines_count_garbage_malformed_and_overlong_lines() -> None:
    protocol = CsvLineProtocol(ProtocolOptions(stamp_host=True))
    out = protocol.feed(b"\xff\xfe\x00\n0.1,1,2,zz,3,1\n1,2,3\n" + b"9" * (MAX_LINE_BYTES + 5)
                        + b"\n0.2,1,2,0,3,1\n", 42.0)
    assert [p.kind for p in out.problems] == ["garbage", "malformed", "malformed", "garbage"]
    assert "line 2" in out.problems[1].message and "'theta'" in out.problems[1].message
    assert [r.time_s for r in out.readings] == [42.0]  # --stamp host


def _reading(time_s: float, **changes: object) -> Reading:
    values: dict[str, object] = dict(time_s=time_s, x_m=1.0, y_m=2.0, theta_rad=0.0, sensor=1,
                                     range_m=2.0)
    values.update(changes)
    return Reading(**values)  # type: ignore[arg-type]


def test_the_guard_skips_bad_values_and_changed_columns() -> None:
    guard = ReadingGuard(SensorConfig(count=4))
    assert guard.check(_reading(0.0)).readings
    for bad in (_reading(1, x_m=math.nan), _reading(1, range_m=-1.0), _reading(1, sensor=4),
                _reading(1, mount=(0.0, 0.0, 0.0)), _reading(1, x_m=2e6)):
        checked = guard.check(bad)
        assert not checked.readings and checked.problems
    assert guard.check(_reading(1, mount=(0.0, 0.0, 0.0))).problems[0].kind == "columns_changed"
    assert guard.check(_reading(1, range_m=-math.inf)).readings


def test_the_guard_skips_clock_jumps_and_follows_a_restarted_clock() -> None:
    guard = ReadingGuard(SensorConfig())
    assert guard.check(_reading(100.0)).readings
    results = [guard.check(_reading(t)) for t in (1.0, 2.0, 3.0, 4.0)]
    assert [r.readings for r in results[:CLOCK_CONFIRM - 1]] == [[]] * (CLOCK_CONFIRM - 1)
    released = results[CLOCK_CONFIRM - 1]
    assert [r.time_s for r in released.readings] == [100.0, 101.0, 102.0]  # none lost
    assert released.notes and released.events == ["clock_restart"]
    assert [r.time_s for r in results[CLOCK_CONFIRM].readings] == [103.0]
    assert not guard.check(_reading(1e6)).readings  # held, then refuted by the next reading
    after = guard.check(_reading(5.0))
    assert [r.time_s for r in after.readings] == [104.0]  # the glitch did not move the clock
    assert [p.kind for p in after.problems] == ["clock_jump"]

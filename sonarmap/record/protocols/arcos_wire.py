"""The ARCOS / P2OS wire format: packets, commands, the standard SIP, robot parameters.

Both ends use this module: the client in :mod:`sonarmap.record.protocols.arcos`
and the robot side of the fake device (:mod:`sonarmap.devices.fake_device`).

Sources (read, not copied; each fact below was checked against them):

- the ROS ``p2os`` driver (github.com/allenh1/p2os): ``p2os_driver/src/packet.cpp``
  (framing, checksum), ``p2os_driver/src/sip.cpp`` ``SIP::ParseStandard`` (the
  standard SIP's fields), ``p2os_driver/src/p2os.cpp`` ``P2OSNode::Setup`` (the
  SYNC0/1/2 handshake, the SYNC2 reply's name/class/subclass strings, OPEN,
  PULSE, ``ToggleSonarPower``), ``p2os_driver/include/p2os_driver/robot_params.hpp``
  (command numbers, argument types, SIP types) and ``p2os_driver/src/robot_params.cpp``
  (each model's conversion factors and sonar poses);
- Adept's ARIA (github.com/reedhedges/AriaCoda ``src/ArRobotPacket.cpp``:
  ``calcCheckSum``, ``verifyCheckSum``, ``finalizePacket``).

Packet: ``0xFA 0xFB``, a byte count N (the bytes that follow, checksum
included, so N <= 255), N - 2 payload bytes, then the checksum, high byte
first.  The checksum sums the payload as successive big-endian 16-bit pairs,
truncated to 16 bits after each addition; an odd last byte is XORed into the
low byte (both ARIA's ``calcCheckSum`` and p2os' ``CalcChkSum`` XOR it, not
add it).  Payload byte 0 is the command (client -> robot) or the packet type
(robot -> client).  Integers in payloads are little-endian.

Standard motor SIP (type 0x3s; 0x32 stopped, 0x33 moving), after the type:
x, y (u16, the low 15 bits count robot distance units and wrap), heading (i16,
angle units), left and right wheel velocity (i16 each), battery (u8), two
stall/bumper bytes, control (i16), flags (u16), compass (u8), the number of new
sonar readings (u8) and that many (sonar number u8, range u16) triples, then
fields this module does not use (timer, analog, digital in/out, and more on
newer firmware), which are allowed and ignored.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterator
from dataclasses import dataclass

HEADER = b"\xfa\xfb"
MAX_COUNT = 255  # the byte count is one byte
MIN_COUNT = 3  # one payload byte and the checksum

# Client commands (robot_params.hpp: SYNC0..2, enum P2OSCommand).
SYNC0, SYNC1, SYNC2 = 0, 1, 2
PULSE, OPEN, CLOSE, ENABLE, SONAR = 0, 1, 2, 4, 28
# Argument types.
ARGINT, ARGNINT, ARGSTR = 0x3B, 0x1B, 0x2B
# Robot -> client packet types: a standard SIP's type is 0x3s.
SIP_TYPE_MASK, SIP_TYPE = 0xF0, 0x30
SIP_STOPPED, SIP_MOVING = 0x32, 0x33

_SIP_HEAD = struct.Struct("<BHHhhhBBBhHBB")  # type .. sonar count
POSITION_BITS = 15
POSITION_MODULUS = 1 << POSITION_BITS


def checksum(payload: bytes) -> int:
    """The ARCOS checksum of ``payload`` (see the module docstring)."""
    total = 0
    pairs = len(payload) // 2 * 2
    for i in range(0, pairs, 2):
        total = (total + (payload[i] << 8 | payload[i + 1])) & 0xFFFF
    if len(payload) % 2:
        total ^= payload[-1]
    return total


def packet(payload: bytes) -> bytes:
    """``payload`` framed: header, byte count, payload, checksum (high byte first)."""
    if not 1 <= len(payload) <= MAX_COUNT - 2:
        raise ValueError(f"an ARCOS payload has 1 to {MAX_COUNT - 2} bytes, got {len(payload)}")
    return HEADER + bytes([len(payload) + 2]) + payload + checksum(payload).to_bytes(2, "big")


def command(number: int, argument: int | None = None) -> bytes:
    """A client command packet, with an optional integer argument (ARGINT / ARGNINT)."""
    if argument is None:
        return packet(bytes([number]))
    kind = ARGINT if argument >= 0 else ARGNINT
    return packet(bytes([number, kind]) + abs(argument).to_bytes(2, "little"))


@dataclass(frozen=True)
class Frame:
    """One checked packet's payload, or what was wrong with the bytes skipped instead."""

    payload: bytes | None
    problem: tuple[str, str] | None = None  # (kind, message)


class PacketReader:
    """Splits a byte stream into checked packets; keeps at most one incomplete packet."""

    def __init__(self) -> None:
        self.buffer = bytearray()

    def reset(self) -> None:
        self.buffer.clear()

    def feed(self, data: bytes) -> Iterator[Frame]:
        """Every complete packet in what arrived so far, and every skip, in stream order."""
        self.buffer += data
        buf = self.buffer
        while buf:
            start = buf.find(HEADER)
            if start < 0:
                keep = 1 if buf[-1] == HEADER[0] else 0  # a header may be split across reads
                if len(buf) > keep:
                    yield _garbage(bytes(buf[:len(buf) - keep]))
                    del buf[:len(buf) - keep]
                return
            if start > 0:
                yield _garbage(bytes(buf[:start]))
                del buf[:start]
            if len(buf) < 3:
                return
            count = buf[2]
            if count < MIN_COUNT:
                yield Frame(None, ("bad_frame", f"byte count {count} is below {MIN_COUNT}"))
                del buf[:2]
                continue
            if len(buf) < 3 + count:
                return
            payload, sent = bytes(buf[3:1 + count]), int.from_bytes(buf[1 + count:3 + count], "big")
            if checksum(payload) != sent:
                # The count may itself be damaged: resynchronise just after this header.
                yield Frame(None, ("bad_checksum", f"checksum 0x{sent:04x} != 0x{checksum(payload):04x} "
                                                   f"over {len(payload)} bytes (type 0x{payload[0]:02x})"))
                del buf[:2]
                continue
            del buf[:3 + count]
            yield Frame(payload)

    def pending(self) -> int:
        return len(self.buffer)


def _garbage(data: bytes) -> Frame:
    shown = data[:16].hex(" ") + (" ..." if len(data) > 16 else "")
    return Frame(None, ("garbage", f"{len(data)} bytes outside any packet: {shown}"))


@dataclass(frozen=True)
class StandardSip:
    """The standard SIP's fields this recorder uses, in robot units."""

    sip_type: int
    x_units: int  # 15 bits, wrapping
    y_units: int
    heading_units: int
    sonars: tuple[tuple[int, int], ...]  # (sonar number, range in range units)

    def encode(self) -> bytes:
        """The SIP's payload (the fields not modelled are zero)."""
        head = _SIP_HEAD.pack(self.sip_type, self.x_units % POSITION_MODULUS,
                              self.y_units % POSITION_MODULUS, self.heading_units,
                              0, 0, 120, 0, 0, 0, 0, 0, len(self.sonars))
        pairs = b"".join(struct.pack("<BH", number, raw) for number, raw in self.sonars)
        return head + pairs + bytes(5)  # timer (u16), analog, digital in, digital out

    @classmethod
    def decode(cls, payload: bytes) -> StandardSip:
        """Parse a standard SIP's payload; ``ValueError`` says what is wrong with it."""
        if len(payload) < _SIP_HEAD.size:
            raise ValueError(f"{len(payload)} bytes, shorter than a standard SIP's "
                             f"{_SIP_HEAD.size} before the sonar readings")
        fields = _SIP_HEAD.unpack_from(payload)
        count = fields[-1]
        end = _SIP_HEAD.size + 3 * count
        if len(payload) < end:
            raise ValueError(f"says {count} sonar readings but has room for "
                             f"{(len(payload) - _SIP_HEAD.size) // 3}")
        sonars = tuple(struct.unpack_from("<BH", payload, _SIP_HEAD.size + 3 * k)
                       for k in range(count))
        mask = POSITION_MODULUS - 1
        return cls(fields[0], fields[1] & mask, fields[2] & mask, fields[3], sonars)


def position_step(previous: int, current: int) -> int:
    """The change from one 15-bit position to the next, the short way round."""
    step = (current - previous) % POSITION_MODULUS
    return step - POSITION_MODULUS if step >= POSITION_MODULUS // 2 else step


def heading_rad(units: int, angle_conv: float) -> float:
    """A heading in angle units as radians in (-π, π]."""
    angle = units * angle_conv
    return math.atan2(math.sin(angle), math.cos(angle))


@dataclass(frozen=True)
class RobotParams:
    """One Pioneer model's units and sonar poses (p2os ``robot_params.cpp``).

    ``dist_conv`` mm per distance unit (DistConvFactor), ``angle_conv`` rad per
    angle unit (AngleConvFactor; 2π/4096 rounded), ``range_conv`` mm per sonar
    range unit (RangeConvFactor); ``sonar_poses_mm_deg`` (x mm, y mm, heading °)
    of each sonar in the robot frame, x forward, y left, by sonar number;
    ``sonar_max_range_mm`` the range beyond which a sonar reading means no echo.
    Neither p2os' ``robot_params.cpp`` nor ARIA's parameter files give the ring's
    range (ARIA's ``SonarMaxRange`` is an MTX sonar board's), so it is ARIA's
    ``ArSonarDevice`` maximum range, 5000 mm, for every model: a Pioneer reports
    no echo as about 5000 mm.
    """

    robot_class: str
    subclass: str
    dist_conv: float
    angle_conv: float
    range_conv: float
    sonar_poses_mm_deg: tuple[tuple[int, int, int], ...]
    sonar_max_range_mm: float = 5000.0

    def sonar_mount(self, number: int) -> tuple[float, float, float]:
        """Sonar ``number``'s mount in metres and radians."""
        x, y, th = self.sonar_poses_mm_deg[number]
        return x / 1000.0, y / 1000.0, math.radians(th)


def _ring(front_x: int, side_x: int, mid_x: int, tip_x: int) -> tuple[tuple[int, int, int], ...]:
    """The 16-sonar Pioneer ring: 8 front sonars, 8 rear ones mirrored (robot_params.cpp)."""
    front = ((front_x, 130, 90), (side_x, 115, 50), (mid_x, 80, 30), (tip_x, 25, 10),
             (tip_x, -25, -10), (mid_x, -80, -30), (side_x, -115, -50), (front_x, -130, -90))
    rear = ((-front_x, -130, -90), (-side_x, -115, -130), (-mid_x, -80, -150), (-tip_x, -25, -170),
            (-tip_x, 25, 170), (-mid_x, 80, 150), (-side_x, 115, 130), (-front_x, 130, 90))
    return front + rear


_DX_RING = _ring(115, 155, 190, 210)  # p2dx, p2de, p3dx, p3dx-sh
_AT_RING = _ring(145, 185, 220, 240)  # p3at, p3at-sh
_ANGLE_CONV = 0.001534

ROBOTS: dict[str, RobotParams] = {
    params.subclass: params for params in (
        RobotParams("Pioneer", "p2dx", 0.84, _ANGLE_CONV, 0.268, _DX_RING),
        RobotParams("Pioneer", "p2de", 0.969, _ANGLE_CONV, 0.268, _DX_RING),
        RobotParams("Pioneer", "p3dx", 0.485, _ANGLE_CONV, 1.0, _DX_RING),
        RobotParams("Pioneer", "p3dx-sh", 1.0, _ANGLE_CONV, 1.0, _DX_RING),
        RobotParams("Pioneer", "p3at", 0.465, _ANGLE_CONV, 1.0, _AT_RING),
        RobotParams("Pioneer", "p3at-sh", 1.0, _ANGLE_CONV, 1.0, _AT_RING),
    )
}


def sync2_reply(name: str, params: RobotParams) -> bytes:
    """The robot's answer to SYNC2: the command echoed, then name, class, subclass, each NUL-ended."""
    texts = (name, params.robot_class, params.subclass)
    return bytes([SYNC2]) + b"".join(t.encode("ascii") + b"\0" for t in texts)


def parse_sync2(payload: bytes) -> tuple[str, str, str]:
    """(name, class, subclass) from the SYNC2 reply's payload."""
    parts = payload[1:].split(b"\0")
    if len(parts) < 3:
        raise ValueError(f"SYNC2 reply without name, class and subclass: {payload[1:]!r}")
    name, robot_class, subclass = (p.decode("ascii", errors="replace") for p in parts[:3])
    return name, robot_class, subclass

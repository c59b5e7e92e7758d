"""The client side of ARCOS / P2OS: a Pioneer robot's odometry and sonar readings.

The session (p2os ``P2OSNode::Setup``): send SYNC0, SYNC1 and SYNC2, each after
the robot echoed the previous one; SYNC2's answer names the robot, its class and
subclass.  A SYNC unanswered for :data:`RETRY_S` is sent once more, and if that
is unanswered too the handshake starts over from SYNC0: a robot that saw a SYNC
twice (its answer was merely late) has lost count, and p2os too goes back to
SYNC0 whenever the answer is not the one it waits for.  Then OPEN, SONAR 1 (sonars on; motors are never
enabled: a recorder does not drive) and a PULSE every :data:`PULSE_S` so
the robot's watchdog keeps the connection open.  A robot that already sends
SIPs while we sync is still open from an earlier client: we send CLOSE and
start over, as p2os does.  On stop, CLOSE.

Each standard SIP (type 0x3s, see :mod:`~sonarmap.record.protocols.arcos_wire`)
gives the robot's pose and the sonar readings new since the last SIP.
Interpretation, decided here once:

- **units**: x, y are robot distance units times DistConvFactor (mm), heading
  angle units times AngleConvFactor (rad, normalised to (-π, π]), ranges range
  units times RangeConvFactor (mm), all from the model's ``robot_params`` entry
  (:data:`~sonarmap.record.protocols.arcos_wire.ROBOTS`), chosen by the subclass
  the robot reports (or ``--robot``).  A range at or beyond the robot's sonar
  range (``RobotParams.sonar_max_range_mm``: a Pioneer reports "no echo" as
  about 5000 mm) or ``sensors.max_range_m``, whichever is shorter, is recorded
  as +inf (no echo, REP 117).
- **position**: x, y are 15-bit counters that wrap, so their absolute value
  means nothing (a robot at -0.1 m reads 32561 units).  As p2os does
  (``SIP::ParseStandard``: ``xpos = 0`` on the first SIP), the first SIP is the
  origin (0, 0); each later value adds its change from the previous one, the
  short way round, so a recording can leave the counter's range.  The heading is
  the robot's own.  The unwrapped pose is kept across reconnects: the first SIP
  after one continues from the last, its change applied if it is at most
  :data:`MAX_RECONNECT_STEP_MM` (p2os' limit on one change) and otherwise taken
  as counters reset while disconnected (the pose stays where it was).
- **sonar numbering**: with :attr:`Mounts.ROBOT` (the default) sonar *n* is
  recorded as transducer *n* with the model's own pose of sonar *n* in the
  ``sensor_x, sensor_y, sensor_yaw`` columns, so ``fuse`` needs no ring
  configuration; with :attr:`Mounts.RING` sonar *n* is transducer *n* of the
  configured ring and no mount is recorded.
- **time**: the SIP carries no clock.  With ``stamp_host`` each reading gets
  the host time its SIP was decoded; otherwise (``--stamp device``) SIP *k*
  (from 0) is at *k* × the SIP cycle (100 ms on a standard Pioneer): the
  robot's own clock, exact while no SIP is lost (a SIP lost whole shifts the
  later times by one cycle, so host time is the default).  After a reconnect
  the count goes on, skipping the cycles of the host time the gap lasted, so
  the gap shows and time never goes back.

The knobs of this protocol alone are :class:`ArcosSettings`, passed as
``ProtocolOptions(settings={"arcos": ArcosSettings(...)})``.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from typing import ClassVar

from sonarmap.errors import InputError
from sonarmap.record.protocols import arcos_wire as wire
from sonarmap.record.protocols.base import Decoded, Problem, ProtocolOptions, Reading

NAME = "arcos"  # its key in PROTOCOLS and in ProtocolOptions.settings
RETRY_S = 0.5  # re-send an unanswered SYNC
HANDSHAKE_TIMEOUT_S = 10.0
PULSE_S = 1.0  # ARCOS' default watchdog drops a client after 2 s of silence
MAX_RECONNECT_STEP_MM = 100.0  # p2os SIP::ParseStandard: a larger change is "tainted"


class Mounts(enum.Enum):
    """Where a sonar's mount comes from: the robot model's sonar poses, or the configured ring."""

    ROBOT = "robot"
    RING = "ring"


@dataclass(frozen=True)
class ArcosSettings:
    """ARCOS' own knobs: ``robot`` the model whose units and sonar poses apply (None: the one
    the robot reports), ``mounts``, and ``sip_cycle_s`` the robot's SIP cycle (``--stamp device``)."""

    robot: str | None = None
    mounts: Mounts = Mounts.ROBOT
    sip_cycle_s: float = 0.1


class _State(enum.IntEnum):
    SYNC0 = wire.SYNC0
    SYNC1 = wire.SYNC1
    SYNC2 = wire.SYNC2
    OPEN = 3


class ArcosProtocol:
    """ARCOS client: handshake, keep-alive and standard SIPs -> readings (see the module)."""

    default_baud: ClassVar[int] = 9600  # most Pioneer 2/3 host ports
    default_stamp_host: ClassVar[bool] = True  # a SIP carries no clock

    def __init__(self, options: ProtocolOptions) -> None:
        settings = options.settings.get(NAME, ArcosSettings())
        if not isinstance(settings, ArcosSettings):
            raise TypeError(f"settings[{NAME!r}] must be ArcosSettings, got {settings!r}")
        self.options = options
        self.settings = settings
        self.reader = wire.PacketReader()
        self.params: wire.RobotParams | None = None
        self.identity: tuple[str, str, str] | None = None
        self._state = _State.SYNC0
        self._started_s = 0.0
        self._last_sent_s = -math.inf
        self._retried = False
        self._sent_close = False
        self._sips = 0  # the next SIP's number (--stamp device), over every session
        self._last_sip_s: float | None = None  # host time of the last SIP
        self._reconnected = False  # the next SIP is the first of a later session
        self._raw_xy: tuple[int, int] | None = None
        self._xy_units = (0, 0)

    @property
    def ready(self) -> bool:
        return self._state is _State.OPEN

    # --- the session ---------------------------------------------------------------------------

    def start(self, now_s: float) -> bytes:
        self.reader.reset()
        self._state = _State.SYNC0
        self._started_s = now_s
        self._sent_close = False
        self._retried = False
        self._reconnected = self._raw_xy is not None
        return self._send(wire.command(wire.SYNC0), now_s)

    def stop(self) -> bytes:
        return wire.command(wire.CLOSE) if self._state is _State.OPEN else b""

    def poll(self, now_s: float) -> Decoded:
        out = Decoded()
        if self._state is _State.OPEN:
            if now_s - self._last_sent_s >= PULSE_S:
                out.reply = self._send(wire.command(wire.PULSE), now_s)
            return out
        if now_s - self._started_s > HANDSHAKE_TIMEOUT_S:
            raise InputError(f"no ARCOS robot answered SYNC{int(self._state)} within "
                             f"{HANDSHAKE_TIMEOUT_S:g} s: is a Pioneer on this port, powered, and "
                             f"at this baud rate (9600 for most Pioneer 2/3 host ports)?")
        if now_s - self._last_sent_s >= RETRY_S:
            if self._retried:  # the robot may have counted a SYNC twice: start over
                self._state = _State.SYNC0
            self._retried = not self._retried
            out.reply = self._send(wire.command(int(self._state)), now_s)
        return out

    def pending(self) -> Problem | None:
        left = self.reader.pending()
        return Problem("partial", f"{left} bytes of an incomplete packet") if left else None

    def feed(self, data: bytes, now_s: float) -> Decoded:
        out = Decoded()
        for frame in self.reader.feed(data):
            if frame.problem is not None:
                out.problems.append(Problem(*frame.problem))
            elif frame.payload is not None:
                out.extend(self._packet(frame.payload, now_s))
        return out

    def _send(self, data: bytes, now_s: float) -> bytes:
        self._last_sent_s = now_s
        return data

    def _packet(self, payload: bytes, now_s: float) -> Decoded:
        kind = payload[0]
        is_sip = kind & wire.SIP_TYPE_MASK == wire.SIP_TYPE
        if self._state is _State.OPEN:
            return self._sip(payload, now_s) if is_sip else Decoded()
        if is_sip:
            return self._close_stale_session(now_s)
        if kind != int(self._state):
            return Decoded()
        out = Decoded()
        self._retried = False
        if self._state is _State.SYNC2:
            out.notes.append(self._identify(payload))
            self._state = _State.OPEN
            out.reply = (wire.command(wire.OPEN) + wire.command(wire.SONAR, 1)
                         + self._send(wire.command(wire.PULSE), now_s))
        else:
            self._state = _State(int(self._state) + 1)
            out.reply = self._send(wire.command(int(self._state)), now_s)
        return out

    def _close_stale_session(self, now_s: float) -> Decoded:
        out = Decoded()
        if not self._sent_close:
            self._sent_close = True
            self._state = _State.SYNC0
            out.notes.append("the robot was still open from an earlier client: sent CLOSE")
            out.reply = wire.command(wire.CLOSE) + self._send(wire.command(wire.SYNC0), now_s)
        return out

    def _identify(self, payload: bytes) -> str:
        try:
            self.identity = wire.parse_sync2(payload)
        except ValueError as err:
            raise InputError(f"ARCOS handshake: {err}") from None
        name, robot_class, subclass = self.identity
        model = self.settings.robot or subclass
        self.params = wire.ROBOTS.get(model.lower())
        if self.params is None:
            raise InputError(f"ARCOS robot {name!r} ({robot_class} {subclass}): unknown model "
                             f"{model!r}; known: {', '.join(wire.ROBOTS)} (choose one with --robot)")
        return (f"connected to {name!r}, a {robot_class} {subclass}; units and sonar poses of "
                f"{self.params.subclass}")

    # --- SIPs ----------------------------------------------------------------------------------

    def _sip(self, payload: bytes, now_s: float) -> Decoded:
        assert self.params is not None
        params = self.params
        out = Decoded()
        try:
            sip = wire.StandardSip.decode(payload)
        except ValueError as err:
            out.problems.append(Problem("malformed", f"SIP type 0x{payload[0]:02x}: {err}"))
            return out
        out.notes += self._move(sip.x_units, sip.y_units, params)
        x_m = self._xy_units[0] * params.dist_conv / 1000.0
        y_m = self._xy_units[1] * params.dist_conv / 1000.0
        theta = wire.heading_rad(sip.heading_units, params.angle_conv)
        if self._reconnected and self._last_sip_s is not None:  # skip the gap's cycles
            self._sips += max(0, round((now_s - self._last_sip_s) * 1000 / self.cycle_ms()) - 1)
        self._reconnected = False
        self._last_sip_s = now_s
        time_s = now_s if self.options.stamp_host else self._sips * self.cycle_ms() / 1000.0
        self._sips += 1
        out.scans, out.pose = 1, (x_m, y_m, theta)
        for number, raw in sip.sonars:
            mount = None
            if self.settings.mounts is Mounts.ROBOT:
                if number >= len(params.sonar_poses_mm_deg):
                    out.problems.append(Problem("out_of_range", f"sonar {number}: a "
                                                f"{params.subclass} has sonars 0.."
                                                f"{len(params.sonar_poses_mm_deg) - 1}"))
                    continue
                mount = params.sonar_mount(number)
            out.readings.append(Reading(time_s, x_m, y_m, theta, number,
                                        range_from_units(raw, params, self.options), mount))
        return out

    def _move(self, x_units: int, y_units: int, params: wire.RobotParams) -> list[str]:
        """Unwrap the counters into the pose (see the module docstring); notes for the user."""
        raw, self._raw_xy = self._raw_xy, (x_units, y_units)
        if raw is None:
            return []
        step = (wire.position_step(raw[0], x_units), wire.position_step(raw[1], y_units))
        if self._reconnected and math.hypot(*step) * params.dist_conv > MAX_RECONNECT_STEP_MM:
            return [f"after the reconnect the robot's position counters moved by "
                    f"{math.hypot(*step) * params.dist_conv:.0f} mm (reset?): the pose goes on "
                    f"from where it was"]
        self._xy_units = (self._xy_units[0] + step[0], self._xy_units[1] + step[1])
        return []

    def cycle_ms(self) -> int:
        return max(1, round(self.settings.sip_cycle_s * 1000))


def range_from_units(raw: int, params: wire.RobotParams, options: ProtocolOptions) -> float:
    """A sonar range in metres; at or beyond the robot's or the configured max range, +inf."""
    range_m = raw * params.range_conv / 1000.0
    limit_m = min(options.sensors.max_range_m, params.sonar_max_range_mm / 1000.0)
    return math.inf if range_m >= limit_m else range_m


__all__ = ["HANDSHAKE_TIMEOUT_S", "MAX_RECONNECT_STEP_MM", "NAME", "PULSE_S", "RETRY_S",
           "ArcosProtocol", "ArcosSettings", "Mounts", "range_from_units"]

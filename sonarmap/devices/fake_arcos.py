"""The robot side of ARCOS for the fake device: answering commands, encoding SIPs.

Pure (no I/O, no clock), so tests can put it at the far end of a simulated link.
:class:`ArcosRobot` answers SYNC0, SYNC1 and SYNC2 (with its name, class and
subclass) in order and SYNC0 always, since a client that starts over sends it
whatever the robot's count (a duplicate SYNC1 or SYNC2 resets the count without
an answer); it accepts OPEN, ENABLE, SONAR, PULSE and CLOSE.  :meth:`ArcosRobot.sip`
encodes one firing round as a standard SIP in the model's units and returns the
readings as a recorder must decode them: in the robot's resolution, the pose
relative to the first SIP ever sent (the client takes that as its origin, as
p2os does), ranges at the robot's no-echo value as +inf.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sonarmap.config import SensorConfig
from sonarmap.record.protocols import arcos_wire as wire
from sonarmap.record.protocols.arcos import range_from_units
from sonarmap.record.protocols.base import ProtocolOptions, Reading


@dataclass
class ArcosSession:
    """The robot side's state in one ARCOS session."""

    synced: int = 0  # SYNCs answered in order (3: the handshake is done)
    opened: bool = False
    sonar_on: bool = False


class ArcosRobot:
    """One simulated Pioneer: its model, its name and its SIP counter; see the module docstring."""

    def __init__(self, params: wire.RobotParams, name: str, sensors: SensorConfig,
                 cycle_s: float) -> None:
        self.params = params
        self.name = name
        self.sensors = sensors
        self.cycle_ms = round(cycle_s * 1000)
        self.sips = 0
        self._origin: tuple[int, int] | None = None  # the units of the first SIP sent

    def command(self, payload: bytes, state: ArcosSession) -> bytes:
        """Act on one client command; the reply, if any.

        Command numbers 0, 1 and 2 are SYNC0..2 until the handshake is done and
        PULSE, OPEN and CLOSE afterwards (ARCOS tells them apart by its state).
        """
        number = payload[0]
        if state.synced < 3:
            if number == wire.SYNC0:
                state.synced = 1
                return wire.packet(bytes([number]))
            if number != state.synced:
                state.synced = 0
                return b""
            state.synced += 1
            if number == wire.SYNC2:
                return wire.packet(wire.sync2_reply(self.name, self.params))
            return wire.packet(bytes([number]))
        if number == wire.OPEN:
            state.opened = True
        elif number == wire.CLOSE:
            state.opened = state.sonar_on = False
            state.synced = 0
        elif number == wire.SONAR and len(payload) >= 4:
            state.sonar_on = bool(int.from_bytes(payload[2:4], "little"))
        return b""  # PULSE, ENABLE and the rest: heard, nothing to do

    def sip(self, pose: Reading, readings: list[Reading]) -> tuple[bytes, list[Reading]]:
        """A standard SIP at ``pose`` with ``readings``' sonar ranges; the readings as decoded."""
        params = self.params
        options = ProtocolOptions(sensors=self.sensors)
        time_s = self.sips * self.cycle_ms / 1000.0
        self.sips += 1
        x_units = round(pose.x_m * 1000.0 / params.dist_conv)
        y_units = round(pose.y_m * 1000.0 / params.dist_conv)
        if self._origin is None:
            self._origin = (x_units, y_units)
        x_m = (x_units - self._origin[0]) * params.dist_conv / 1000.0
        y_m = (y_units - self._origin[1]) * params.dist_conv / 1000.0
        heading = round(pose.theta_rad / params.angle_conv)
        limit_mm = min(self.sensors.max_range_m * 1000.0, params.sonar_max_range_mm)
        full_scale = min(0xFFFF, math.ceil(limit_mm / params.range_conv))
        sonars = []
        decoded = []
        for reading in readings:
            if math.isnan(reading.range_m):
                continue  # a Pioneer has no way to say "error"
            raw = (full_scale if reading.range_m == math.inf else 0 if reading.range_m < 0
                   else min(full_scale, round(reading.range_m * 1000.0 / params.range_conv)))
            sonars.append((reading.sensor, raw))
            decoded.append(Reading(time_s, x_m, y_m, wire.heading_rad(heading, params.angle_conv),
                                   reading.sensor, range_from_units(raw, params, options),
                                   params.sonar_mount(reading.sensor)))
        sip = wire.StandardSip(wire.SIP_MOVING if readings else wire.SIP_STOPPED, x_units, y_units,
                               heading, tuple(sonars))
        return wire.packet(sip.encode()), decoded


__all__ = ["ArcosRobot", "ArcosSession"]

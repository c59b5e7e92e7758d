"""What every device protocol shares: the reading and problem records and the interface.

See :mod:`sonarmap.record.protocols` for the registry.

A protocol is a small state machine with no I/O: the recorder hands it the bytes
it read and the host clock, and it returns the readings it decoded, what was
wrong with the bytes it had to skip, and the bytes to send back (a handshake, a
keep-alive).  Every protocol has the signature of :class:`DeviceProtocol` and is
picked by name from :data:`~sonarmap.record.protocols.PROTOCOLS`.

Buffers are bounded: a protocol keeps at most one incomplete frame or line.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import ClassVar, Protocol

from sonarmap.config import SensorConfig


@dataclass(frozen=True)
class Reading:
    """One decoded reading in the CSV contract's fields (s, m, rad; REP 117 ranges).

    ``mount`` is the transducer's (x, y, yaw) in the robot frame when the device
    states it, else ``None`` (the configured ring applies).
    """

    time_s: float
    x_m: float
    y_m: float
    theta_rad: float
    sensor: int
    range_m: float
    mount: tuple[float, float, float] | None = None
    scan: int | None = None

    def fields(self) -> dict[str, float | int]:
        """The reading as the CSV contract's columns, for the log writers."""
        out: dict[str, float | int] = {"time": self.time_s, "x": self.x_m, "y": self.y_m,
                                       "theta": self.theta_rad, "sensor": self.sensor,
                                       "range": self.range_m}
        if self.mount is not None:
            out.update(sensor_x=self.mount[0], sensor_y=self.mount[1], sensor_yaw=self.mount[2])
        if self.scan is not None:
            out["scan"] = self.scan
        return out


@dataclass(frozen=True)
class Problem:
    """Bytes that were skipped: a kind for the counts and a sentence for the log."""

    kind: str
    message: str


@dataclass
class Decoded:
    """What one call of a protocol produced."""

    readings: list[Reading] = field(default_factory=list)
    problems: list[Problem] = field(default_factory=list)
    reply: bytes = b""
    scans: int = 0  # device cycles (SIPs, firing rounds) completed
    pose: tuple[float, float, float] | None = None  # the latest robot pose, m, m, rad
    notes: list[str] = field(default_factory=list)  # things worth telling the user once

    def extend(self, other: Decoded) -> None:
        self.readings += other.readings
        self.problems += other.problems
        self.reply += other.reply
        self.scans += other.scans
        self.pose = other.pose or self.pose
        self.notes += other.notes


class DeviceProtocol(Protocol):
    """The client side of one device protocol.  ``now_s`` is the host clock, seconds.

    Its defaults are class attributes, so the command line needs nothing else to
    know about a protocol: ``default_baud`` (the port's baud rate) and
    ``default_stamp_host`` (stamp readings with the host's receive time unless
    the user chooses the device's clock).
    """

    default_baud: ClassVar[int]
    default_stamp_host: ClassVar[bool]

    def __init__(self, options: ProtocolOptions) -> None: ...

    @property
    def ready(self) -> bool:
        """True once the session is set up (a handshake done): the recorder creates its files."""
        ...

    def start(self, now_s: float) -> bytes:
        """Forget any partial input (a new connection) and return the bytes to send first."""
        ...

    def feed(self, data: bytes, now_s: float) -> Decoded:
        """Decode ``data`` (any split of the stream: partial frames are kept for later)."""
        ...

    def poll(self, now_s: float) -> Decoded:
        """Called every loop turn, even without input: retries and keep-alives."""
        ...

    def stop(self) -> bytes:
        """The bytes that end the session politely (e.g. ARCOS CLOSE)."""
        ...

    def pending(self) -> Problem | None:
        """The incomplete frame or line kept so far, as a problem, or None (at a disconnect)."""
        ...


@dataclass(frozen=True)
class ProtocolOptions:
    """What every protocol may need: the ring and the timestamp source, and each one's own knobs.

    ``stamp_host`` stamps readings with the host's receive time instead of the
    device's clock.  ``settings`` holds protocol-specific settings by protocol
    name (e.g. ``{"arcos": ArcosSettings(robot="p3dx")}``); a protocol without an
    entry uses its own defaults.
    """

    sensors: SensorConfig = field(default_factory=SensorConfig)
    stamp_host: bool = False
    settings: Mapping[str, object] = field(default_factory=dict)


__all__ = ["Decoded", "DeviceProtocol", "Problem", "ProtocolOptions", "Reading"]

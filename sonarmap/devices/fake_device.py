"""A simulated robot on a pseudo-terminal or a TCP socket, in the ``csv`` or ``arcos`` protocol.

It plays a :class:`~sonarmap.readings.SonarLog` (a simulated run) one firing
round per tick, ``rate_hz`` ticks a second, to one client at a time:

- ``csv``: like a microcontroller, a header line and then one line per
  reading, starting ``settle_s`` after a client connects (pyserial discards
  what arrived before its port was open);
- ``arcos``: the robot side of ARCOS (:mod:`~sonarmap.devices.fake_arcos`): it
  answers the SYNC handshake and once open sends a standard SIP every tick with
  the round's odometry and sonar readings in the model's units
  (:data:`~sonarmap.record.protocols.arcos_wire.ROBOTS`); without a command for
  ``watchdog_s`` it stops sending until the next one.  After the run it keeps
  sending SIPs without sonar readings, as a robot standing still.

A pseudo-terminal's client is whoever opens its slave device (printed by
:meth:`FakeDevice.address`); a TCP client is one connection to the listening
port (``socket://HOST:PORT``).  A client that goes away ends its session; the
next one continues the run where it stopped.

:attr:`FakeDevice.served` holds every reading sent, as a recorder decoding it
must see it (ARCOS: in the robot's resolution, relative to the first SIP, at the
SIP's device time, with the model's sonar poses as mounts), and :attr:`FakeDevice.sent_at_s` the
monotonic time each was written.  ``corrupt`` lets tests damage the bytes of
any tick.  This module is not on the recorder's code path.
"""

from __future__ import annotations

import math
import os
import select
import socket
import threading
import time
import tty
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from sonarmap.config import SensorConfig
from sonarmap.devices.fake_arcos import ArcosRobot, ArcosSession
from sonarmap.devices.links import Link, pty_link, socket_link
from sonarmap.io.csv_log import MOUNT_COLUMNS, REQUIRED_COLUMNS, SCAN_COLUMN
from sonarmap.io.csv_writer import field_text
from sonarmap.readings import SonarLog
from sonarmap.record.protocols import arcos_wire as wire
from sonarmap.record.protocols.base import Reading
from sonarmap.simulate import simulate
from sonarmap.world import World

FAKE_PROTOCOLS = ("csv", "arcos")
DEFAULT_ROBOT = "p3dx-sh"


def device_run(world: World, sensors: SensorConfig, protocol: str, robot: str = DEFAULT_ROBOT,
               seed: int | None = None) -> SonarLog:
    """The simulated run a fake device plays: the configured ring (csv) or the robot's sonars."""
    if protocol != "arcos":
        return simulate(world, sensors, seed).log
    params = wire.ROBOTS[robot]
    mounts = [params.sonar_mount(k) for k in range(len(params.sonar_poses_mm_deg))]
    x, y, yaw = (np.array(column, dtype=np.float64) for column in zip(*mounts, strict=True))
    return simulate(world, replace(sensors, count=len(mounts)), seed, mounts=(x, y, yaw)).log


class FakeDevice:
    """See the module docstring.  ``tcp`` is ``(host, port)`` (port 0: any free one), or a pty."""

    def __init__(self, log: SonarLog, protocol: str, *, sensors: SensorConfig | None = None,
                 rate_hz: float = 10.0, tcp: tuple[str, int] | None = None,
                 robot: str = DEFAULT_ROBOT, name: str = "sonarmap-sim", watchdog_s: float = 2.0,
                 settle_s: float = 0.2, disconnect_after: int | None = None,
                 corrupt: Callable[[int, bytes], bytes] | None = None) -> None:
        if protocol not in FAKE_PROTOCOLS:
            raise ValueError(f"protocol must be one of {FAKE_PROTOCOLS}, got {protocol!r}")
        if robot not in wire.ROBOTS:
            raise ValueError(f"unknown robot {robot!r}; known: {', '.join(wire.ROBOTS)}")
        self.protocol = protocol
        self.rounds = _rounds(log)
        self.sensors = sensors or SensorConfig()
        self.tick_s = 1.0 / rate_hz
        self.params = wire.ROBOTS[robot]
        self.name = name
        self.watchdog_s = watchdog_s
        self.settle_s = settle_s
        self.disconnect_after = disconnect_after
        self.corrupt = corrupt
        self.robot = ArcosRobot(self.params, name, self.sensors, self.tick_s)
        self.served: list[Reading] = []
        self.sent_at_s: list[float] = []
        self.sessions = 0
        self.next_round = 0
        self._ticks = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._columns = _columns(log)
        self._pose: Reading | None = None
        self._master: int | None = None
        self._server: socket.socket | None = None
        if tcp is None:
            master, slave = os.openpty()
            tty.setraw(slave)
            self._path = os.ttyname(slave)
            os.close(slave)  # so that the master reports a hang-up until a client opens it
            self._master = master
        else:
            self._server = socket.create_server(tcp)
            self._server.settimeout(0.05)
            host, port = self._server.getsockname()[:2]
            self._path = f"socket://{host}:{port}"

    def address(self) -> str:
        """What ``sonarmap record --port`` takes: the pty's slave device or a socket:// URL."""
        return self._path

    @property
    def finished(self) -> bool:
        return self.next_round >= len(self.rounds)

    # --- running -------------------------------------------------------------------------------

    def start(self) -> FakeDevice:
        """Serve in a background thread (for tests); :meth:`stop` ends it."""
        self._thread = threading.Thread(target=self.serve, name="fake-device", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5)
        self.close()

    def close(self) -> None:
        if self._master is not None:
            os.close(self._master)
            self._master = None
        if self._server is not None:
            self._server.close()
            self._server = None

    def serve(self, until: Callable[[], bool] = lambda: False) -> None:
        """Serve clients one after the other until ``until()`` or :meth:`stop`."""
        while not (self._stop.is_set() or until()):
            client = self._accept()
            if client is None:
                continue
            self.sessions += 1
            try:
                self._session(client, until)
            finally:
                client.close()

    def _accept(self) -> Link | None:
        if self._server is not None:
            try:
                conn, _ = self._server.accept()
            except (TimeoutError, OSError):
                return None
            return socket_link(conn)
        assert self._master is not None
        poller = select.poll()
        poller.register(self._master, select.POLLIN | select.POLLHUP)
        events = poller.poll(50)
        if events and events[0][1] & select.POLLHUP:
            time.sleep(0.02)  # nobody has the slave open yet
            return None
        return pty_link(self._master)

    def _session(self, client: Link, until: Callable[[], bool]) -> None:
        state = ArcosSession()
        started = time.monotonic()
        heard = started
        next_tick = started + (self.settle_s if self.protocol == "csv" else 0.0)
        header_sent = False
        commands = wire.PacketReader()
        while not (self._stop.is_set() or until()):
            data = client.read()
            if data is None:
                return
            now = time.monotonic()
            if self.protocol == "arcos" and data:
                for frame in commands.feed(data):
                    if frame.payload is None:
                        continue
                    heard = now
                    reply = self.robot.command(frame.payload, state)
                    if reply and not client.write(reply):
                        return
            if now < next_tick:
                continue
            next_tick = max(next_tick + self.tick_s, now - self.tick_s)
            if self.protocol == "csv":
                if not header_sent:
                    header_sent = client.write((",".join(self._columns) + "\n").encode())
                out = self._csv_tick()
            elif state.opened and now - heard <= self.watchdog_s:
                out = self._sip_tick(state.sonar_on)
            else:
                continue
            if self.corrupt is not None:
                out = self.corrupt(self._ticks, out)
            self._ticks += 1
            if out and not client.write(out):
                return
            if self.disconnect_after is not None and len(self.served) >= self.disconnect_after:
                self.disconnect_after = None
                self._unplug()
                return

    def _unplug(self) -> None:
        """Drop the client as a pulled cable would: a pty disappears, a TCP client is hung up on."""
        if self._master is not None:
            self._stop.set()
            self.close()

    # --- what a tick sends ---------------------------------------------------------------------

    def _take_round(self) -> list[Reading]:
        if self.finished:
            return []
        self.next_round += 1
        return self.rounds[self.next_round - 1]

    def _csv_tick(self) -> bytes:
        lines = []
        for reading in self._take_round():
            fields = reading.fields()
            lines.append(",".join(field_text(name, fields[name]) for name in self._columns) + "\n")
            self._served(reading)
        return "".join(lines).encode()

    def _sip_tick(self, sonar_on: bool) -> bytes:
        readings = self._take_round() if sonar_on else []
        pose = readings[0] if readings else self._last_pose()
        self._pose = pose
        data, decoded = self.robot.sip(pose, readings)
        for reading in decoded:
            self._served(reading)
        return data

    def _last_pose(self) -> Reading:
        if self._pose is not None:
            return self._pose
        return self.rounds[0][0] if self.rounds else Reading(0.0, 0.0, 0.0, 0.0, 0, math.inf)

    def _served(self, reading: Reading) -> None:
        self.served.append(reading)
        self.sent_at_s.append(time.monotonic())


def _rounds(log: SonarLog) -> list[list[Reading]]:
    """The log's readings grouped into firing rounds (consecutive readings at one time)."""
    mounts = log.mount_x_m is not None and log.mount_y_m is not None and log.mount_yaw_rad is not None
    rounds: list[list[Reading]] = []
    last = math.nan
    for k in range(len(log)):
        mount = ((float(log.mount_x_m[k]), float(log.mount_y_m[k]), float(log.mount_yaw_rad[k]))
                 if mounts and log.mount_x_m is not None and log.mount_y_m is not None
                 and log.mount_yaw_rad is not None else None)
        reading = Reading(float(log.time_s[k]), float(log.robot_x_m[k]), float(log.robot_y_m[k]),
                          float(log.robot_theta_rad[k]), int(log.sensor[k]), float(log.range_m[k]),
                          mount, int(log.scan[k]) if log.scan is not None else None)
        if reading.time_s != last:
            rounds.append([])
            last = reading.time_s
        rounds[-1].append(reading)
    return rounds


def _columns(log: SonarLog) -> tuple[str, ...]:
    columns: tuple[str, ...] = REQUIRED_COLUMNS
    if log.mount_x_m is not None:
        columns += MOUNT_COLUMNS
    if log.scan is not None:
        columns += (SCAN_COLUMN,)
    return columns


__all__ = ["DEFAULT_ROBOT", "FAKE_PROTOCOLS", "FakeDevice", "device_run"]

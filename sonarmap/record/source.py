"""The serial port behind ``sonarmap record``: open by device path or pyserial URL, read, write.

Anything :func:`serial.serial_for_url` opens works: ``/dev/ttyUSB0``, ``COM3``,
``socket://host:port``, ``rfc2217://host:port``, ``loop://``.  Reads wait at most
``read_timeout_s`` and return what arrived (``b""`` for nothing), so the
recorder's loop keeps its own pace; a device that disappears raises
:class:`~sonarmap.record.errors.DeviceLost`, one that does not take what is
written in time :class:`~sonarmap.record.errors.WriteTimeout` (it stays open).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from types import TracebackType

import serial
import serial.tools.list_ports

from sonarmap.record.errors import DeviceError, DeviceLost, WriteTimeout

READ_CHUNK = 65536
WRITE_TIMEOUT_S = 1.0  # a write the device does not take by then is reported, not waited for


@dataclass(frozen=True)
class PortInfo:
    """One serial port the system knows: its device path and what it says it is."""

    device: str
    description: str
    hardware: str


def list_serial_ports() -> list[PortInfo]:
    """The serial ports pyserial finds (USB adapters, built-in UARTs), sorted by path."""
    ports = serial.tools.list_ports.comports()
    return sorted((PortInfo(p.device, p.description or "", p.hwid or "") for p in ports),
                  key=lambda p: p.device)


class SerialSource:
    """One serial connection; a context manager.  See the module docstring."""

    def __init__(self, url: str, baud: int = 9600, read_timeout_s: float = 0.05) -> None:
        self.url = url
        self.baud = baud
        self.read_timeout_s = read_timeout_s
        self.port: serial.SerialBase | None = None
        self._lost: DeviceLost | None = None

    def open(self) -> None:
        """Open the port; :class:`DeviceError` says why not."""
        self._lost = None
        try:
            self.port = serial.serial_for_url(self.url, baudrate=self.baud,
                                              timeout=self.read_timeout_s,
                                              write_timeout=WRITE_TIMEOUT_S)
        except (serial.SerialException, OSError, ValueError) as err:
            raise DeviceError(f"{self.url}: cannot open: {err}") from err

    @property
    def is_open(self) -> bool:
        return self.port is not None and bool(self.port.is_open)

    def read(self) -> bytes:
        """What arrived, waiting at most ``read_timeout_s`` for the first byte.

        After the first byte everything already there is read without waiting
        (timeout 0), not ``in_waiting`` bytes: pyserial's ``socket://`` says 0 or
        1 there, which made a read two bytes long.
        """
        port = self._port()
        data = b""
        try:
            data = bytes(port.read(1))
            if data:
                port.timeout = 0
                try:
                    data += bytes(port.read(READ_CHUNK))
                finally:
                    port.timeout = self.read_timeout_s
            return data
        except (serial.SerialException, OSError) as err:
            self.close()
            lost = DeviceLost(f"{self.url}: the device stopped answering: {err}")
            if data:  # the last bytes before the end still count; the loss is told next time
                self._lost = lost
                return data
            raise lost from err

    def write(self, data: bytes) -> None:
        if not data:
            return
        port = self._port()
        try:
            port.write(data)
            port.flush()
        except serial.SerialTimeoutException as err:  # flow control holding us back: still there
            raise WriteTimeout(f"{self.url}: the device did not take {len(data)} bytes within "
                               f"{WRITE_TIMEOUT_S:g} s") from err
        except (serial.SerialException, OSError) as err:
            self.close()
            raise DeviceLost(f"{self.url}: writing to the device failed: {err}") from err

    def close(self) -> None:
        port, self.port = self.port, None
        if port is not None:
            with contextlib.suppress(serial.SerialException, OSError):  # gone already
                port.close()

    def _port(self) -> serial.SerialBase:
        lost, self._lost = self._lost, None
        if lost is not None:
            raise lost
        if self.port is None:
            raise DeviceLost(f"{self.url}: not open")
        return self.port

    def __enter__(self) -> SerialSource:
        self.open()
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 trace: TracebackType | None) -> None:
        self.close()


__all__ = ["PortInfo", "SerialSource", "list_serial_ports"]

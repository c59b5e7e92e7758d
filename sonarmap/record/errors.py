"""The errors of ``sonarmap record``."""

from __future__ import annotations

from sonarmap.errors import InputError


class DeviceError(InputError):
    """Raised when a serial device or URL cannot be opened."""


class DeviceLost(DeviceError):
    """Raised when an open device stops working: unplugged, closed by the far end, an I/O error."""


class WriteTimeout(DeviceError):
    """Raised when the device does not take the bytes sent within the write timeout (still open)."""


__all__ = ["DeviceError", "DeviceLost", "WriteTimeout"]

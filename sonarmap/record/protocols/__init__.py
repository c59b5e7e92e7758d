"""Device protocols for ``sonarmap record``, chosen by name.

Each protocol is one module with one class that follows
:class:`~sonarmap.record.protocols.base.DeviceProtocol` (bytes in, readings,
problems and replies out, no I/O; its default baud rate and time stamps as class
attributes) and takes :class:`ProtocolOptions` (its own knobs, if any, under its
name in ``ProtocolOptions.settings``); a third protocol is one new module and
one entry in :data:`PROTOCOLS`.
"""

from __future__ import annotations

from sonarmap.errors import ConfigError
from sonarmap.record.protocols.arcos import ArcosProtocol
from sonarmap.record.protocols.base import (
    Decoded,
    DeviceProtocol,
    Problem,
    ProtocolOptions,
    Reading,
)
from sonarmap.record.protocols.csv_lines import CsvLineProtocol

PROTOCOLS: dict[str, type[DeviceProtocol]] = {
    "csv": CsvLineProtocol,
    "arcos": ArcosProtocol,
}


def protocol_class(name: str) -> type[DeviceProtocol]:
    """The protocol registered as ``name``; a :class:`ConfigError` lists the known ones."""
    found = PROTOCOLS.get(name)
    if found is None:
        raise ConfigError("--protocol", name, f"unknown protocol; known: {', '.join(PROTOCOLS)}")
    return found


def make_protocol(name: str, options: ProtocolOptions) -> DeviceProtocol:
    """An instance of the protocol registered as ``name`` (see :func:`protocol_class`)."""
    return protocol_class(name)(options)


__all__ = ["PROTOCOLS", "Decoded", "DeviceProtocol", "Problem", "ProtocolOptions", "Reading",
           "make_protocol", "protocol_class"]

"""Device protocols for ``sonarmap record``, chosen by name.

Each protocol is one module with one class that follows
:class:`~sonarmap.record.protocols.base.DeviceProtocol` (bytes in, readings,
problems and replies out, no I/O) and takes :class:`ProtocolOptions`; a third
protocol is one new module and one entry in :data:`PROTOCOLS`.
"""

from __future__ import annotations

from collections.abc import Callable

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

PROTOCOLS: dict[str, Callable[[ProtocolOptions], DeviceProtocol]] = {
    "csv": CsvLineProtocol,
    "arcos": ArcosProtocol,
}


def make_protocol(name: str, options: ProtocolOptions) -> DeviceProtocol:
    """The protocol registered as ``name``; a :class:`ConfigError` lists the known ones."""
    factory = PROTOCOLS.get(name)
    if factory is None:
        raise ConfigError("--protocol", name, f"unknown protocol; known: {', '.join(PROTOCOLS)}")
    return factory(options)


__all__ = ["PROTOCOLS", "Decoded", "DeviceProtocol", "Problem", "ProtocolOptions", "Reading",
           "make_protocol"]

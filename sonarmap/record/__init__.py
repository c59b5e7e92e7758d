"""``sonarmap record``: sonar readings from serial hardware into a log ``fuse`` reads.

- :mod:`~sonarmap.record.source`: the serial port (device path or pyserial URL);
- :mod:`~sonarmap.record.protocols`: the device protocols by name (``csv``,
  ``arcos``), pure parsers that tests drive without a port;
- :mod:`~sonarmap.record.validate`: the checks every reading passes;
- :mod:`~sonarmap.record.recorder`: the loop writing streaming MCAP (and CSV).
"""

from __future__ import annotations

from sonarmap.record.protocols import PROTOCOLS, ProtocolOptions, make_protocol
from sonarmap.record.recorder import Recorder, RecordOptions, RecordStats
from sonarmap.record.source import SerialSource, list_serial_ports
from sonarmap.record.validate import ReadingGuard

__all__ = ["PROTOCOLS", "ProtocolOptions", "ReadingGuard", "RecordOptions", "RecordStats",
           "Recorder", "SerialSource", "list_serial_ports", "make_protocol"]

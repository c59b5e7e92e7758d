"""Grouping readings into scans by the ring's firing scheme (§6).

"Even scans trig even transducers on the ring, the odd scans trig odd
transducers" (§6): with interlaced firing a scan is one round of the even or the
odd transducers; with sequential firing it is one round of all of them.  A log
without a ``scan`` column is split into scans where a round ends: when a
transducer fires a second time, or (interlaced) when the parity changes.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from sonarmap.config import Firing


def group_scans(sensor: npt.NDArray[np.int64], firing: Firing) -> npt.NDArray[np.int64]:
    """A scan number for each reading, counting from 0 in log order."""
    scan = np.empty(sensor.size, dtype=np.int64)
    current = 0
    fired: set[int] = set()
    parity = -1
    for k, transducer in enumerate(sensor.tolist()):
        round_over = transducer in fired or (
            firing is Firing.INTERLACED and parity >= 0 and transducer % 2 != parity
        )
        if round_over:
            current += 1
            fired.clear()
        fired.add(transducer)
        parity = transducer % 2
        scan[k] = current
    return scan

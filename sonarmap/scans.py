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
    return ScanGrouper(firing).assign(sensor)


class ScanGrouper:
    """Numbers the scans of one log read in consecutive parts: a round may span two parts."""

    def __init__(self, firing: Firing) -> None:
        self.firing = firing
        self.current = -1  # no reading yet
        self.fired: set[int] = set()
        self.parity = -1

    @property
    def count(self) -> int:
        """Scans seen so far."""
        return self.current + 1

    def assign(self, sensor: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
        """The scan number of each reading of the next part."""
        scan = np.empty(sensor.size, dtype=np.int64)
        for k, transducer in enumerate(sensor.tolist()):
            round_over = self.current < 0 or transducer in self.fired or (
                self.firing is Firing.INTERLACED and transducer % 2 != self.parity
            )
            if round_over:
                self.current += 1
                self.fired.clear()
            self.fired.add(transducer)
            self.parity = transducer % 2
            scan[k] = self.current
        return scan

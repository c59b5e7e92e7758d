"""A machine-limit estimate for the kernel: the in-cache read-modify-write roof (``make bench``).

The kernel's innermost work per cell is a read-modify-write of a float32 state
with evidence computed for that cell.  The roof is the fastest such loop this
core runs in the same process: ``state[i] += evidence[i]`` over float32 arrays
resident in L1 (2 × 16 KiB) or L2 (2 × 512 KiB), compiled by numba with the
widest vectors the CPU has, as the kernel is (:func:`sonarmap.vecmath.prefer_widest_vectors`:
LLVM's default stops at 256 bits on AVX-512 processors), repeated until it runs
:data:`MIN_SECONDS`; the faster of the two sizes, in cell updates/s.  It counts
no evidence arithmetic, no cone geometry, no cache misses on a large grid and no
per-reading overhead, so no cone update can reach it: the kernel's cells/s over
it says how much of the core's bare update rate the model's arithmetic and the
cone walk leave.  A ratio timed in the same process moves less on a busy machine
than either rate does alone.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numba
import numpy as np
import numpy.typing as npt

from sonarmap.vecmath import prefer_widest_vectors

SIZES = {"L1": 4_096, "L2": 131_072}
"""float32 cells per array (two arrays: the state and the evidence)."""
MIN_SECONDS = 0.2
REPEATS = 3


@numba.njit(cache=True)
def _add_sweeps(state: npt.NDArray[np.float32], evidence: npt.NDArray[np.float32], sweeps: int) -> None:
    prefer_widest_vectors()  # type: ignore[call-arg]  # as the kernel: 512-bit vectors where the CPU has them
    for _ in range(sweeps):
        for i in range(state.size):
            state[i] += evidence[i]


@dataclass(frozen=True)
class Roof:
    cells_per_s: dict[str, float]

    @property
    def best(self) -> float:
        return max(self.cells_per_s.values())


def measure_roof() -> Roof:
    """Cell updates/s of the read-modify-write loop at each size of :data:`SIZES`, best of 3."""
    rates = {}
    for level, size in SIZES.items():
        state = np.zeros(size, dtype=np.float32)
        evidence = np.full(size, 1e-7, dtype=np.float32)
        _add_sweeps(state, evidence, 1)  # compiles, or loads from numba's cache
        sweeps = 1
        while True:
            started = time.perf_counter()
            _add_sweeps(state, evidence, sweeps)
            took = time.perf_counter() - started
            if took >= MIN_SECONDS / REPEATS:
                break
            sweeps *= 4
        best = took
        for _ in range(REPEATS - 1):
            started = time.perf_counter()
            _add_sweeps(state, evidence, sweeps)
            best = min(best, time.perf_counter() - started)
        rates[level] = size * sweeps / best
    return Roof(rates)


def report_roof(roof: Roof, rows: list) -> None:
    """The roof, and each kernel row's cell updates/s as a fraction of it."""
    levels = ", ".join(f"{level} {rate / 1e9:.1f} G" for level, rate in roof.cells_per_s.items())
    print(f"\nmachine-limit estimate: float32 read-modify-write in cache, one core: {levels} "
          f"cell updates/s (roof {roof.best / 1e9:.1f} G)")
    print(f"{'model':<23} {'integrator':<9} {'circle':<6} {'res m':>5} {'M cells/s':>9} {'of roof':>8}")
    for row in rows:
        print(f"{row.model.value:<23} {row.method.value:<9} {'yes' if row.safety_circle else 'no':<6} "
              f"{row.resolution_m:>5.2f} {row.cells_per_s / 1e6:>9.1f} "
              f"{row.cells_per_s / roof.best:>7.1%}")

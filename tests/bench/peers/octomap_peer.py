"""OctoMap's Python bindings (PyPI ``octomap-python``): each sonar reading as a fan of rays.

OctoMap has no sonar cone (its issue #62), only rays, so a reading is inserted
the most favourable honest way its API offers: one ``OcTree.insertPointCloud``
call per reading with a fan of end points on the arc at range R, z = 0 (a 2D
slab), as many rays as it takes for neighbouring end points to be at most one
cell apart (⌈Rω/res⌉ + 1).  One call per reading lets OctoMap update each cell
of the fan once (it collects the free and occupied cells of a cloud in key sets
first); ``lazy_eval`` skips the inner nodes' update, done once at the end
(inside the timing).  OpenMP is held to one thread, like every other row; the
time is the process's CPU time, as for every row of ``make bench-peers``.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass

import numpy as np

from sonarmap.batch import BeamBatch

INSTALL_HINT = "pip install -e '.[bench-peers]' (the octomap-python wheel)"


@dataclass(frozen=True)
class OctomapRun:
    readings: int
    seconds: float
    rays: int
    leaves: int


def available() -> str | None:
    """None if the bindings import, else why not."""
    try:
        import octomap  # noqa: F401
    except ImportError as err:
        return f"octomap-python does not import ({err}): {INSTALL_HINT}"
    return None


def fan(sx: float, sy: float, yaw: float, range_m: float, beam_width_rad: float,
        resolution_m: float) -> np.ndarray:
    """End points (n x 3) of the rays that cover the reading's arc, one cell apart or closer."""
    count = math.ceil(range_m * beam_width_rad / resolution_m) + 1
    angles = yaw + np.linspace(-0.5 * beam_width_rad, 0.5 * beam_width_rad, count)
    return np.column_stack([sx + range_m * np.cos(angles), sy + range_m * np.sin(angles),
                            np.zeros(count)])


def run(batch: BeamBatch, beam_width_rad: float, resolution_m: float, repeats: int) -> OctomapRun:
    """Insert every reading of ``batch`` into a fresh OcTree ``repeats`` times; the fastest run."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")  # read when the bindings' library loads
    import octomap

    fans = [fan(batch.sensor_x_m[k], batch.sensor_y_m[k], batch.sensor_yaw_rad[k], batch.range_m[k],
                beam_width_rad, resolution_m) for k in range(len(batch))]
    origins = [np.array([batch.sensor_x_m[k], batch.sensor_y_m[k], 0.0]) for k in range(len(batch))]
    best, leaves = math.inf, 0
    for _ in range(repeats):
        tree = octomap.OcTree(resolution_m)
        started = time.process_time()
        for points, origin in zip(fans, origins, strict=True):
            tree.insertPointCloud(points, origin, lazy_eval=True)
        tree.updateInnerOccupancy()
        best = min(best, time.process_time() - started)
        leaves = tree.getNumLeafNodes()
    return OctomapRun(len(batch), best, sum(len(points) for points in fans), leaves)

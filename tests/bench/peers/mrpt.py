"""MRPT's C++ sonar insertion through ``mrpt_sonar.cpp``, built with cmake into ``out/``.

MRPT comes from Debian (``apt-get install -y libmrpt-maps-dev``, 2.5.x); the harness
is built once per checkout into ``out/bench-peers-build`` and fed the benchmark's
readings through a file of float64s (sensor x, y, yaw, range per reading).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sonarmap.batch import BeamBatch
from sonarmap.config import SensorConfig

HERE = Path(__file__).resolve().parent
BUILD = HERE.parents[2] / "out" / "bench-peers-build"
INSTALL_HINT = "apt-get install -y libmrpt-maps-dev cmake g++"
ROOM_BOUNDS_M = (-9.0, 19.0)
"""The grid MRPT is given, both axes: the 10 m room, the 7 m beams and MRPT's 15-cell growth margin."""


class Unavailable(RuntimeError):
    """The peer cannot run here; the message says why and how to fix it."""


@dataclass(frozen=True)
class MrptRun:
    readings: int
    seconds: float  # the process's CPU time
    changed_cells: int


def build() -> Path:
    """The harness binary, (re)built with cmake if its source is newer; Unavailable if it cannot be."""
    if shutil.which("cmake") is None or shutil.which("g++") is None:
        raise Unavailable(f"cmake and g++ are needed to build the MRPT harness: {INSTALL_HINT}")
    binary = BUILD / "mrpt_sonar"
    steps = [["cmake", "-S", str(HERE), "-B", str(BUILD), "-DCMAKE_BUILD_TYPE=Release"],
             ["cmake", "--build", str(BUILD)]]
    for step in steps:
        done = subprocess.run(step, capture_output=True, text=True, check=False)
        if done.returncode != 0:
            hint = (f"MRPT's development files are missing: {INSTALL_HINT}"
                    if "mrpt" in done.stderr.lower() else "see the output above")
            raise Unavailable(f"{' '.join(step)} failed:\n{done.stdout}{done.stderr}\n{hint}")
    return binary


def run(binary: Path, batch: BeamBatch, sensors: SensorConfig, resolution_m: float,
        repeats: int) -> MrptRun:
    """Insert every reading of ``batch`` into a fresh MRPT grid ``repeats`` times; the fastest (CPU time)."""
    lo, hi = ROOM_BOUNDS_M
    with tempfile.TemporaryDirectory() as temp:
        readings = Path(temp) / "readings.f64"
        columns = (batch.sensor_x_m, batch.sensor_y_m, batch.sensor_yaw_rad, batch.range_m)
        np.ascontiguousarray(np.column_stack(columns), dtype="<f8").tofile(readings)
        command = [str(binary), str(readings), repr(resolution_m), repr(sensors.beam_width_rad),
                   repr(sensors.min_range_m), repr(sensors.max_range_m),
                   repr(lo), repr(hi), repr(lo), repr(hi), str(repeats)]
        done = subprocess.run(command, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} failed: {done.stderr}")
    result = json.loads(done.stdout)
    return MrptRun(result["readings"], result["cpu_seconds"], result["changed_cells"])

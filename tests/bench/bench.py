"""Kernel throughput against the vectorised-numpy baseline (``make bench``).

The workload of the "Speed" facts the project measures against: a robot at
random poses in a 10 m × 10 m room, the default ring (20 sonars 18° apart, 30°
beams, 0.2-7.0 m), each range the distance along the beam axis to the walls.
For every beam model × integrator and resolution, the compiled cone walker of
:mod:`sonarmap.sweep` and :mod:`numpy_baseline` integrate the same readings
into the same fitted grid, one thread, in one process; readings/s is comparable
across reading counts, so the slow baseline runs on fewer readings.

Targets (issue 7's; reported, never enforced), for every model × integrator, one
core: more readings/s than MRPT's C++ sonar insertion on this workload (at least
700,000 at 0.1 m, 340,000 at 0.05 m, 50,000 at 0.02 m; ``make bench-peers`` runs
MRPT itself), and at least 50 times the numpy baseline.

Then the I/O rows: reading the same readings from a CSV log and from a native
MCAP recording (readings/s, and as ratios to the CSV reader and to a bare
``json.loads`` of the recording's messages, the floor of any JSON reader; the
CSV reader also as a ratio to its per-row reference parser and to a bare
``bytes.split`` of the file into fields, the floor of any reader that makes a
Python object a field), and
writing map.mcap (beams/s, and as a ratio to ``json.dumps`` of the scene's dicts,
the encoding it replaced).  Ratios to a baseline timed in the same process hold
still on a busy machine, where absolute rates do not.

Last, memory: the peak resident set of ``sonarmap fuse`` (a child process, every
output written) on native MCAP logs of 10^5, 3 x 10^5 and 10^6 readings, and the
bytes per reading each log costs beyond the next smaller one's.  Fusion holds a
few chunks of readings at a time (:data:`sonarmap.io.CHUNK_READINGS`: the one
being fused and its context; map.mcap takes each chunk's beams as they are
fused), so memory grows up to a few chunks' worth (10^5 readings are one chunk)
and no further: from 3 x 10^5 to 10^6 the figure should stay near zero, and a
growing one means something keeps every reading.

Two more sections live in their own modules: after the kernel table, each row's
cells/s as a fraction of the in-cache read-modify-write roof (:mod:`roof`); at
the end, the growth table and the peak memory of a 10^7-reading log over a
200 m × 200 m site (:mod:`scale`, on :mod:`site_log`'s synthetic drive;
``--scale-max N`` leaves out the logs longer than N readings).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np
from jobs_bench import jobs_table
from numpy_baseline import numpy_sweep
from roof import measure_roof, report_roof
from scale import FULL_SIZES, QUICK_SIZES, measure_scale, progress, report_scale

from sonarmap.batch import BeamBatch, beams_from_logs
from sonarmap.config import BeamModelName, Config, IntegratorName, SensorConfig, load_config
from sonarmap.grid import GridGeometry, grid_for
from sonarmap.heuristics.safety_circle import safe_radii
from sonarmap.integrate import kernel_constants
from sonarmap.integrators import INTEGRATORS
from sonarmap.io import CHUNK_READINGS, LogOptions, read_log
from sonarmap.io.csv_log import iter_csv_log
from sonarmap.io.csv_writer import write_csv_log
from sonarmap.io.map_mcap import write_map_mcap
from sonarmap.io.mcap_records import McapReadReport, iter_mcap_messages
from sonarmap.io.native_mcap import write_native_mcap
from sonarmap.io.scene_update import McapTimes, beam_updates, encode_json
from sonarmap.readings import SonarLog
from sonarmap.ring import ring_mounts
from sonarmap.sector import sector_bounds
from sonarmap.sweep import Sweep, build_sweep, whole_grid

ROOM_M = 10.0
WALL_CLEARANCE_M = 0.5  # robot centres stay this far from the walls, so the ring is inside
TARGET_READINGS_PER_S = {0.1: 700e3, 0.05: 340e3, 0.02: 50e3}
"""The readings/s issue 7 quotes for MRPT on this workload and this class of machine, per cell size
(``make bench-peers`` times MRPT itself in one run with sonarmap, which is the comparison that
counts: on the development machine MRPT 2.5.8 runs faster than these, see README, Peers)."""
TARGET_RATIO = 50.0
REPEATS = 3


@dataclass(frozen=True)
class Plan:
    """How much work one run does: readings generated, kernel seconds, baseline readings."""

    readings: int
    kernel_min_s: float
    numpy_readings: dict[float, int]
    io_readings: int
    memory_readings: tuple[int, ...]


FULL = Plan(400_000, 0.5, {0.1: 500, 0.05: 200, 0.02: 100}, 100_000,
            (100_000, 300_000, 1_000_000))
QUICK = Plan(5_000, 0.01, {0.1: 20, 0.05: 10, 0.02: 5}, 2_000, (2_000, 20_000))
TARGET_NATIVE_READINGS_PER_S = 150e3


def room_workload(readings: int, sensors: SensorConfig, seed: int = 0) -> BeamBatch:
    """``readings`` echoes of the ring at random poses in the room, world frame, in firing order.

    Each range is the distance from the transducer to the first wall along its
    axis, clipped to [min_range, max_range]; every reading is an echo (weights 1).
    """
    rng = np.random.default_rng(seed)
    poses = math.ceil(readings / sensors.count)
    robot_x, robot_y = rng.uniform(WALL_CLEARANCE_M, ROOM_M - WALL_CLEARANCE_M, (2, poses, 1))
    theta = rng.uniform(-math.pi, math.pi, (poses, 1))
    mount_x, mount_y, mount_yaw = ring_mounts(sensors)
    cos_t, sin_t = np.cos(theta), np.sin(theta)
    sensor_x = robot_x + cos_t * mount_x - sin_t * mount_y
    sensor_y = robot_y + sin_t * mount_x + cos_t * mount_y
    yaw = theta + mount_yaw
    ux, uy = np.cos(yaw), np.sin(yaw)
    with np.errstate(divide="ignore"):  # an axis parallel to a pair of walls meets them at inf
        to_x_wall = np.where(ux > 0, ROOM_M - sensor_x, sensor_x) / np.abs(ux)
        to_y_wall = np.where(uy > 0, ROOM_M - sensor_y, sensor_y) / np.abs(uy)
    range_m = np.clip(np.minimum(to_x_wall, to_y_wall), sensors.min_range_m, sensors.max_range_m)
    ones = np.ones_like(range_m)
    robot_x, robot_y = np.broadcast_to(robot_x, yaw.shape), np.broadcast_to(robot_y, yaw.shape)
    no_safety_circle = np.full_like(range_m, np.inf)
    columns = (sensor_x, sensor_y, yaw, range_m, ones, ones, robot_x, robot_y, no_safety_circle)
    return BeamBatch(*(column.ravel()[:readings] for column in columns))


def with_safety_circle(batch: BeamBatch, sensors: SensorConfig, window_s: float) -> BeamBatch:
    """``batch`` with the safety circle's M of every reading, each pose a scan 1 s after the last."""
    transducer = np.arange(len(batch), dtype=np.int64) % sensors.count
    time_s = (np.arange(len(batch)) // sensors.count).astype(np.float64)
    safe = safe_radii(time_s, transducer, batch.sensor_x_m, batch.sensor_y_m, batch.sensor_yaw_rad,
                      batch.range_m, sensors.min_range_m, sensors.max_range_m,
                      sensors.beam_width_rad, window_s)
    return dataclasses.replace(batch, safe_radius_m=safe)


def room_grid(batch: BeamBatch, config: Config, resolution_m: float) -> GridGeometry:
    """The grid ``fuse`` would fit around every beam of ``batch`` at ``resolution_m``."""
    grid_config = dataclasses.replace(config.grid, resolution_m=resolution_m)
    bounds = sector_bounds(batch, config.sensors.beam_width_rad, config.sensors.max_error_m)
    return grid_for(grid_config, bounds)


CLOCK: Callable[[], float] = time.perf_counter
"""What :func:`best_seconds` reads: wall time (``make bench-peers`` sets the process's CPU time)."""


def best_seconds(call: Callable[[], int], repeats: int = REPEATS) -> tuple[float, int]:
    """The fastest of ``repeats`` calls, in seconds of :data:`CLOCK`, and what the call returned."""
    best, result = math.inf, 0
    for _ in range(repeats):
        started = CLOCK()
        result = call()
        best = min(best, CLOCK() - started)
    return best, result


@dataclass(frozen=True)
class Row:
    """One line of the table."""

    model: BeamModelName
    method: IntegratorName
    safety_circle: bool
    resolution_m: float
    kernel_readings: int
    kernel_s: float
    kernel_cells: int
    numpy_readings: int
    numpy_s: float

    @property
    def cells_per_s(self) -> float:
        return self.kernel_cells / self.kernel_s

    @property
    def ratio(self) -> float:
        return (self.kernel_readings / self.kernel_s) / (self.numpy_readings / self.numpy_s)


def measure(model: BeamModelName, method: IntegratorName, safety_circle: bool,
            resolution_m: float, batch: BeamBatch, config: Config, plan: Plan) -> Row:
    """Time the kernel and the numpy baseline on one grid, each best of :data:`REPEATS`."""
    grid = room_grid(batch, config, resolution_m)
    place = (grid.origin_x_m, grid.origin_y_m, grid.resolution_m)
    constants = kernel_constants(config)

    def runner(sweep: Sweep, part: BeamBatch) -> Callable[[], int]:
        state = INTEGRATORS[method].create(grid.height, grid.width)
        arrays = [getattr(part, name) for name in BeamBatch.__dataclass_fields__]
        window = whole_grid(state)
        return lambda: int(sweep(state, *place, *arrays, *constants, *window))

    kernel = build_sweep(model, method, safety_circle)
    runner(kernel, batch[:0])()  # compiles, or loads from numba's cache
    probe = min(len(batch), 1_000)
    probe_s, _ = best_seconds(runner(kernel, batch[:probe]), 1)
    count = min(len(batch), max(probe, math.ceil(probe * 1.2 * plan.kernel_min_s / probe_s)))
    kernel_s, kernel_cells = best_seconds(runner(kernel, batch[:count]))
    numpy_count = plan.numpy_readings[resolution_m]
    numpy_s, _ = best_seconds(runner(numpy_sweep(model, method), batch[:numpy_count]))
    return Row(model, method, safety_circle, resolution_m, count, kernel_s, kernel_cells,
               numpy_count, numpy_s)


def report(rows: list[Row], default: tuple[BeamModelName, IntegratorName, bool]) -> None:
    """Print the table, each row marked against both targets, and the default model's verdict."""
    print(f"{'model':<23} {'integrator':<9} {'circle':<6} {'res m':>5} {'cells/rd':>8} "
          f"{'kernel rd/s':>12} {'M cells/s':>9} {'numpy rd/s':>10} {'ratio':>6}  >quoted >=50x")
    for row in rows:
        print(f"{row.model.value:<23} {row.method.value:<9} {'yes' if row.safety_circle else 'no':<6} "
              f"{row.resolution_m:>5.2f} "
              f"{row.kernel_cells / row.kernel_readings:>8.0f} "
              f"{row.kernel_readings / row.kernel_s:>12,.0f} {row.cells_per_s / 1e6:>9.1f} "
              f"{row.numpy_readings / row.numpy_s:>10,.0f} {row.ratio:>6.1f}  "
              f"{_mark(_beats_quoted(row)):<6}  "
              f"{_mark(row.ratio >= TARGET_RATIO)}")
    print("cells: every cell of each beam, as summary.json's cells_updated; with the confined safety "
          "circle and no decay, those of a beam's gap (about two thirds) need no update and get none")
    kernel_counts = sorted(row.kernel_readings for row in rows)
    numpy_counts = sorted(row.numpy_readings for row in rows)
    print(f"best of {REPEATS}: kernel over {kernel_counts[0]:,}-{kernel_counts[-1]:,} readings "
          f"(fastest repeat {min(row.kernel_s for row in rows):.2f} s), numpy over "
          f"{numpy_counts[0]:,}-{numpy_counts[-1]:,}")
    circle = " + safety circle" if default[2] else ""
    print(f"\ntargets for the default model ({default[0].value} + {default[1].value}{circle}): "
          f"more readings/s on one core than the figures issue 7 quotes for MRPT ("
          f"{', '.join(f'{rate:,.0f} at {res} m' for res, rate in TARGET_READINGS_PER_S.items())}), "
          f">= {TARGET_RATIO:.0f}x the numpy baseline; `make bench-peers` times MRPT itself")
    for row in rows:
        if (row.model, row.method, row.safety_circle) == default:
            print(f"  {row.resolution_m:.2f} m: {row.kernel_readings / row.kernel_s:,.0f} readings/s "
                  f"({_mark(_beats_quoted(row))}), {row.ratio:.1f}x numpy "
                  f"({_mark(row.ratio >= TARGET_RATIO)})")


def _beats_quoted(row: Row) -> bool:
    return row.kernel_readings / row.kernel_s > TARGET_READINGS_PER_S[row.resolution_m]


def _mark(met: bool) -> str:
    return "met" if met else "MISSED"


def room_log(readings: int, sensors: SensorConfig, seed: int = 0) -> SonarLog:
    """``readings`` of the ring at random poses in the room as a log, 0.1 s a scan of the ring."""
    rng = np.random.default_rng(seed)
    index = np.arange(readings)
    poses = math.ceil(readings / sensors.count)
    x, y = rng.uniform(WALL_CLEARANCE_M, ROOM_M - WALL_CLEARANCE_M, (2, poses))
    theta = rng.uniform(-math.pi, math.pi, poses)
    pose = index // sensors.count
    range_m = np.round(rng.uniform(sensors.min_range_m, sensors.max_range_m, readings), 3)
    return SonarLog("bench", pose * 0.1, x[pose], y[pose], theta[pose], index % sensors.count,
                    range_m)


@dataclass(frozen=True)
class IoRow:
    """One I/O line: what was timed, over how many items, and its baseline."""

    what: str
    unit: str
    items: int
    seconds: float
    baseline: str
    baseline_seconds: float

    @property
    def ratio(self) -> float:
        return self.baseline_seconds / self.seconds


def measure_io(plan: Plan, config: Config) -> list[IoRow]:
    """Read a CSV log and a native MCAP of the same readings; fuse it and write its map.mcap."""
    from sonarmap.fuse import fuse

    options = LogOptions(sensor_count=config.sensors.count)
    log = room_log(plan.io_readings, config.sensors)
    with tempfile.TemporaryDirectory() as temp:
        csv_path = write_csv_log(f"{temp}/room.csv", log)
        mcap_path = write_native_mcap(f"{temp}/room.mcap", log)
        messages = [m.data for m in iter_mcap_messages(mcap_path, McapReadReport())]
        csv_s, _ = best_seconds(lambda: len(read_log(csv_path, options)))
        rows_s, _ = best_seconds(lambda: sum(len(chunk) for chunk in iter_csv_log(
            Path(csv_path), options, CHUNK_READINGS, by_blocks=False)))
        split_s, _ = best_seconds(lambda: len(Path(csv_path).read_bytes().replace(b"\n", b",")
                                              .split(b",")))
        mcap_s, _ = best_seconds(lambda: len(read_log(mcap_path, options)))
        loads_s, _ = best_seconds(lambda: len([json.loads(data) for data in messages]))
        result = fuse([mcap_path], config)
        beams = beams_from_logs([read_log(mcap_path, options)], config)[1]
        times = McapTimes.of(result.time_span_s)
        write_s, _ = best_seconds(lambda: write_map_mcap(Path(temp) / "map.mcap", result, beams)
                                  or 0)
        dumps_s, _ = best_seconds(lambda: sum(len(encode_json(update))
                                              for _, update in beam_updates(beams, times)))
    n = len(log)
    return [IoRow("read_log CSV", "readings", n, csv_s, "CSV", csv_s),
            IoRow("read_log CSV", "readings", n, csv_s, "CSV row by row", rows_s),
            IoRow("read_log CSV", "readings", n, csv_s, "bytes.split of the file", split_s),
            IoRow("read_log native MCAP", "readings", n, mcap_s, "CSV", csv_s),
            IoRow("json.loads of its messages", "readings", n, loads_s, "CSV", csv_s),
            IoRow("read_log native MCAP", "readings", n, mcap_s, "json.loads", loads_s),
            IoRow("write map.mcap (all topics)", "beams", len(beams.batch), write_s,
                  "json.dumps beam dicts", dumps_s)]


def report_io(rows: list[IoRow]) -> None:
    """Print the I/O table and the native reader's target."""
    print(f"\n{'I/O':<29} {'items':>8} {'items/s':>10}  {'baseline':<22} {'ratio':>6}")
    for row in rows:
        print(f"{row.what:<29} {row.items:>8,} {row.items / row.seconds:>10,.0f}  "
              f"{row.baseline:<22} {row.ratio:>6.2f}")
    native = next(row for row in rows if row.what == "read_log native MCAP")
    rate = native.items / native.seconds
    print(f"target: read_log of a native MCAP >= {TARGET_NATIVE_READINGS_PER_S:,.0f} readings/s: "
          f"{rate:,.0f} ({_mark(rate >= TARGET_NATIVE_READINGS_PER_S)})")


@dataclass(frozen=True)
class MemoryRow:
    """Peak resident set of one ``sonarmap fuse`` run."""

    readings: int
    peak_bytes: int
    seconds: float


def measure_memory(plan: Plan, config: Config) -> list[MemoryRow]:
    """``sonarmap fuse`` of a native MCAP room log of each of ``plan.memory_readings`` readings."""
    rows = []
    with tempfile.TemporaryDirectory() as temp:
        for readings in plan.memory_readings:
            log = write_native_mcap(f"{temp}/room_{readings}.mcap", room_log(readings, config.sensors))
            command = [str(Path(sys.executable).with_name("sonarmap")), "fuse", str(log),
                       "--out", f"{temp}/out_{readings}", "--quiet"]
            started = time.perf_counter()
            peak_bytes = peak_rss_bytes(command, Path(temp) / "stderr.txt")
            rows.append(MemoryRow(readings, peak_bytes, time.perf_counter() - started))
            log.unlink()
    return rows


def peak_rss_bytes(command: list[str], stderr_path: Path) -> int:
    """Run ``command``; its peak resident set, bytes.

    A process forked from this one inherits its memory's high-water mark (Linux keeps
    it across ``exec``), so the bench's own peak would count: a small launcher
    (:data:`_LAUNCHER`) runs ``command`` and reports that child's ``os.wait4`` usage.
    """
    with open(stderr_path, "wb") as stderr:
        launched = subprocess.run([sys.executable, "-c", _LAUNCHER, *command], stdout=subprocess.PIPE,
                                  stderr=stderr, check=False)
    status, maxrss = (int(word) for word in launched.stdout.split())
    if launched.returncode != 0 or status != 0:
        raise RuntimeError(f"{' '.join(command)} failed: {stderr_path.read_text()}")
    return maxrss * (1 if sys.platform == "darwin" else 1024)  # Linux counts KiB


_LAUNCHER = """\
import os, subprocess, sys
child = subprocess.Popen(sys.argv[1:], stdout=subprocess.DEVNULL)
_, status, usage = os.wait4(child.pid, 0)
print(os.waitstatus_to_exitcode(status), usage.ru_maxrss)
"""


def report_memory(rows: list[MemoryRow]) -> None:
    """Print each run's peak and what each reading beyond the previous run's costs."""
    print(f"\n{'sonarmap fuse, native MCAP':<29} {'readings':>10} {'peak MB':>8} {'seconds':>8}  "
          f"B/reading beyond the previous")
    for previous, row in zip([None, *rows], rows, strict=False):
        growth = "-" if previous is None else (
            f"{(row.peak_bytes - previous.peak_bytes) / (row.readings - previous.readings):,.0f}")
        print(f"{'':<29} {row.readings:>10,} {row.peak_bytes / 1e6:>8,.0f} {row.seconds:>8.1f}  "
              f"{growth}")


def main() -> None:
    parser = argparse.ArgumentParser(description="Kernel throughput against a numpy baseline.")
    parser.add_argument("--quick", action="store_true", help="a smoke run with tiny counts")
    parser.add_argument("--scale-max", type=int, default=None, metavar="N",
                        help="fuse site logs of at most N readings in the growth table (default: all)")
    parser.add_argument("--jobs-only", action="store_true", help="print the --jobs table only")
    args = parser.parse_args()
    plan = QUICK if args.quick else FULL
    # one core: the kernel is serial today; this keeps it so should it ever use prange
    numba.set_num_threads(1)
    config = load_config()
    plain = room_workload(plan.readings, config.sensors)
    circled = with_safety_circle(plain, config.sensors, config.safety_circle.window_s)
    if args.jobs_only:
        jobs_table(plan is FULL, config, circled, room_grid)
        return
    progress("kernel vs numpy, every model x integrator ...")
    rows = [measure(model, method, safety, resolution_m, circled if safety else plain, config, plan)
            for resolution_m in plan.numpy_readings
            for safety in (False, True)
            for model in BeamModelName for method in IntegratorName]
    report(rows, (config.beam.model, config.integrator.method, config.safety_circle.enabled))
    report_roof(measure_roof(), rows)
    progress("--jobs, I/O, memory ...")
    jobs_table(plan is FULL, config, circled, room_grid)
    report_io(measure_io(plan, config))
    report_memory(measure_memory(plan, config))
    sizes = tuple(n for n in (QUICK_SIZES if args.quick else FULL_SIZES)
                  if args.scale_max is None or n <= args.scale_max)
    report_scale(measure_scale(sizes, config.sensors))
    from dask_bench import measure_dask, report_dask  # Dask LocalCluster vs one process
    report_dask(*measure_dask(plan is QUICK, room_log))


if __name__ == "__main__":
    main()

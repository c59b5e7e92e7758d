"""sonarmap against the peers that install here, one core, one run (``make bench-peers``).

The workload is ``make bench``'s (:func:`bench.room_workload`: a 10 m × 10 m room,
the default ring of 20 sonars 18° apart, 30° beams, 0.2-7.0 m, random poses,
every reading an echo), at 0.1, 0.05 and 0.02 m cells.  Every peer gets the same
readings (a prefix, sized so that each takes about a second) and sonarmap's ratio
to each is taken from the same run, each resolution's rows one after another.
Every row is timed in the process's CPU time (best of 3), not wall time: on a
shared machine the time spent waiting for a core drops out, which wall-clock
ratios of rows timed in turn do not survive; what a neighbour's load does to the
caches stays in.

- MRPT's C++ sonar insertion (:mod:`mrpt`), a uniform cone with integer
  log-odds: less work per cell than the paper's models, the speed to beat;
- OctoMap's Python bindings (:mod:`octomap_peer`), a fan of rays per reading;
- the vectorised numpy cone update (:mod:`numpy_baseline`) and a plain numba
  loop over the cone's bounding box (:mod:`numba_bbox`).

sonarmap's rows are the default config (exponential + Bayes + safety circle) and
exponential + Bayes without heuristics (the update the numpy and numba rows make).
A peer that cannot run here is reported with the reason and how to install it.
Not part of ``make test`` or CI.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))  # tests/bench: bench, numpy_baseline

import bench  # noqa: E402
import mrpt  # noqa: E402
import numba  # noqa: E402
import octomap_peer  # noqa: E402
from bench import (  # noqa: E402
    FULL,
    QUICK,
    Row,
    best_seconds,
    measure,
    room_grid,
    room_workload,
    with_safety_circle,
)
from numba_bbox import bbox_sweep  # noqa: E402

from sonarmap.batch import BeamBatch  # noqa: E402
from sonarmap.config import BeamModelName, Config, IntegratorName, load_config  # noqa: E402
from sonarmap.integrators import INTEGRATORS  # noqa: E402

RESOLUTIONS_M = (0.1, 0.05, 0.02)
READINGS = {"mrpt": {0.1: 300_000, 0.05: 150_000, 0.02: 40_000},
            "octomap": {0.1: 3_000, 0.05: 600, 0.02: 100},
            "numba bbox": {0.1: 30_000, 0.05: 8_000, 0.02: 1_200}}
QUICK_READINGS = {peer: {res: max(10, n // 100) for res, n in counts.items()}
                  for peer, counts in READINGS.items()}
REPEATS = 3


@dataclass(frozen=True)
class PeerRow:
    peer: str
    resolution_m: float
    readings: int
    seconds: float
    note: str = ""

    @property
    def rate(self) -> float:
        return self.readings / self.seconds


def numba_bbox_row(batch: BeamBatch, config: Config, resolution_m: float, readings: int) -> PeerRow:
    """The plain numba loop on the kernel's fitted grid, best of :data:`REPEATS` (compiled first)."""
    grid = room_grid(batch, config, resolution_m)
    part = batch[:readings]

    def call(part: BeamBatch) -> int:
        state = INTEGRATORS[IntegratorName.BAYES].create(grid.height, grid.width)
        return int(bbox_sweep(state, grid.origin_x_m, grid.origin_y_m, grid.resolution_m,
                              part.sensor_x_m, part.sensor_y_m, part.sensor_yaw_rad, part.range_m,
                              part.empty_weight, part.occ_weight, config.sensors.beam_width_rad,
                              config.sensors.max_error_m, config.integrator.max_confidence))

    call(batch[:1])
    seconds, cells = best_seconds(lambda: call(part), REPEATS)
    return PeerRow("numba bbox loop (exp. + Bayes)", resolution_m, readings, seconds,
                   f"{cells / readings:,.0f} cells/reading")


def peers_available(missing: list[str]) -> tuple[Path | None, bool]:
    """The MRPT harness (built) and whether OctoMap imports; why a peer cannot run goes to ``missing``."""
    try:
        binary: Path | None = mrpt.build()
    except mrpt.Unavailable as err:
        binary = None
        missing.append(f"MRPT: {err}")
    octomap_missing = octomap_peer.available()
    if octomap_missing:
        missing.append(f"OctoMap: {octomap_missing}")
    return binary, octomap_missing is None


def peer_rows(batch: BeamBatch, config: Config, resolution_m: float, counts: dict[str, dict[float, int]],
              binary: Path | None, octomap: bool) -> list[PeerRow]:
    """MRPT, OctoMap (those that can run) and the numba loop at one resolution."""
    rows: list[PeerRow] = []
    if binary is not None:
        done = mrpt.run(binary, batch[:counts["mrpt"][resolution_m]], config.sensors, resolution_m,
                        REPEATS)
        rows.append(PeerRow("MRPT 2.5 C++ (uniform cone)", resolution_m, done.readings,
                            done.seconds, f"{done.changed_cells:,} cells changed"))
    if octomap:
        done_o = octomap_peer.run(batch[:counts["octomap"][resolution_m]],
                                  config.sensors.beam_width_rad, resolution_m, REPEATS)
        rows.append(PeerRow("OctoMap Python (ray fans)", resolution_m, done_o.readings,
                            done_o.seconds, f"{done_o.rays / done_o.readings:.0f} rays/reading"))
    rows.append(numba_bbox_row(batch, config, resolution_m, counts["numba bbox"][resolution_m]))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description="sonarmap against MRPT, OctoMap, numpy and numba.")
    parser.add_argument("--quick", action="store_true", help="a smoke run with tiny counts")
    args = parser.parse_args()
    plan = QUICK if args.quick else FULL
    counts = QUICK_READINGS if args.quick else READINGS
    numba.set_num_threads(1)
    bench.CLOCK = time.process_time
    config = load_config()
    started = time.perf_counter()
    missing: list[str] = []
    binary, octomap = peers_available(missing)
    plain = room_workload(plan.readings, config.sensors)
    circled = with_safety_circle(plain, config.sensors, config.safety_circle.window_s)
    default = (config.beam.model, config.integrator.method, config.safety_circle.enabled)
    ours: dict[float, tuple[Row, Row]] = {}
    rows: list[PeerRow] = []
    for resolution_m in RESOLUTIONS_M:  # sonarmap, then the peers, at each resolution: close in time
        print(f"  {resolution_m} m ...", file=sys.stderr, flush=True)
        ours[resolution_m] = (
            measure(*default, resolution_m, circled if default[2] else plain, config, plan),
            measure(BeamModelName.EXPONENTIAL, IntegratorName.BAYES, False, resolution_m, plain,
                    config, plan))
        rows += peer_rows(plain, config, resolution_m, counts, binary, octomap)
    report(ours, rows, missing)
    print(f"\n(one core, CPU seconds, best of {REPEATS}; {time.perf_counter() - started:.0f} s in all)")


def report(ours: dict[float, tuple[Row, Row]], rows: list[PeerRow], missing: list[str]) -> None:
    """Per resolution: sonarmap's two rows, then each peer with sonarmap's ratios to it."""
    print(f"\n{'res m':>5}  {'implementation':<46} {'readings':>8} {'readings/s':>11} "
          f"{'default/x':>9} {'exp+B/x':>8}  note")
    for resolution_m in RESOLUTIONS_M:
        default, exponential = ours[resolution_m]
        kernel = [(f"sonarmap default ({default.model.value} + {default.method.value} + circle)",
                   default), ("sonarmap exponential + Bayes", exponential)]
        lines = [(name, row.kernel_readings, row.kernel_readings / row.kernel_s,
                  f"{row.kernel_cells / row.kernel_readings:,.0f} cells/reading")
                 for name, row in kernel]
        lines.append(("numpy cone (exponential + Bayes)", exponential.numpy_readings,
                      exponential.numpy_readings / exponential.numpy_s, "numpy_baseline.py"))
        lines += [(row.peer, row.readings, row.rate, row.note)
                  for row in rows if row.resolution_m == resolution_m]
        ours_default = default.kernel_readings / default.kernel_s
        ours_exp = exponential.kernel_readings / exponential.kernel_s
        for name, readings, rate, note in lines:
            print(f"{resolution_m:>5.2f}  {name:<46} {readings:>8,} {rate:>11,.0f} "
                  f"{ours_default / rate:>8.2f}x {ours_exp / rate:>7.2f}x  {note}")
    print("default/x, exp+B/x: sonarmap's readings/s (default config; exponential + Bayes without "
          "heuristics) over that row's, same run")
    for reason in missing:
        print(f"not run: {reason}")


if __name__ == "__main__":
    main()

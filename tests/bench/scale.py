"""Fusion at scale: the linear-growth table and the peak memory of a 10^7-reading log (``make bench``).

One synthetic warehouse drive (:mod:`site_log`: 200 m × 200 m, a lawnmower path,
the default ring against walls, shelves and pillars) is written once as CSV logs
of its first 10^4, 10^5, 10^6 and 10^7 readings, and each is fused by
``sonarmap fuse`` at 0.05 m cells with the default config, in a child process
under ``/usr/bin/time -v``: the whole path — reading the log twice, the survey,
the chunks and their heuristics, the kernel, every output file.  Per log it
prints the wall time, readings/s, the time per reading as a multiple of the
smallest log's (a fixed cost — start-up, numba's cache — makes the small logs
dearer per reading, so this falls, then should stay flat), the marginal time per
reading between consecutive logs (flat if the cost is linear: a super-linear
cost anywhere shows as growth here), the kernel's share and the peak resident
set ("Maximum resident set size").  The 10^7 log's peak is the memory row, with
its target of < 2 GB.  Ratios between rows of one run hold better than absolute
times on a shared machine; the grid grows with the area driven, as the path
covers the site.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from site_log import SITE_M, write_site_logs

from sonarmap.config import SensorConfig

FULL_SIZES = (10**4, 10**5, 10**6, 10**7)
QUICK_SIZES = (10**3, 10**4, 3 * 10**4)
RESOLUTION_M = 0.05
TARGET_PEAK_BYTES = 2e9
TIME = "/usr/bin/time"


@dataclass(frozen=True)
class ScaleRow:
    """One ``sonarmap fuse`` run of the site log."""

    readings: int
    seconds: float
    peak_bytes: int
    kernel_seconds: float
    grid_cells: int
    log_bytes: int


def progress(message: str) -> None:
    print(f"  [{time.strftime('%H:%M:%S')}] {message}", file=sys.stderr, flush=True)


def measure_scale(sizes: tuple[int, ...], sensors: SensorConfig) -> list[ScaleRow]:
    """Write the site logs (one pass), then fuse each in a child process; one row per log."""
    if not Path(TIME).exists():
        raise RuntimeError(f"{TIME} is missing (GNU time, for the peak memory): apt-get install -y time")
    sonarmap = str(Path(sys.executable).with_name("sonarmap"))
    rows = []
    with tempfile.TemporaryDirectory() as temp:
        paths = {n: Path(temp) / f"site_{n}.csv" for n in sizes}
        progress(f"writing the site logs ({max(sizes):,} readings, CSV) ...")
        started = time.perf_counter()
        write_site_logs(paths, sensors)
        progress(f"written in {time.perf_counter() - started:.0f} s")
        warm = Path(temp) / "warm-up"  # loads numba's cache and the imports into the page cache
        _fuse(sonarmap, paths[min(sizes)], warm)
        shutil.rmtree(warm)
        for readings, log in paths.items():
            out = Path(temp) / f"out_{readings}"
            progress(f"sonarmap fuse, {readings:,} readings ...")
            started = time.perf_counter()
            time_output = _fuse(sonarmap, log, out)
            seconds = time.perf_counter() - started
            summary = json.loads((out / "summary.json").read_text())
            grid = summary["grid"]
            rows.append(ScaleRow(readings, seconds, _max_rss_bytes(time_output),
                                 summary["kernel_seconds"], grid["width"] * grid["height"],
                                 log.stat().st_size))
            progress(f"{seconds:.0f} s, peak {rows[-1].peak_bytes / 1e6:,.0f} MB")
            shutil.rmtree(out)
            log.unlink()
    return rows


def _fuse(sonarmap: str, log: Path, out: Path) -> str:
    """``sonarmap fuse LOG --out OUT`` at :data:`RESOLUTION_M` under ``time -v``; time's report."""
    command = [TIME, "-v", sonarmap, "fuse", str(log), "--out", str(out), "--quiet",
               "--set", f"grid.resolution_m={RESOLUTION_M}"]
    done = subprocess.run(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                          check=False)
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} failed:\n{done.stderr}")
    return done.stderr


def _max_rss_bytes(time_output: str) -> int:
    """GNU time's "Maximum resident set size (kbytes)", in bytes."""
    for line in time_output.splitlines():
        if "Maximum resident set size" in line:
            return int(line.rsplit(":", 1)[1]) * 1024
    raise RuntimeError(f"no peak memory in {TIME}'s output:\n{time_output}")


def report_scale(rows: list[ScaleRow]) -> None:
    """The growth table and the largest log's peak memory against the target."""
    print(f"\nsonarmap fuse of a {SITE_M:.0f} m x {SITE_M:.0f} m warehouse drive at {RESOLUTION_M} m "
          f"(CSV, default config, all cores; whole path, every output)")
    print(f"{'readings':>10} {'seconds':>8} {'readings/s':>10} {'us/rd':>6} {'x first':>7} "
          f"{'marginal us/rd':>14} {'kernel s':>8} {'M cells':>7} {'log MB':>7} {'peak MB':>8}")
    first = rows[0]
    for previous, row in zip([None, *rows], rows, strict=False):
        per = row.seconds / row.readings
        marginal = "-" if previous is None else (
            f"{(row.seconds - previous.seconds) / (row.readings - previous.readings) * 1e6:.1f}")
        print(f"{row.readings:>10,} {row.seconds:>8.1f} {row.readings / row.seconds:>10,.0f} "
              f"{per * 1e6:>6.1f} {per / (first.seconds / first.readings):>7.2f} {marginal:>14} "
              f"{row.kernel_seconds:>8.1f} {row.grid_cells / 1e6:>7.1f} {row.log_bytes / 1e6:>7.0f} "
              f"{row.peak_bytes / 1e6:>8,.0f}")
    last = rows[-1]
    met = "met" if last.peak_bytes < TARGET_PEAK_BYTES else "MISSED"
    print(f"peak memory, {last.readings:,} readings: {last.peak_bytes / 1e6:,.0f} MB "
          f"(target < {TARGET_PEAK_BYTES / 1e6:,.0f} MB: {met})")

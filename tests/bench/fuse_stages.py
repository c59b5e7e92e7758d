"""Where the whole ``sonarmap fuse`` spends its time, stage by stage (not part of ``make bench``).

    .venv/bin/python tests/bench/fuse_stages.py READINGS fuse LOG --out DIR [fuse options]

runs the command in this process with the pipeline's stages wrapped in timers and prints, per
stage, its calls, process CPU seconds (every thread: the kernel's bands run in threads), wall
seconds and CPU µs per reading (READINGS: the log's, for the division).  A stage's time is its
own, less the stages it calls; ``read log`` is the readers' chunks (all passes), the fusion's
stages are those of :mod:`sonarmap.batch`, :mod:`sonarmap.first_pass`, the kernel
(``Integration.integrate``) and the outputs (``MapMcapWriter.add``: map.mcap's beams as they
are fused; ``StagedOutput.write``: every other file).  Process CPU time holds better than wall
time on a shared machine; the load average is printed with the table.  A stage a version does
not have is left out.
"""

from __future__ import annotations

import atexit
import functools
import importlib
import inspect
import os
import sys
import time
from collections import defaultdict
from collections.abc import Callable, Iterator
from typing import Any

STAGES = (  # "module:name" (a function or Class.method), then modules that imported the function
    "sonarmap.fuse:_survey", "sonarmap.fuse:_findings", "sonarmap.fuse:_label_counts",
    "sonarmap.chunks:in_context sonarmap.fuse",
    "sonarmap.batch:beams_in_context sonarmap.fuse", "sonarmap.refusion:beams_again",
    "sonarmap.batch:with_findings sonarmap.refusion",
    "sonarmap.batch:kernel_readings sonarmap.refusion", "sonarmap.batch:_kernel_readings",
    "sonarmap.batch:safe_radii", "sonarmap.batch:surface_safe_radii",
    "sonarmap.batch:doorway_windows", "sonarmap.batch:recognised_doorways",
    "sonarmap.first_pass:FirstPass.raised_radii", "sonarmap.first_pass:FirstPass.crossing_openings",
    "sonarmap.first_pass:known_surface_radii",
    "sonarmap.integrate:Integration.integrate",
    "sonarmap.io.map_mcap:MapMcapWriter.add", "sonarmap.io.map_mcap:MapMcapWriter.finish",
    "sonarmap.io.export:StagedOutput.write",
)

cpu: defaultdict[str, float] = defaultdict(float)
wall: defaultdict[str, float] = defaultdict(float)
calls: defaultdict[str, int] = defaultdict(int)
running: list[list[Any]] = []  # [name, cpu at entry, wall at entry, callees' cpu, callees' wall]


def _enter(name: str) -> None:
    running.append([name, time.process_time(), time.perf_counter(), 0.0, 0.0])


def _leave() -> None:
    name, cpu0, wall0, inner_cpu, inner_wall = running.pop()
    spent_cpu, spent_wall = time.process_time() - cpu0, time.perf_counter() - wall0
    cpu[name] += spent_cpu - inner_cpu
    wall[name] += spent_wall - inner_wall
    calls[name] += 1
    if running:
        running[-1][3] += spent_cpu
        running[-1][4] += spent_wall


def timed(name: str, function: Callable[..., Any]) -> Callable[..., Any]:
    """``function`` timed as stage ``name`` (a generator's time is that of each item)."""
    if inspect.isgeneratorfunction(function):
        @functools.wraps(function)
        def items(*args: Any, **kwargs: Any) -> Iterator[Any]:
            iterator = function(*args, **kwargs)
            while True:
                _enter(name)
                try:
                    item = next(iterator)
                except StopIteration:
                    _leave()
                    return
                _leave()
                yield item
        return items

    @functools.wraps(function)
    def call(*args: Any, **kwargs: Any) -> Any:
        _enter(name)
        try:
            return function(*args, **kwargs)
        finally:
            _leave()
    return call


def wrap(stage: str) -> None:
    target, *importers = stage.split()
    module_name, path = target.split(":")
    owner: Any = importlib.import_module(module_name)
    *classes, attribute = path.split(".")
    for name in classes:
        owner = getattr(owner, name)
    original = getattr(owner, attribute, None)
    if original is None:
        return
    wrapped = timed(path, original)
    setattr(owner, attribute, wrapped)
    for importer in importers:
        module = importlib.import_module(importer)
        if getattr(module, attribute, None) is original:
            setattr(module, attribute, wrapped)


def main() -> None:
    readings = int(sys.argv.pop(1))
    import sonarmap.fuse
    from sonarmap.cli import main as sonarmap_main

    reader = sonarmap.fuse.iter_log  # type: ignore[attr-defined]

    def read(*args: Any, **kwargs: Any) -> Iterator[Any]:
        yield from reader(*args, **kwargs)

    sonarmap.fuse.iter_log = timed("read log", read)  # type: ignore[attr-defined]
    for stage in STAGES:
        wrap(stage)
    cpu0, wall0 = time.process_time(), time.perf_counter()

    def report() -> None:
        total_cpu, total_wall = time.process_time() - cpu0, time.perf_counter() - wall0
        print(f"load average {' '.join(f'{x:.2f}' for x in os.getloadavg())}", file=sys.stderr)
        print(f"{'stage':30s} {'calls':>6s} {'CPU s':>7s} {'wall s':>7s} {'CPU µs/reading':>15s}",
              file=sys.stderr)
        rows = [(name, calls[name], cpu[name], wall[name]) for name in sorted(cpu, key=lambda n: -cpu[n])]
        rows += [("(the rest)", 0, total_cpu - sum(cpu.values()), total_wall - sum(wall.values())),
                 ("total", 0, total_cpu, total_wall)]
        for name, count, spent_cpu, spent_wall in rows:
            print(f"{name:30s} {count or '':>6} {spent_cpu:7.2f} {spent_wall:7.2f} "
                  f"{1e6 * spent_cpu / readings:15.2f}", file=sys.stderr)

    atexit.register(report)
    sonarmap_main()


if __name__ == "__main__":
    main()

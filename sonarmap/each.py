"""One map per log (``fuse --each``): regression runs over many logs, fleets.

Every log is fused on its own, into ``DIR/<name>/`` with the outputs of ``fuse``,
each directory its own atomic output set (:class:`sonarmap.io.export.StagedOutput`),
on processes of this machine or on the workers of a Dask cluster (which must then
see the logs and ``DIR`` at the same paths: a shared file system).  A log that
fails does not stop the others: its outcome holds its error.  ``DIR/each.json``
indexes the outcomes (log, directory, status, counts or error), written last,
itself atomically, so an index names only maps that were written.
"""

from __future__ import annotations

import contextlib
import json
import multiprocessing
from collections import Counter
from collections.abc import Iterator, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor, ThreadPoolExecutor, as_completed
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from sonarmap import __version__
from sonarmap.config import Config
from sonarmap.errors import InputError, SonarmapError
from sonarmap.fuse import Progress, fuse
from sonarmap.io.export import OUTPUT_FILES, StagedOutput
from sonarmap.io.output_set import owned

if TYPE_CHECKING:
    from distributed import Client

EACH_INDEX = "each.json"


@dataclass(frozen=True)
class EachOutcome:
    """What became of one log: its map's directory (relative to ``DIR``) and counts, or its error."""

    log: str
    out_dir: str
    error: str | None = None
    counts: dict[str, Any] | None = None

    @property
    def ok(self) -> bool:
        return self.error is None

    def as_json(self) -> dict[str, Any]:
        entry: dict[str, Any] = {"log": self.log, "out_dir": self.out_dir,
                                 "status": "ok" if self.ok else "failed"}
        if self.ok:
            entry.update(self.counts or {})
        else:
            entry["error"] = self.error
        return entry


def map_dirs(logs: Sequence[Path]) -> list[str]:
    """A directory name for each log's map: its stem; logs sharing a stem get their file
    name, and logs sharing that too (``a/run.csv``, ``b/run.csv``) ``-1``, ``-2``, ... after
    it in the order given.  ``log-`` goes before a name sonarmap uses in ``DIR`` itself.
    Names are unique even where a file system ignores case: a name already taken (by
    these rules, e.g. ``a/run.csv`` and ``b/run.csv.csv`` both asking for ``run.csv``) gets
    the next free ``-k``.

    Raises :class:`InputError` for a log given twice.
    """
    seen = Counter(log.resolve() for log in logs)
    twice = [str(log) for log in logs if seen[log.resolve()] > 1]
    if twice:
        raise InputError(f"{twice[0]}: given more than once; --each makes one map per log")
    stems, names = Counter(log.stem for log in logs), Counter(log.name for log in logs)
    numbered: Counter[str] = Counter()
    taken: set[str] = set()
    dirs = []
    for log in logs:
        if stems[log.stem] == 1:
            name = log.stem
        elif names[log.name] == 1:
            name = log.name
        else:
            numbered[log.name] += 1
            name = f"{log.name}-{numbered[log.name]}"
        # not the index, nor a name the output set's recovery would take for its own and remove
        name = f"log-{name}" if name == EACH_INDEX or name.startswith(".sonarmap-") else name
        base, k = name, 0
        while name.casefold() in taken:
            k += 1
            name = f"{base}-{k}"
        taken.add(name.casefold())
        dirs.append(name)
    return dirs


def fuse_one(log: Path, out_dir: Path, config: Config, *, skip_bad: bool = False,
             overwrite: bool = False, jobs: int = 1) -> EachOutcome:
    """Fuse ``log`` alone into ``out_dir`` (all outputs or none); its error, if any, in the outcome."""
    try:
        with StagedOutput(out_dir, overwrite=overwrite) as staged:
            result = fuse([log], config, skip_bad=skip_bad, jobs=jobs, beam_sink=staged.beam_sink())
            staged.write(result)
    except SonarmapError as err:
        if overwrite:
            _remove_previous_map(out_dir)
        return EachOutcome(str(log), out_dir.name, error=str(err))
    summary = result.summary
    counts = {"readings": {key: summary["readings"][key] for key in ("read", "used", "skipped")},
              "labels": summary["labels"],
              "grid": {key: summary["grid"][key] for key in ("width", "height")},
              "warnings": len(summary["warnings"])}
    return EachOutcome(str(log), out_dir.name, counts=counts)


def _remove_previous_map(out_dir: Path) -> None:
    """Remove what an earlier run wrote in ``out_dir``: with ``--overwrite`` this run replaces
    the log's map, so a log that fails now leaves none, not a map of an earlier run beside an
    index that says it failed.  Left alone if the directory is not usable or another run holds it."""
    with contextlib.suppress(OSError, SonarmapError), owned(out_dir):
        for name in OUTPUT_FILES:
            (out_dir / name).unlink(missing_ok=True)


def fuse_each(logs: Sequence[Path], out_dir: str | Path, config: Config, *, skip_bad: bool = False,
              overwrite: bool = False, jobs: int = 1, client: Client | None = None,
              progress: Progress | None = None) -> list[EachOutcome]:
    """Fuse every log of ``logs`` into its own map in ``out_dir`` (see the module docstring).

    Without ``client``, up to ``jobs`` logs are fused at once in processes of their
    own (each with ``jobs`` // that many threads); with it, one task a log on the
    cluster.  ``progress(logs_done, logs)`` is called as logs finish.  Returns the
    outcomes in the order of ``logs``.

    Raises
    ------
    InputError
        No logs, or one given twice.
    OutputError
        ``out_dir`` is unusable, or holds an index of an earlier run (unless ``overwrite``).
    """
    if not logs:
        raise InputError("no logs to fuse")
    names = map_dirs(logs)
    # what the tasks get is absolute: a cluster's workers run in directories of their own
    absolute = [Path(log).resolve() for log in logs]
    processes = 1 if client is not None else max(1, min(jobs, len(logs)))
    threads = 1 if client is not None else max(1, jobs // processes)
    with StagedOutput(out_dir, overwrite=overwrite, names=(EACH_INDEX,)) as staged:
        outcomes: dict[int, EachOutcome] = {}
        with _executor(client, processes) as executor:
            runs: dict[Future[EachOutcome], int] = {
                executor.submit(fuse_one, log, staged.out_dir.resolve() / name, config,
                                skip_bad=skip_bad, overwrite=overwrite, jobs=threads): k
                for k, (log, name) in enumerate(zip(absolute, names, strict=True))}
            for run in as_completed(runs):
                k = runs[run]
                outcomes[k] = _outcome(run, logs[k], names[k])
                if progress is not None:
                    progress(len(outcomes), len(logs))
        # the index names each log as it was given
        ordered = [replace(outcomes[k], log=str(log)) for k, log in enumerate(logs)]
        staged.write_with(lambda stage: _write_index(stage / EACH_INDEX, ordered))
    return ordered


def _outcome(run: Future[EachOutcome], log: Path, name: str) -> EachOutcome:
    try:
        return run.result()
    except Exception as err:  # a crash in a worker (or of it) is that log's failure, not the run's
        return EachOutcome(str(log), name, error=f"{log}: unexpected error (please report it): {err!r}")


@contextlib.contextmanager
def _executor(client: Client | None, processes: int) -> Iterator[Executor]:
    if client is not None:
        yield client.get_executor(pure=False)
    elif processes > 1:
        # spawn, not fork: the parent may run numba's or Dask's threads
        with ProcessPoolExecutor(processes, mp_context=multiprocessing.get_context("spawn")) as pool:
            yield pool
    else:
        with ThreadPoolExecutor(1) as pool:
            yield pool


def _write_index(path: Path, outcomes: Sequence[EachOutcome]) -> None:
    index = {"sonarmap_version": __version__,
             "ok": sum(outcome.ok for outcome in outcomes),
             "failed": sum(not outcome.ok for outcome in outcomes),
             "logs": [outcome.as_json() for outcome in outcomes]}
    path.write_text(json.dumps(index, indent=2) + "\n", encoding="utf-8")


__all__ = ["EACH_INDEX", "EachOutcome", "fuse_each", "fuse_one", "map_dirs"]

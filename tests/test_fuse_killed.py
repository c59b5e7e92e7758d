"""``sonarmap fuse`` killed with SIGKILL at random moments, and what it writes outside ``--out``.

Each kill lands in an ``--out`` holding a previous complete run.  Half the
kills come at a random delay over the whole run (nearly all before the
commit: it takes a few milliseconds of a second-long run); the others are
aimed at the commit itself, in a fuse whose renames are slowed down (40 ms
each, by a wrapper around ``os.replace`` in the child) and killed at a random
moment after its journal appears.
"""

from __future__ import annotations

import json
import os
import random
import shutil
import signal
import subprocess
import sys
import time
import zipfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from sonarmap.io.export import OUTPUT_FILES
from sonarmap.io.maps import read_fused_map
from sonarmap.io.output_set import JOURNAL, STAGING_PREFIX, recover

SAMPLES = Path(__file__).resolve().parents[1] / "samples"
OLD_LOG, NEW_LOG = SAMPLES / "specular_room.csv", SAMPLES / "corridor.csv"
RUN = "from sonarmap.cli import main; main()"
SLOW_RENAMES_S = 0.04
SLOW = ("import os, time\n_replace = os.replace\n"
        f"def replace(*a, **k):\n    time.sleep({SLOW_RENAMES_S})\n    return _replace(*a, **k)\n"
        f"os.replace = replace\n{RUN}")
KILLS_ANYWHERE, KILLS_IN_COMMIT = 10, 10


def fuse_args(log: Path, out: Path, program: str = RUN) -> list[str]:
    return [sys.executable, "-c", program, "fuse", str(log), "--out", str(out), "--overwrite",
            "-q"]


def fingerprint(out: Path) -> dict[str, object]:
    """What a run wrote, less what differs between two runs of the same log.

    summary.json's timings (``*_seconds``) and grid.npz's zip timestamps vary;
    every other byte of every file is compared.
    """
    prints: dict[str, object] = {}
    for path in sorted(out.iterdir()):
        if path.name == "summary.json":
            summary = json.loads(path.read_text())
            prints[path.name] = {k: v for k, v in summary.items() if not k.endswith("_seconds")}
        elif path.name == "grid.npz":
            with zipfile.ZipFile(path) as archive:
                prints[path.name] = {name: archive.read(name) for name in archive.namelist()}
        else:
            prints[path.name] = path.read_bytes() if path.is_file() else "a directory"
    return prints


@pytest.fixture(scope="module")
def references(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path, float]:
    """Complete runs of the old and the new log, and how long the new one took."""
    base = tmp_path_factory.mktemp("references")
    subprocess.run(fuse_args(OLD_LOG, base / "old"), check=True, capture_output=True)
    started = time.monotonic()
    subprocess.run(fuse_args(NEW_LOG, base / "new"), check=True, capture_output=True)
    return base / "old", base / "new", time.monotonic() - started


def killed(args: list[str], out: Path, delay_s: float, in_commit: bool) -> bool:
    """Run ``args`` and SIGKILL it ``delay_s`` after its start, or after its journal appears.

    True if the kill came too late (the run had ended).
    """
    process = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    if in_commit:
        deadline = time.monotonic() + 30.0
        while not (out / JOURNAL).exists() and process.poll() is None:
            assert time.monotonic() < deadline, "the journal never appeared"
            time.sleep(0.001)
    time.sleep(delay_s)
    process.send_signal(signal.SIGKILL)
    return process.wait(timeout=30) == 0


def test_fuse_killed_anywhere_leaves_the_old_set_or_after_recovery_the_new(
        references: tuple[Path, Path, float], tmp_path: Path) -> None:
    old_dir, new_dir, run_s = references
    old, new = fingerprint(old_dir), fingerprint(new_dir)
    assert old.keys() == new.keys() == set(OUTPUT_FILES)
    assert all(old[name] != new[name] for name in OUTPUT_FILES)  # a mix would show
    rng = random.Random(20240611)
    commit_s = (len(OUTPUT_FILES) + 2) * SLOW_RENAMES_S  # the journal, the files, and past them
    trials = ([(False, rng.uniform(0.0, 1.2 * run_s)) for _ in range(KILLS_ANYWHERE)]
              + [(True, rng.uniform(0.0, commit_s)) for _ in range(KILLS_IN_COMMIT)])
    outs = [tmp_path / f"out{k}" for k in range(len(trials))]
    for out in outs:
        shutil.copytree(old_dir, out)
    with ThreadPoolExecutor(max_workers=2) as pool:  # the machine may have only two cores
        list(pool.map(lambda k: killed(fuse_args(NEW_LOG, outs[k], SLOW if trials[k][0] else RUN),
                                       outs[k], trials[k][1], trials[k][0]), range(len(trials))))
    outcomes = {"old": 0, "new": 0, "pending": 0}
    for out in outs:
        pending = (out / JOURNAL).exists()
        left = {p.name for p in out.iterdir()}
        if not pending:  # before the journal, all old; once it is gone, all new
            files = {n: b for n, b in fingerprint(out).items() if n in OUTPUT_FILES}
            assert files in (old, new), f"a mix in {out}: {sorted(left)}"
        strays = {n for n in left if n.startswith((STAGING_PREFIX, f".{JOURNAL}."))}
        assert left <= {*OUTPUT_FILES, JOURNAL, *strays}
        read_fused_map(out)  # what `score` does: completes a pending commit first
        recover(out)  # what the next `fuse` does first: also removes a dead run's staging
        after = fingerprint(out)
        assert after == new if pending else after in (old, new), f"{out}: {sorted(after)}"
        outcomes["pending" if pending else ("new" if after == new else "old")] += 1
    assert outcomes["pending"] >= 3 and outcomes["old"] >= 3, outcomes


def written_paths(tree: Path) -> dict[str, tuple[int, int] | None]:
    """Every file under ``tree`` with its size and modification time; directories as None."""
    found: dict[str, tuple[int, int] | None] = {}
    for path in sorted(tree.rglob("*")):
        stat = path.lstat()
        found[str(path.relative_to(tree))] = (None if path.is_dir()
                                              else (stat.st_size, stat.st_mtime_ns))
    return found


AUDIT = '''
import os, sys
# event: the index of its dir_fd argument (None: it has none), the number of paths it names
WRITES = {"os.rename": (2, 2), "os.replace": (2, 2), "os.link": (2, 2), "os.symlink": (2, 2),
          "os.remove": (1, 1), "os.rmdir": (1, 1), "os.mkdir": (2, 1), "os.chmod": (2, 1),
          "os.chown": (3, 1), "os.utime": (3, 1), "shutil.rmtree": (1, 1), "os.truncate": (None, 1),
          "shutil.copyfile": (None, 2), "shutil.move": (None, 2), "tempfile.mkstemp": (None, 1),
          "tempfile.mkdtemp": (None, 1)}
FLAGS = os.O_WRONLY | os.O_RDWR | os.O_CREAT | os.O_APPEND | os.O_TRUNC
log = open(os.environ["AUDIT_LOG"], "w", buffering=1)
busy = []
def where(path, dir_fd=None):
    if isinstance(path, int):  # a descriptor: the file it is open on
        return os.readlink(f"/proc/self/fd/{path}")
    path = os.fsdecode(os.fspath(path))
    if not os.path.isabs(path):
        at = dir_fd is not None and dir_fd >= 0
        base = os.readlink(f"/proc/self/fd/{dir_fd}") if at else os.getcwd()
        path = os.path.join(base, path)
    return os.path.normpath(path)
def hook(event, args):
    if busy or not (event == "open" or event in WRITES):
        return
    busy.append(1)
    try:
        if event == "open":
            path, mode, flags = args
            if (isinstance(mode, str) and any(c in mode for c in "wax+")) or (
                    mode is None and isinstance(flags, int) and flags & FLAGS):
                log.write(f"{event} {where(path)}\\n")
        else:
            fd_at, paths = WRITES[event]
            dir_fd = args[fd_at] if fd_at is not None and fd_at < len(args) else None
            for path in args[:paths]:
                log.write(f"{event} {where(path, dir_fd)}\\n")
    except Exception as err:  # the hook must never break the run it watches
        log.write(f"{event} (not understood: {err!r}) {args!r}\\n")
    finally:
        busy.pop()
sys.addaudithook(hook)
from sonarmap.cli import main
main()
'''


def test_fuse_writes_nothing_outside_out(tmp_path: Path) -> None:
    """Every path the process creates, changes or removes (Python's audit events) is in --out.

    numba's cache of compiled kernels is the one exception, named explicitly:
    it is where the rest of the test session keeps it ($NUMBA_CACHE_DIR, or the
    package's own __pycache__, numba's default for ``cache=True``), because
    pointing it into the temporary tree would recompile every kernel (~12 s);
    with a warm cache nothing is written there either.  HOME, TMPDIR and the
    working directory are inside the watched tree, so a stray write shows
    twice: as an audit event and in the tree's listing.
    """
    import sonarmap
    package = Path(sonarmap.__file__).resolve().parent
    cache_dir = os.environ.get("NUMBA_CACHE_DIR")

    def in_cache(path: Path) -> bool:
        if cache_dir:
            return path.is_relative_to(Path(cache_dir).resolve())
        return path.is_relative_to(package) and "__pycache__" in path.parts

    tree = tmp_path / "tree"
    for name in ("home", "tmp", "work"):
        (tree / name).mkdir(parents=True)
    log = shutil.copy(SAMPLES / "specular_room.csv", tree / "work" / "log.csv")
    out = tree / "work" / "out"
    audit_log = tmp_path / "audit.log"
    env = {**os.environ, "HOME": str(tree / "home"), "TMPDIR": str(tree / "tmp"),
           "AUDIT_LOG": str(audit_log)}
    before = written_paths(tree)
    subprocess.run([sys.executable, "-c", AUDIT, "fuse", "log.csv", "--out", "out"], cwd=log.parent,
                   env=env, check=True, capture_output=True)
    after = {k: v for k, v in written_paths(tree).items() if not k.startswith("work/out")}
    assert after == before
    events = audit_log.read_text().splitlines()
    outside = [e for e in events if not (Path(e.split(" ", 1)[1]).is_relative_to(out)
                                         or in_cache(Path(e.split(" ", 1)[1])))]
    assert events and outside == []
    assert sorted(p.name for p in out.iterdir()) == sorted(OUTPUT_FILES)

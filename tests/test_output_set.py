"""The journalled replacement of an output set: a run stopped at any step is completed or undone.

A kill is simulated in-process by making the (k+1)-th rename (or a directory
sync) fail: what is then on disk is what a SIGKILL at that instant leaves,
except that a failure before the journal also cleans up, which a kill does not
(the last tests make those leftovers by hand).
"""

from __future__ import annotations

import errno
import json
import os
from pathlib import Path

import pytest

from sonarmap.errors import InputError, OutputError
from sonarmap.io import output_set
from sonarmap.io.export import StagedOutput
from sonarmap.io.maps import read_fused_map
from sonarmap.io.output_set import (
    JOURNAL,
    STAGING_PREFIX,
    DirectoryLock,
    recover,
    recover_for_reading,
)

NAMES = ("map.png", "map.pgm", "map.yaml", "grid.npz", "summary.json")


def old_set(out: Path) -> dict[str, bytes]:
    out.mkdir(parents=True, exist_ok=True)
    for name in NAMES:
        (out / name).write_bytes(b"old " + name.encode())
    return contents(out)


def new_bytes(name: str) -> bytes:
    return b"new " + name.encode() * 3


def contents(out: Path) -> dict[str, bytes]:
    """Every entry of ``out``; a directory as None."""
    return {p.name: (p.read_bytes() if p.is_file() else None)  # type: ignore[misc]
            for p in sorted(out.iterdir())}


NEW = {name: new_bytes(name) for name in NAMES}


def run(out: Path) -> StagedOutput:
    with StagedOutput(out, overwrite=True, names=NAMES) as staged:
        def writer(stage: Path) -> None:
            for name in NAMES:
                (stage / name).write_bytes(new_bytes(name))
        staged.write_with(writer)
    return staged


def fail_after(monkeypatch: pytest.MonkeyPatch, target: object, name: str, calls: int) -> None:
    """``target.name`` works ``calls`` times, then raises as a kill would stop it."""
    real = getattr(target, name)
    done = [0]

    def failing(*args: object, **kwargs: object) -> object:
        if done[0] >= calls:
            raise OSError(errno.EIO, "simulated kill")
        done[0] += 1
        return real(*args, **kwargs)

    monkeypatch.setattr(target, name, failing)


def test_a_complete_run_replaces_the_set_and_leaves_nothing_else(tmp_path: Path) -> None:
    old_set(tmp_path / "out")
    run(tmp_path / "out")
    assert contents(tmp_path / "out") == NEW


@pytest.mark.parametrize("renames", range(len(NAMES) + 1))
def test_a_run_stopped_at_any_rename_leaves_the_old_set_or_one_completed_to_the_new(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, renames: int) -> None:
    """os.replace: 1 for the journal, then one per file; stop after ``renames`` of them."""
    out = tmp_path / "out"
    old = old_set(out)
    with monkeypatch.context() as patch:
        fail_after(patch, os, "replace", renames)
        with pytest.raises(OutputError) as raised:
            run(out)
    left = contents(out)
    if renames == 0:  # the journal never appeared: the previous outputs, nothing else
        assert "the previous outputs are untouched" in str(raised.value)
        assert left == old
        return
    assert "the next sonarmap command" in str(raised.value)
    assert JOURNAL in left and sum(left.get(n) == NEW[n] for n in NAMES) == renames - 1
    recovery = recover_for_reading(out)  # what `score` does before reading
    assert len(recovery.completed) == len(NAMES) - (renames - 1)
    assert contents(out) == NEW


def test_a_run_stopped_after_the_renames_before_the_journal_is_removed(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "out"
    old_set(out)
    with monkeypatch.context() as patch:  # syncs: staging, the journal, then after the renames
        fail_after(patch, output_set, "fsync_directory", 2)
        with pytest.raises(OutputError):
            run(out)
    assert JOURNAL in contents(out) and all(contents(out)[n] == NEW[n] for n in NAMES)
    recovery = recover(out)
    assert recovery.completed == () and contents(out) == NEW


def test_a_recovery_stopped_part_way_is_completed_by_the_next(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "out"
    old_set(out)
    with monkeypatch.context() as patch:
        fail_after(patch, os, "replace", 2)
        with pytest.raises(OutputError):
            run(out)
    for renames in range(3):
        with monkeypatch.context() as patch:
            fail_after(patch, os, "replace", renames)
            with pytest.raises(OutputError, match="completes it"):
                recover(out)
        assert JOURNAL in contents(out)
    recover(out)
    assert contents(out) == NEW


def test_the_next_run_completes_an_interrupted_commit_before_writing(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    out = tmp_path / "out"
    old_set(out)
    with monkeypatch.context() as patch:
        fail_after(patch, os, "replace", 3)
        with pytest.raises(OutputError):
            run(out)
    staged = run(out)
    assert len(staged.recovery.completed) == len(NAMES) - 2
    assert "finished replacing" in staged.recovery.describe(out)
    assert contents(out) == NEW


def test_what_a_run_killed_before_the_commit_left_is_removed(tmp_path: Path) -> None:
    out = tmp_path / "out"
    old = old_set(out)
    stale = out / f"{STAGING_PREFIX}abc123"
    stale.mkdir()
    (stale / "map.png").write_bytes(b"half a picture")
    (out / f".{JOURNAL}.x1y2.tmp").write_bytes(b'{"version": 1, "sta')
    (out / "notes.txt").write_bytes(b"the user's own file")
    recovery = recover(out)
    assert sorted(recovery.removed) == sorted([stale.name, f".{JOURNAL}.x1y2.tmp"])
    assert contents(out) == {**old, "notes.txt": b"the user's own file"}


def test_a_reader_refuses_while_a_run_holds_the_directory_mid_commit(tmp_path: Path) -> None:
    out = tmp_path / "out"
    old_set(out)
    (out / JOURNAL).write_text(json.dumps({"version": 1, "staging": f"{STAGING_PREFIX}x",
                                           "files": ["map.png"]}))
    with DirectoryLock(out), pytest.raises(InputError, match="another sonarmap run"):
        read_fused_map(out)


def test_two_runs_cannot_write_one_directory_at_once(tmp_path: Path) -> None:
    busy = pytest.raises(OutputError, match="another sonarmap run is writing")
    with StagedOutput(tmp_path / "out", names=NAMES), busy:
        StagedOutput(tmp_path / "out", names=NAMES).__enter__()
    run(tmp_path / "out")  # the lock went with the first run


@pytest.mark.parametrize("journal", [
    "not json",
    json.dumps({"version": 1, "staging": "../elsewhere", "files": ["map.png"]}),
    json.dumps({"version": 1, "staging": f"{STAGING_PREFIX}x", "files": ["../../etc/passwd"]}),
    json.dumps({"version": 1, "staging": f"{STAGING_PREFIX}x", "files": "map.png"}),
    json.dumps({"version": 99, "staging": f"{STAGING_PREFIX}x", "files": []}),
])
def test_a_damaged_journal_is_refused_and_nothing_moves(tmp_path: Path, journal: str) -> None:
    out = tmp_path / "out"
    old = old_set(out)
    (out / JOURNAL).write_text(journal)
    with pytest.raises(OutputError, match="damaged commit journal"):
        recover(out)
    with pytest.raises(InputError, match="cannot be completed"):
        read_fused_map(out)
    assert {n: b for n, b in contents(out).items() if n != JOURNAL} == old


def test_a_journal_naming_a_file_that_is_nowhere_is_refused(tmp_path: Path) -> None:
    out = tmp_path / "out"
    old_set(out)
    (out / f"{STAGING_PREFIX}x").mkdir()
    (out / JOURNAL).write_text(json.dumps({"version": 1, "staging": f"{STAGING_PREFIX}x",
                                           "files": ["gone.png"]}))
    with pytest.raises(OutputError, match="neither in"):
        recover(out)

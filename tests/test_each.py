"""fuse --each: one map per log, each its own output set, indexed in each.json (without Dask;
the cluster's executor is tested in test_cluster.py)."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from sonarmap.cli import main
from sonarmap.config import load_config
from sonarmap.each import EACH_INDEX, fuse_each, map_dirs
from sonarmap.errors import InputError, OutputError
from sonarmap.fuse import fuse
from sonarmap.io.export import OUTPUT_FILES

ROOT = Path(__file__).resolve().parents[1]
LAB = ROOT / "samples" / "laboratory.csv"
OFFICE = ROOT / "samples" / "office.csv"


def test_map_dirs_are_stems_unless_logs_share_them() -> None:
    assert map_dirs([Path("a/run.csv"), Path("b/other.mcap")]) == ["run", "other"]
    assert map_dirs([Path("a/run.csv"), Path("a/run.mcap"), Path("x.csv")]) == [
        "run.csv", "run.mcap", "x"]
    assert map_dirs([Path("a/run.csv"), Path("b/run.csv"), Path("b/run.mcap")]) == [
        "run.csv-1", "run.csv-2", "run.mcap"]
    assert map_dirs([Path("each.json.csv"), Path(".sonarmap-staging-x.csv")]) == [
        "log-each.json", "log-.sonarmap-staging-x"]


@pytest.mark.parametrize("logs", [
    ["a/run.csv", "b/run.mcap", "c/run.csv.mcap"],   # run.csv by two rules
    ["a/run.csv", "b/run.csv", "c/run.csv-1.csv"],   # run.csv-1 by two rules
    ["a/each.json.csv", "b/log-each.json.csv"],      # log-each.json by two rules
    ["a/Run.csv", "b/run.csv"],                      # one directory where case is ignored
])
def test_map_dirs_never_collide_even_ignoring_case(logs: list[str]) -> None:
    dirs = map_dirs([Path(log) for log in logs])
    assert len({name.casefold() for name in dirs}) == len(logs), dirs


def test_tasks_get_absolute_paths_and_the_index_the_given_ones(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import sonarmap.each

    calls: list[tuple[Path, Path]] = []
    real = sonarmap.each.fuse_one

    def spy(log: Path, out_dir: Path, *args: object, **kwargs: object) -> object:
        calls.append((log, out_dir))
        return real(log, out_dir, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(sonarmap.each, "fuse_one", spy)
    shutil.copy(LAB, tmp_path / "lab.csv")
    monkeypatch.chdir(tmp_path)
    outcomes = fuse_each([Path("lab.csv")], "maps", load_config(), jobs=1)
    assert outcomes[0].ok and outcomes[0].log == "lab.csv"
    assert calls == [(tmp_path / "lab.csv", tmp_path / "maps" / "lab")]
    index = json.loads((tmp_path / "maps" / EACH_INDEX).read_text())
    assert index["logs"][0]["log"] == "lab.csv"


def test_a_log_given_twice_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="given more than once"):
        map_dirs([LAB, ROOT / "samples" / ".." / "samples" / "laboratory.csv"])


def _bad_log(directory: Path, name: str = "bad.csv") -> Path:
    bad = directory / name
    bad.write_text("time,x,y,theta,sensor,range\n0,1,1,0,0,1.5\n0.1,1,1,0,1,n/a\n")
    return bad


def test_each_log_gets_its_own_map_and_a_failing_one_does_not_stop_the_others(tmp_path: Path) -> None:
    config = load_config()
    out = tmp_path / "maps"
    outcomes = fuse_each([LAB, _bad_log(tmp_path), OFFICE], out, config)
    assert [o.ok for o in outcomes] == [True, False, True]
    assert "bad.csv:3: column 'range' = 'n/a'" in str(outcomes[1].error)
    for log, name in ((LAB, "laboratory"), (OFFICE, "office")):
        assert sorted(p.name for p in (out / name).iterdir()) == sorted(OUTPUT_FILES)
        alone = fuse([log], config)
        with np.load(out / name / "grid.npz") as written:
            assert np.array_equal(written["log_odds"], alone.state.dense()[0])
            assert np.array_equal(written["labels"], alone.labels())
    assert not (out / "bad").exists()  # all outputs or none
    index = json.loads((out / EACH_INDEX).read_text())
    assert (index["ok"], index["failed"]) == (2, 1)
    lab, bad, office = index["logs"]
    assert (lab["log"], lab["out_dir"], lab["status"]) == (str(LAB), "laboratory", "ok")
    assert lab["readings"]["read"] == json.loads((out / "laboratory" / "summary.json").read_text())[
        "readings"]["read"]
    assert sum(lab["labels"].values()) == lab["grid"]["width"] * lab["grid"]["height"]
    assert bad["status"] == "failed" and "n/a" in bad["error"] and bad["out_dir"] == "bad"
    assert office["out_dir"] == "office"


def test_a_second_run_needs_overwrite(tmp_path: Path) -> None:
    config = load_config()
    calls: list[tuple[int, int]] = []
    fuse_each([LAB, OFFICE], tmp_path, config, progress=lambda done, total: calls.append((done, total)))
    assert calls == [(1, 2), (2, 2)]
    with pytest.raises(OutputError, match="would overwrite each.json"):
        fuse_each([LAB], tmp_path, config)
    assert [o.ok for o in fuse_each([LAB, OFFICE], tmp_path, config, overwrite=True)] == [True, True]


def test_a_log_failing_in_a_rerun_leaves_no_map_of_the_earlier_run(tmp_path: Path) -> None:
    """With --overwrite the run replaces each log's map: a failure now removes the old one."""
    config = load_config()
    logs = tmp_path / "logs"
    logs.mkdir()
    run = logs / "run.csv"
    shutil.copy(LAB, run)
    out = tmp_path / "maps"
    assert [o.ok for o in fuse_each([run, OFFICE], out, config)] == [True, True]
    assert sorted(p.name for p in (out / "run").iterdir()) == sorted(OUTPUT_FILES)
    shutil.copy(_bad_log(tmp_path), run)
    outcomes = fuse_each([run, OFFICE], out, config, overwrite=True)
    assert [o.ok for o in outcomes] == [False, True]
    assert not [p.name for p in (out / "run").iterdir() if p.name in OUTPUT_FILES]
    assert sorted(p.name for p in (out / "office").iterdir()) == sorted(OUTPUT_FILES)
    index = json.loads((out / EACH_INDEX).read_text())
    assert [entry["status"] for entry in index["logs"]] == ["failed", "ok"]


def test_each_on_the_command_line_in_two_processes_with_logs_of_one_stem(tmp_path: Path) -> None:
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    first, second = tmp_path / "a" / "run.csv", tmp_path / "b" / "run.csv"
    shutil.copy(LAB, first)
    shutil.copy(OFFICE, second)
    bad = _bad_log(tmp_path)
    out = tmp_path / "maps"
    result = CliRunner().invoke(main, ["fuse", "--each", str(first), str(second), str(bad),
                                       "-o", str(out), "-j", "2"])
    assert result.exit_code == 1
    assert f"1 of 3 logs failed (their maps are not written):\n  {bad}:3: column 'range'" in result.output
    assert f"index: {out / EACH_INDEX}" in result.output
    index = json.loads((out / EACH_INDEX).read_text())
    assert [(e["out_dir"], e["status"]) for e in index["logs"]] == [
        ("run.csv-1", "ok"), ("run.csv-2", "ok"), ("bad", "failed")]
    with np.load(out / "run.csv-2" / "grid.npz") as written:
        assert np.array_equal(written["labels"], fuse([OFFICE], load_config()).labels())


def test_fuse_help_explains_each_and_scheduler() -> None:
    result = CliRunner().invoke(main, ["fuse", "--help"])
    assert result.exit_code == 0
    for text in ("--each", "each.json", "--scheduler ADDRESS", "LocalCluster",
                 "pip install 'sonarmap[distributed]'", "bit for bit"):
        assert text in result.output, text

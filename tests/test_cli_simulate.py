"""``sonarmap simulate`` end to end through click's CliRunner, and the CSV log writer it uses."""

from __future__ import annotations

import math
import os
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner, Result
from PIL import Image

from sonarmap.cli import main
from sonarmap.errors import OutputError
from sonarmap.io import LogOptions, read_log
from sonarmap.io.csv_writer import CsvLogWriter, write_csv_log
from sonarmap.readings import SonarLog

ROOT = Path(__file__).resolve().parents[1]
WORLDS = sorted((ROOT / "samples" / "worlds").glob("*.yaml"))
ROOM = ROOT / "samples" / "worlds" / "specular_room.yaml"


def run(*args: str) -> Result:
    result = CliRunner().invoke(main, list(args))
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception  # a traceback would reach the user: fail loudly
    return result


def test_simulate_writes_a_log_that_fuse_accepts(tmp_path: Path) -> None:
    log = tmp_path / "room.csv"
    result = run("simulate", str(ROOM), "--out", str(log))
    assert result.exit_code == 0, result.output
    assert result.stdout == f"log: {log}\n"
    assert result.stderr.startswith("simulated 300 readings (")
    text = log.read_text(encoding="utf-8").splitlines()
    assert text[0].startswith("# simulated by `sonarmap simulate ") and "seed 6" in text[0]
    assert text[1] == "time,x,y,theta,sensor,range"
    fused = run("fuse", str(log), "--out", str(tmp_path / "map"), "-q")
    assert fused.exit_code == 0, fused.output
    assert (tmp_path / "map" / "map.png").is_file()


@pytest.mark.parametrize("world", WORLDS, ids=[p.stem for p in WORLDS])
def test_the_committed_sample_logs_are_reproduced_byte_for_byte(world: Path, tmp_path: Path,
                                                                monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(ROOT)  # the log's header names the world as given on the command line
    out = tmp_path / f"{world.stem}.csv"
    result = run("simulate", str(world.relative_to(ROOT)), "--out", str(out))
    assert result.exit_code == 0, result.output
    sample = ROOT / "samples" / f"{world.stem}.csv"
    assert out.read_bytes() == sample.read_bytes(), f"regenerate {sample} (samples/worlds/README.md)"
    assert sample.stat().st_size < 1_000_000


def test_truth_files(tmp_path: Path) -> None:
    truth = tmp_path / "truth"
    result = run("simulate", str(ROOM), "-o", str(tmp_path / "log.csv"), "--truth", str(truth),
                 "--set", "grid.resolution_m=0.05")
    assert result.exit_code == 0, result.output
    assert result.stdout.splitlines()[-1] == f"truth: {truth / 'truth.npz'}"
    assert sorted(p.name for p in truth.iterdir()) == ["truth.npz", "truth.png"]
    with np.load(truth / "truth.npz", allow_pickle=False) as data:
        labels = data["labels"]
        assert labels.dtype == np.int8 and set(np.unique(labels).tolist()) == {0, 1, 2}
        assert float(data["resolution_m"]) == 0.05
        origin = data["origin_m"]
        assert data["true_x_m"].shape == (30,) and data["true_theta_rad"].tolist() == [0.0] * 30
        assert data["doorways_m"].shape == (0, 2, 2)
    # the room (0..6 x 0..4.5 m) with the default 0.5 m margin
    assert origin.tolist() == [-0.5, -0.5] and labels.shape == (110, 140)
    assert labels[0, 0] == 2 and labels[10, 10] == 1 and labels[50, 50] == 0
    image = Image.open(truth / "truth.png")
    assert image.size == (140 * 4, 110 * 4) and image.mode == "L"
    pixels = np.asarray(image)
    assert pixels[-1 - 50 * 4, 50 * 4] == 255  # north up: grid row 50 is image row 109 - 50


def test_outputs_are_not_overwritten_without_overwrite(tmp_path: Path) -> None:
    log = str(tmp_path / "log.csv")
    assert run("simulate", str(ROOM), "-o", log).exit_code == 0
    before = Path(log).read_bytes()
    again = run("simulate", str(ROOM), "-o", log, "--seed", "1")
    assert again.exit_code == 1 and "pass --overwrite" in again.stderr
    assert again.stderr.count("\n") == 1 and Path(log).read_bytes() == before
    assert run("simulate", str(ROOM), "-o", log, "--seed", "1", "--overwrite").exit_code == 0
    assert Path(log).read_bytes() != before
    truth = tmp_path / "truth"
    assert run("simulate", str(ROOM), "-o", str(tmp_path / "a.csv"), "--truth", str(truth)).exit_code == 0
    refused = run("simulate", str(ROOM), "-o", str(tmp_path / "b.csv"), "--truth", str(truth))
    assert refused.exit_code == 1 and "truth.npz" in refused.stderr
    assert not (tmp_path / "b.csv").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv", "log.csv", "truth"]  # no temp files


def test_seed_option_overrides_the_worlds_seed(tmp_path: Path) -> None:
    one, two, three = (tmp_path / f"{n}.csv" for n in "123")
    for path, seed in ((one, "3"), (two, "3"), (three, "4")):
        assert run("simulate", str(ROOM), "-o", str(path), "--seed", seed).exit_code == 0
    assert one.read_bytes() == two.read_bytes() != three.read_bytes()
    assert "with seed 3" in one.read_text(encoding="utf-8").splitlines()[0]


@pytest.mark.parametrize(("text", "message"), [
    ("walls:\n  - points: [[0, 0], [1, 0]]\n    surface: glas\ntrajectory:\n  waypoints: [[0, 1], [1, 1]]\n",
     "w.yaml:1: walls[0].surface: unknown surface 'glas'"),
    ("walls: [{points: [[0, 0], [1, 0]]}]\ntrajectory:\n  waypoints: [[0, 1], [1, 1]]\n"
     "  speed_m_s: -1\n", "w.yaml:4: trajectory.speed_m_s: expected a value > 0"),
    ("walls: [[oops\n", "not valid YAML"),
])
def test_a_bad_world_file_is_one_line_exit_2_and_no_output(tmp_path: Path, text: str,
                                                          message: str) -> None:
    world = tmp_path / "w.yaml"
    world.write_text(text, encoding="utf-8")
    result = run("simulate", str(world), "-o", str(tmp_path / "log.csv"),
                 "--truth", str(tmp_path / "truth"))
    assert result.exit_code == 2
    assert result.stderr.startswith("Error: ") and result.stderr.count("\n") == 1
    assert message in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["w.yaml"]


def test_usage_errors_exit_2(tmp_path: Path) -> None:
    assert run("simulate", str(ROOM)).exit_code == 2  # no --out
    mcap = run("simulate", str(ROOM), "-o", str(tmp_path / "log.mcap"))
    assert mcap.exit_code == 2 and "writes CSV logs" in mcap.stderr
    bad_config = run("simulate", str(ROOM), "-o", str(tmp_path / "l.csv"), "--set", "sensors.cont=3")
    assert bad_config.exit_code == 2 and "did you mean 'count'" in bad_config.stderr
    missing = run("simulate", str(tmp_path / "absent.yaml"), "-o", str(tmp_path / "l.csv"))
    assert missing.exit_code == 2 and "cannot read" in missing.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_the_config_ring_is_simulated(tmp_path: Path) -> None:
    log = tmp_path / "log.csv"
    result = run("simulate", str(ROOM), "-o", str(log), "--set", "sensors.count=8",
                 "--set", "sensors.spacing_deg=45", "--set", "sensors.firing=sequential")
    assert result.exit_code == 0, result.output
    read = read_log(log, LogOptions(sensor_count=8))
    assert read.sensor.tolist()[:16] == list(range(8)) * 2 and len(read) == 15 * 8
    assert "# --set sensors.count=8" in log.read_text(encoding="utf-8")


def test_help_explains_the_world_format() -> None:
    text = run("simulate", "--help").stdout
    for words in ("walls:", "obstacles:", "surfaces:", "doorways:", "free:", "trajectory:",
                  "stops:", "noise:", "seed:", "critical_angle_deg", "samples/worlds/README.md",
                  "truth.npz", "Exit status"):
        assert words in text, words
    assert "simulate" in run("--help").stdout


# The CSV writer: a round trip through the reader, REP 117 ranges, atomic replacement.

def sample_log(*, mounts: bool = False, scan: bool = False) -> SonarLog:
    n = 5
    floats = np.array([0.1, 1 / 3, 2.5, -0.0, 1e-7])
    return SonarLog(
        source="test", time_s=np.arange(n) * 0.25, robot_x_m=floats, robot_y_m=floats[::-1].copy(),
        robot_theta_rad=np.full(n, math.pi), sensor=np.arange(n, dtype=np.int64),
        range_m=np.array([1.25, math.inf, -math.inf, math.nan, 6.999999]),
        mount_x_m=floats if mounts else None, mount_y_m=floats if mounts else None,
        mount_yaw_rad=floats if mounts else None,
        scan=np.array([0, 0, 1, 1, 2], dtype=np.int64) if scan else None,
    )


@pytest.mark.parametrize(("mounts", "scan"), [(False, False), (True, True)])
def test_csv_round_trip(tmp_path: Path, mounts: bool, scan: bool) -> None:
    log = sample_log(mounts=mounts, scan=scan)
    path = write_csv_log(tmp_path / "log.csv", log, comments=["two\nlines"])
    lines = path.read_text(encoding="utf-8").splitlines()
    assert lines[:2] == ["# two", "# lines"]
    assert lines[4].split(",")[5] == ""  # +inf is an empty range
    back = read_log(path, LogOptions(sensor_count=20))
    for name in ("time_s", "robot_x_m", "robot_y_m", "robot_theta_rad", "sensor", "range_m",
                 "mount_x_m", "mount_y_m", "mount_yaw_rad", "scan"):
        ours, theirs = getattr(log, name), getattr(back, name)
        if ours is None:
            assert theirs is None, name
        else:
            assert np.array_equal(ours, theirs, equal_nan=True), name
    assert back.skipped == Counter()


def test_csv_writer_is_atomic_and_refuses_to_overwrite(tmp_path: Path) -> None:
    path = tmp_path / "log.csv"
    with pytest.raises(RuntimeError), CsvLogWriter(path) as writer:
        writer.write(sample_log())
        raise RuntimeError("interrupted")
    assert list(tmp_path.iterdir()) == []  # nothing half-written, no temporary left
    write_csv_log(path, sample_log())
    with pytest.raises(OutputError, match="pass --overwrite"):
        write_csv_log(path, sample_log())
    write_csv_log(path, sample_log(scan=True), overwrite=True)
    assert path.read_text(encoding="utf-8").startswith("time,x,y,theta,sensor,range,scan\n")
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask
    with pytest.raises(OutputError, match="does not exist"):
        write_csv_log(tmp_path / "missing" / "log.csv", sample_log())
    with pytest.raises(OutputError, match="no log was written"), CsvLogWriter(tmp_path / "e.csv"):
        pass
    assert sorted(p.name for p in tmp_path.iterdir()) == ["log.csv"]
    with pytest.raises(ValueError, match="differ"), CsvLogWriter(tmp_path / "mixed.csv") as writer:
        writer.write(sample_log())
        writer.write(sample_log(scan=True))

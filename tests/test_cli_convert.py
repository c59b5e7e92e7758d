"""``sonarmap convert``: CSV <-> native MCAP, lossless, all or nothing."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner, Result

from sonarmap.cli import main
from sonarmap.config import load_config
from sonarmap.fuse import fuse
from sonarmap.io import LogOptions, read_log

ROOT = Path(__file__).resolve().parents[1]
HEADER = "time,x,y,theta,sensor,range,sensor_x,sensor_y,sensor_yaw,scan"
ROWS = ["0.0,1.0,2.0,0.5,3,1.25,0.1,0.2,0.3,0",
        "0.1,1.1,2.0,0.5,4,,0.1,0.2,0.3,0",
        "0.2,1.2,2.0,-3.141592653589793,6,-inf,0.1,0.2,0.3,1",
        "0.30000000000000004,1.2,2.0,0.5,7,nan,0.1,0.2,0.3,1"]


def run(*args: str) -> Result:
    result = CliRunner().invoke(main, list(args))
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    return result


def test_csv_to_mcap_to_csv_gives_back_the_same_rows(tmp_path: Path) -> None:
    source = tmp_path / "in.csv"
    source.write_text("\n".join([HEADER, *ROWS]) + "\n", encoding="utf-8")
    first = run("convert", str(source), str(tmp_path / "log.mcap"))
    assert first.exit_code == 0, first.output
    assert "wrote" in first.stderr and "4 readings" in first.stderr
    second = run("convert", str(tmp_path / "log.mcap"), str(tmp_path / "back.csv"))
    assert second.exit_code == 0, second.output
    assert (tmp_path / "back.csv").read_text().splitlines() == [HEADER, *ROWS]


def test_the_sample_log_round_trips(tmp_path: Path) -> None:
    sample = ROOT / "samples" / "square_room.csv"
    assert run("convert", str(sample), str(tmp_path / "s.mcap")).exit_code == 0
    assert run("convert", str(tmp_path / "s.mcap"), str(tmp_path / "s.csv")).exit_code == 0
    before, after = (read_log(path, LogOptions(sensor_count=20)) for path in (sample, tmp_path / "s.csv"))
    for name in ("time_s", "robot_x_m", "robot_y_m", "robot_theta_rad", "sensor", "range_m"):
        np.testing.assert_array_equal(getattr(after, name), getattr(before, name), err_msg=name)


def test_refuses_to_overwrite_and_an_unknown_suffix(tmp_path: Path) -> None:
    source = tmp_path / "in.csv"
    source.write_text("\n".join([HEADER, *ROWS]) + "\n", encoding="utf-8")
    target = tmp_path / "out.mcap"
    assert run("convert", str(source), str(target)).exit_code == 0
    again = run("convert", str(source), str(target))
    assert again.exit_code == 1 and "exists; pass --overwrite" in again.stderr
    assert run("convert", str(source), str(target), "--overwrite").exit_code == 0
    unknown = run("convert", str(source), str(tmp_path / "out.bag"))
    assert unknown.exit_code == 2 and "sonarmap writes .csv, .mcap" in unknown.stderr


@pytest.mark.parametrize("row", ["0.0,1.0,2.0,0.5,3,oops,0.1,0.2,0.3,0"])
def test_a_bad_input_writes_nothing(tmp_path: Path, row: str) -> None:
    source = tmp_path / "in.csv"
    source.write_text("\n".join([HEADER, row]) + "\n", encoding="utf-8")
    result = run("convert", str(source), str(tmp_path / "out.mcap"))
    assert result.exit_code == 1 and "in.csv:2: column 'range'" in result.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.csv"]


@pytest.mark.parametrize("name", ["square_room", "specular_room", "laboratory", "corridor", "office"])
def test_each_sample_comes_in_both_formats_with_the_same_readings(name: str) -> None:
    """`make samples` writes the MCAP from the CSV; this fails if one was changed without the other."""
    options = LogOptions(sensor_count=20)
    csv_log = read_log(ROOT / "samples" / f"{name}.csv", options)
    mcap_log = read_log(ROOT / "samples" / f"{name}.mcap", options)
    for field in ("time_s", "robot_x_m", "robot_y_m", "robot_theta_rad", "sensor", "range_m", "scan"):
        left, right = getattr(csv_log, field), getattr(mcap_log, field)
        assert (left is None) == (right is None), field
        if left is not None:
            np.testing.assert_array_equal(right, left, err_msg=field)
    assert mcap_log.warnings == () and not mcap_log.skipped


def test_fusing_the_mcap_sample_gives_the_csv_samples_map() -> None:
    config = load_config()
    from_csv = fuse([ROOT / "samples" / "laboratory.csv"], config)
    from_mcap = fuse([ROOT / "samples" / "laboratory.mcap"], config)
    np.testing.assert_array_equal(from_mcap.labels(), from_csv.labels())
    np.testing.assert_array_equal(from_mcap.occupancy(), from_csv.occupancy())

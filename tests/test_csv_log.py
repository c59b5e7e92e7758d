"""The CSV log contract: what is read, and errors that name file, line, column and value."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sonarmap.errors import InputError, LogFormatError
from sonarmap.io import LogOptions, iter_log, read_log
from sonarmap.readings import concat_logs

OPTIONS = LogOptions(sensor_count=20)
HEADER = "time,x,y,theta,sensor,range"


def log_file(tmp_path: Path, *lines: str, name: str = "log.csv") -> Path:
    path = tmp_path / name
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def test_reads_rows_comments_and_rep117_ranges(tmp_path: Path) -> None:
    path = log_file(tmp_path, "# a comment before the header", HEADER,
                    "0.0,1.0,2.0,0.5,3,1.25", "  # indented comment", "",
                    "0.1,1.1,2.0,0.5,4,", "0.1,1.1,2.0,0.5,5,inf", "0.2,1.2,2.0,0.5,6,-inf",
                    "0.2,1.2,2.0,0.5,7,nan")
    log = read_log(path, OPTIONS)
    assert len(log) == 5
    assert log.sensor.tolist() == [3, 4, 5, 6, 7]
    assert log.range_m[0] == 1.25
    assert log.range_m[1] == math.inf and log.range_m[2] == math.inf
    assert log.range_m[3] == -math.inf and math.isnan(log.range_m[4])
    assert log.robot_theta_rad.tolist() == [0.5] * 5
    assert log.mount_x_m is None and log.scan is None


def test_columns_in_any_order_with_mounts_and_scans(tmp_path: Path) -> None:
    path = log_file(tmp_path, "range,sensor,scan,theta,y,x,time,sensor_yaw,sensor_y,sensor_x",
                    "2.5,42,7,0.0,0.0,1.0,0.0,1.5,0.1,0.2")
    log = read_log(path, OPTIONS)  # index 42 is fine: the mount is given
    assert log.sensor.tolist() == [42] and log.scan is not None and log.scan.tolist() == [7]
    assert log.mount_x_m is not None and log.mount_x_m.tolist() == [0.2]
    assert log.mount_yaw_rad is not None and log.mount_yaw_rad.tolist() == [1.5]
    assert log.robot_x_m.tolist() == [1.0] and log.range_m.tolist() == [2.5]


def test_a_byte_order_mark_and_any_line_ending_are_accepted(tmp_path: Path) -> None:
    path = tmp_path / "bom.csv"
    path.write_bytes(("\ufeff" + HEADER + "\r\n0,0,0,0,1,1.0\r\n").encode("utf-8"))
    assert read_log(path, OPTIONS).range_m.tolist() == [1.0]
    path.write_bytes((HEADER + "\r0,0,0,0,1,1.0\r0,0,0,0,2,\r").encode("utf-8"))  # CR only
    assert read_log(path, OPTIONS).sensor.tolist() == [1, 2]


@pytest.mark.parametrize(("row", "line", "column", "value", "problem"), [
    ("0.0,1.0,2.0,0.5,3", 3, None, None, "expected 6 fields, got 5"),
    ("0.0,1.0,2.0,0.5,3,1.0,9", 3, None, None, "expected 6 fields, got 7"),
    ("0.0,abc,2.0,0.5,3,1.0", 3, "x", "abc", "not a number"),
    ("0.0,1.0,nan,0.5,3,1.0", 3, "y", "nan", "finite"),
    ("0.0,1.0,2.0,0.5,3.5,1.0", 3, "sensor", "3.5", "not an integer"),
    ("0.0,1.0,2.0,0.5,-1,1.0", 3, "sensor", "-1", "must not be negative"),
    ("0.0,1.0,2.0,0.5,20,1.0", 3, "sensor", "20", "ring has 20 (0..19)"),
    ("0.0,1.0,2.0,0.5,3,far", 3, "range", "far", "not a number"),
    ("0.0,1.0,2.0,0.5,3,-0.5", 3, "range", "-0.5", "cannot be negative"),
    ("-1.0,1.0,2.0,0.5,3,1.0", 3, "time", "-1.0", "time goes backwards (line 2 has 0.0)"),
])
def test_malformed_rows_name_file_line_column_and_value(tmp_path: Path, row, line, column, value,
                                                        problem) -> None:
    path = log_file(tmp_path, HEADER, "0.0,1.0,2.0,0.5,3,1.0", row)
    with pytest.raises(LogFormatError) as caught:
        read_log(path, OPTIONS)
    err = caught.value
    assert (err.path, err.line, err.column, err.value) == (str(path), line, column, value)
    message = str(err)
    assert message.startswith(f"{path}:{line}:")
    assert problem in message
    if column is not None:
        assert f"column '{column}' = {value!r}" in message


def test_skip_bad_counts_and_describes_what_it_skipped(tmp_path: Path) -> None:
    path = log_file(tmp_path, HEADER, "0.0,1.0,2.0,0.5,3,1.0", "0.1,oops,2.0,0.5,3,1.0",
                    "0.05,1.0,2.0,0.5,3,1.0", "0.2,1.0,2.0,0.5,4,1.0")
    log = read_log(path, LogOptions(sensor_count=20, skip_bad=True))
    assert len(log) == 3
    assert log.skipped == {"malformed_row": 1}
    assert log.problems == (f"{path}:3: column 'x' = 'oops': not a number",)


def test_a_log_of_only_malformed_rows_says_so(tmp_path: Path) -> None:
    path = log_file(tmp_path, HEADER, "0.0,x,2.0,0.5,3,1.0", "0.1,y,2.0,0.5,3,1.0")
    with pytest.raises(InputError, match="all 2 rows are malformed; the first: .*:2: column 'x'"):
        read_log(path, LogOptions(sensor_count=20, skip_bad=True))


def test_decreasing_scan_numbers_are_an_error(tmp_path: Path) -> None:
    path = log_file(tmp_path, HEADER + ",scan", "0,0,0,0,1,1.0,5", "0,0,0,0,2,1.0,4")
    with pytest.raises(LogFormatError, match="scan numbers must not decrease"):
        read_log(path, OPTIONS)


@pytest.mark.parametrize(("header", "problem"), [
    ("time,x,y,theta,sensor", "header lacks range"),
    ("time,x,y,theta,sensor,range,range", "column 'range' appears twice"),
    ("time,x,y,theta,sensor,range,sensor_x", "give all of sensor_x, sensor_y, sensor_yaw"),
    ("time,x,y,theta,sensor,range,temp", "unknown column(s) 'temp'"),
])
def test_bad_headers(tmp_path: Path, header: str, problem: str) -> None:
    with pytest.raises(LogFormatError) as caught:
        read_log(log_file(tmp_path, header, "0,0,0,0,1,1.0,2,3"), OPTIONS)
    assert caught.value.line == 1
    assert problem in str(caught.value)


def test_unknown_columns_can_be_allowed(tmp_path: Path) -> None:
    path = log_file(tmp_path, HEADER + ",temp", "0,0,0,0,1,1.0,21.5")
    log = read_log(path, LogOptions(sensor_count=20, allow_unknown_columns=True))
    assert log.range_m.tolist() == [1.0]


def test_empty_logs_and_missing_files_are_one_clear_error(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="empty log"):
        read_log(log_file(tmp_path, "# only a comment"), OPTIONS)
    with pytest.raises(InputError, match="no readings after the header"):
        read_log(log_file(tmp_path, HEADER), OPTIONS)
    with pytest.raises(InputError, match="no such file"):
        read_log(tmp_path / "absent.csv", OPTIONS)
    with pytest.raises(InputError, match="is a directory"):
        read_log(_dir_named_csv(tmp_path), OPTIONS)
    with pytest.raises(InputError, match="unknown log format '.txt'; sonarmap reads .csv"):
        read_log(log_file(tmp_path, HEADER, name="log.txt"), OPTIONS)


def _dir_named_csv(tmp_path: Path) -> Path:
    folder = tmp_path / "folder.csv"
    folder.mkdir()
    return folder


def test_non_utf8_bytes_name_the_line(tmp_path: Path) -> None:
    path = tmp_path / "latin1.csv"
    path.write_bytes(HEADER.encode() + b"\n0,0,0,0,1,1.0\n0,0,0,0,1,\xe9\n")
    with pytest.raises(LogFormatError, match="not UTF-8") as caught:
        read_log(path, OPTIONS)
    assert caught.value.line == 3


def test_values_are_float64_and_int64() -> None:
    log = read_log(Path(__file__).resolve().parents[1] / "samples" / "square_room.csv", OPTIONS)
    assert log.range_m.dtype == np.float64 and log.sensor.dtype == np.int64
    assert len(log) == 2400


def test_chunks_join_to_the_whole_log_with_its_accounting(tmp_path: Path) -> None:
    rows = [f"{t * 0.1:.1f},1.0,2.0,0.5,{t % 20},{1 + t * 0.01:.2f}" for t in range(50)]
    rows[7] = "0.7,1.0,2.0,0.5,7,far"
    rows[33] = "3.3,1.0,2.0,0.5,99,1.0"
    path = log_file(tmp_path, HEADER, *rows)
    options = LogOptions(sensor_count=20, skip_bad=True)
    chunks = list(iter_log(path, options, chunk_readings=8))
    assert [len(c) for c in chunks] == [8, 8, 8, 8, 8, 8, 0]  # the last carries the rest
    assert sum(c.skipped["malformed_row"] for c in chunks) == 2
    joined, whole = concat_logs(chunks), read_log(path, options)
    np.testing.assert_array_equal(joined.time_s, whole.time_s)
    np.testing.assert_array_equal(joined.sensor, whole.sensor)
    assert joined.skipped == whole.skipped == {"malformed_row": 2}
    assert joined.problems == whole.problems and len(whole.problems) == 2

"""The minimal inputs of every defect fuzzing found (``tests/fuzz``), each a regression test.

Defects in files other engineers were changing at the time are ``xfail`` with
the defect named; they are listed in ``tests/fuzz/known.py`` too.
"""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path

import numpy as np
import pytest
from fuzz import seeds
from fuzz.targets import _declared_shape_npz, _ros2_recording, record_csv
from mcap.writer import CompressionType

from sonarmap.config import load_config
from sonarmap.errors import ConfigError, InputError, LogFormatError
from sonarmap.io import LogOptions, read_log
from sonarmap.io.maps import read_fused_map
from sonarmap.world import load_world

LAUGHS = "".join(f"{b}: &{b} [{', '.join([f'*{a}'] * 9)}]\n"
                 for a, b in zip("abcde", "bcdef", strict=True))


def write(tmp_path: Path, name: str, data: bytes | str) -> Path:
    path = tmp_path / name
    path.write_bytes(data.encode() if isinstance(data, str) else data)
    return path


# --- YAML: configs, thresholds, world files (sonarmap/config.py) -------------------------------

def test_yaml_nested_thousands_deep_is_a_config_error_not_a_recursion_error(tmp_path: Path) -> None:
    path = write(tmp_path, "deep.yaml", "grid: " + "[" * 499 + "]" * 499 + "\n")
    with pytest.raises(ConfigError, match=r"deep.yaml:1: nested more than 32 levels deep"):
        load_config(path)
    with pytest.raises(ConfigError, match="nested more than"):
        load_world(path)


def test_yaml_alias_expansion_is_bounded(tmp_path: Path) -> None:
    path = write(tmp_path, "laughs.yaml", "a: &a [x, x, x, x, x, x, x, x, x]\n" + LAUGHS
                 + "grid:\n  origin_m: *f\n")
    with pytest.raises(ConfigError, match=r"laughs.yaml:\d+: its aliases repeat more than 10,000"):
        load_config(path)
    with pytest.raises(ConfigError, match="aliases repeat"):
        load_config(None, thresholds=path)


def test_an_anchor_used_a_few_times_is_fine(tmp_path: Path) -> None:
    path = write(tmp_path, "anchors.yaml", "grid: &g {}\nsensors: {count: &n 16}\n")
    assert load_config(path).sensors.count == 16


def test_an_integer_beyond_float_is_not_a_finite_number(tmp_path: Path) -> None:
    path = write(tmp_path, "big.yaml", "grid:\n  resolution_m: " + "9" * 400 + "\n")
    with pytest.raises(ConfigError, match=r"big.yaml:2: grid.resolution_m: expected a finite number; "
                                          r"got 9+\.\.\.9+$"):
        load_config(path)


def test_a_world_point_beyond_float_is_a_config_error(tmp_path: Path) -> None:
    path = write(tmp_path, "world.yaml", "walls:\n  - points: [[0, 0], [" + "9" * 400 + ", 1]]\n"
                 "trajectory:\n  waypoints: [[1, 1], [2, 1]]\n")
    with pytest.raises(ConfigError, match=r"walls\[0\].points\[1\]: expected a finite number"):
        load_world(path)


def test_error_messages_show_a_shortened_value(tmp_path: Path) -> None:
    path = write(tmp_path, "long.yaml", "grid:\n  origin_m: [" + ", ".join(["1"] * 500) + "]\n")
    with pytest.raises(ConfigError) as caught:
        load_config(path)
    assert len(str(caught.value)) < 300 and "..." in str(caught.value)


# --- CSV logs (sonarmap/io/csv_log.py) ---------------------------------------------------------

@pytest.mark.parametrize("header,row,column", [
    ("time,x,y,theta,sensor,range,scan", "0,0,0,0,1,1.0,100000000000000000000", "scan"),
    ("time,x,y,theta,sensor,range,scan", "0,0,0,0,1,1.0," + "9" * 400, "scan"),
    ("time,x,y,theta,sensor,range,sensor_x,sensor_y,sensor_yaw",
     "0,0,0,0,100000000000000000000,1.0,0,0,0", "sensor"),
])
def test_an_index_beyond_float64s_exact_integers_is_malformed(tmp_path: Path, header: str, row: str,
                                                              column: str) -> None:
    path = write(tmp_path, "log.csv", f"{header}\n{row}\n")
    with pytest.raises(LogFormatError, match=rf"log.csv:2: column '{column}' = .*: too large: an "
                                             rf"index is at most 9,007,199,254,740,991"):
        read_log(path, LogOptions(20))


# --- ROS 2 recordings (sonarmap/io/ros2_mcap.py, ros2_transducers.py) ---------------------------

def test_a_non_finite_odometry_pose_is_an_undecodable_message(tmp_path: Path) -> None:
    data = _ros2_recording([("odom", 0, math.nan, math.nan, math.nan),
                            ("range", 500_000_000, "sonar_0", 1.0, 0.5, 0.2, 7.0)])
    path = write(tmp_path, "nan.mcap", data)
    with pytest.raises(InputError, match=r"/odom message at log time 0 ns .*its pose is not finite"):
        read_log(path, LogOptions(20))
    log = read_log(path, LogOptions(20, skip_bad=True))
    assert log.skipped["undecodable_message"] == 1
    assert np.all(np.isfinite(log.robot_x_m)) and len(log) == 1


def test_a_non_finite_static_transform_is_skipped_whole(tmp_path: Path) -> None:
    data = _ros2_recording([("static", "base_link", "sonar_3", math.inf, 0.0),
                            ("range", 500_000_000, "sonar_3", 1.0, 0.5, 0.2, 7.0)])
    log = read_log(write(tmp_path, "inf.mcap", data), LogOptions(20, skip_bad=True))
    assert log.skipped["undecodable_message"] == 1
    assert log.mount_x_m is not None and np.all(np.isfinite(log.mount_x_m))


def test_a_frame_number_no_index_can_hold_is_placed_like_an_unnumbered_frame(tmp_path: Path) -> None:
    frame = "sonar_" + "9" * 25
    data = _ros2_recording([("static", "base_link", frame, 0.1, 0.0),
                            ("range", 500_000_000, frame, 1.0, 0.5, 0.2, 7.0)])
    log = read_log(write(tmp_path, "big.mcap", data), LogOptions(20))
    assert log.sensor.tolist() == [0]


# --- map read-back (sonarmap/io/maps.py) -------------------------------------------------------

def test_an_empty_grid_npz_is_an_input_error(tmp_path: Path) -> None:
    write(tmp_path, "grid.npz", b"")
    with pytest.raises(InputError, match="grid.npz: not a readable .npz file"):
        read_fused_map(tmp_path)


def test_a_declared_shape_of_2_to_the_40_is_refused_before_allocating(tmp_path: Path) -> None:
    write(tmp_path, "grid.npz", _declared_shape_npz((1 << 40,)))
    with pytest.raises(InputError, match=r"labels.npy declares shape \(1099511627776,\) of int8 "
                                         r"\(1,099,511,627,776 bytes\) but holds"):
        read_fused_map(tmp_path)


def test_a_member_flagged_encrypted_is_an_input_error(tmp_path: Path) -> None:
    data = bytearray(seeds.grid_npz())
    central = data.index(b"PK\x01\x02")
    data[central + 8] |= 1  # general purpose flag bit 0: encrypted
    write(tmp_path, "grid.npz", bytes(data))
    with pytest.raises(InputError, match="grid.npz: not a readable .npz file: .*encrypted"):
        read_fused_map(tmp_path)


# --- defects in files others are changing: xfail ---------------------------------------------

def _zstd_chunk_declaring(content_size: int) -> bytes:
    """A native recording whose one chunk holds a zstd frame whose header declares ``content_size``."""
    valid = seeds.native_mcap(CompressionType.ZSTD, chunk_size=1 << 20)
    at = valid.index(b"zstd") + 4 + 8  # the compressed data, after its u64 length
    fhd = valid[at + 4]
    assert fhd & 0xC0 != 0xC0
    frame_start = at
    descriptor = struct.pack("<B", 0xE0) + struct.pack("<Q", content_size)
    fcs_bytes = {0: 1 if fhd & 0x20 else 0, 1: 2, 2: 4, 3: 8}[fhd >> 6]
    rest = valid[frame_start + 5 + fcs_bytes:]
    return valid[:frame_start + 4] + descriptor + rest


def test_a_zstd_frame_declaring_2_to_the_40_bytes_is_a_damaged_chunk(tmp_path: Path) -> None:
    path = write(tmp_path, "bomb.mcap", _zstd_chunk_declaring(1 << 40))
    with pytest.raises(InputError, match="damaged chunk"):
        read_log(path, LogOptions(20))


def test_a_chunk_declaring_2_to_the_64_data_bytes_is_a_damaged_chunk(tmp_path: Path) -> None:
    valid = seeds.native_mcap(CompressionType.ZSTD, chunk_size=1 << 20)
    at = valid.index(b"zstd") + 4  # the chunk's u64 data length
    damaged = valid[:at] + struct.pack("<Q", (1 << 64) - 1) + valid[at + 8:]
    with pytest.raises(InputError, match="damaged chunk"):
        read_log(write(tmp_path, "len.mcap", damaged), LogOptions(20))


def test_converting_a_log_with_a_huge_finite_time_is_an_error_not_a_traceback(tmp_path: Path) -> None:
    from sonarmap.io.native_mcap import write_native_mcap

    log = read_log(write(tmp_path, "t.csv", "time,x,y,theta,sensor,range\n1e300,0,0,0,1,1.0\n"),
                   LogOptions(20))
    with pytest.raises((InputError, ValueError)):
        write_native_mcap(tmp_path / "t.mcap", log)


@pytest.mark.parametrize("extra", [{"scan": 2**66},
                                   {"sensor": 10**400, "sensor_x": 0.0, "sensor_y": 0.0,
                                    "sensor_yaw": 0.0}])
def test_a_native_index_beyond_float64_is_a_malformed_message(tmp_path: Path,
                                                              extra: dict[str, object]) -> None:
    message = {"time": 0.0, "x": 0.0, "y": 0.0, "theta": 0.0, "sensor": 1, "range": 1.0, **extra}
    data = seeds.native_mcap(CompressionType.NONE, crcs=False, messages=[json.dumps(message).encode()])
    with pytest.raises(LogFormatError, match="too large"):
        read_log(write(tmp_path, "i.mcap", data), LogOptions(20))


def test_the_recorder_skips_a_time_no_recording_can_hold() -> None:
    """Found failing (round(time * 1e9) overflowing in the MCAP writer); fixed by the recorder's
    rewrite (c3ec8b1): the guard keeps such a time out of the recording."""
    record_csv(b"\n1e300,0,0,0,0,\n")


@pytest.mark.parametrize("line", [
    b"0,0,0,0,10000000000000000,,0,0,0\n",  # read back refused by the CSV reader
    b"0,0,0,0,9223372036854775296,,0,0,0\n",  # wrapped negative by the MCAP reader
    b"0,0,0,0,0,,0,0,0,9223372036854775296\n",
    b"0,0,0,0,0,2.5,0.1,0.0,0.0," + b"9" * 400 + b"\n",  # OverflowError counting scans
])
def test_the_recorders_csv_lines_refuse_an_index_no_log_can_hold(line: bytes) -> None:
    from sonarmap.record.protocols import ProtocolOptions
    from sonarmap.record.protocols.csv_lines import CsvLineProtocol

    decoded = CsvLineProtocol(ProtocolOptions()).feed(line, 0.0)
    assert not decoded.readings
    assert [p.kind for p in decoded.problems] == ["malformed"]
    assert "too large: an index is at most 9,007,199,254,740,991" in decoded.problems[0].message
    record_csv(line)  # and nothing unreadable is recorded


def test_no_yaml_load_but_safe_load_and_no_numpy_load_without_allow_pickle_false() -> None:
    sources = Path(__file__).resolve().parents[1] / "sonarmap"
    for path in sources.rglob("*.py"):
        text = path.read_text()
        for call in ("yaml.load(", "yaml.unsafe_load", "yaml.full_load", "yaml.Loader", "UnsafeLoader",
                     "FullLoader", "pickle.load", "marshal.load"):
            assert call not in text, f"{path}: {call}"
        for at in [i for i in range(len(text)) if text.startswith("np.load(", i)]:
            assert "allow_pickle=False" in text[at:text.index(")", at) + 1], f"{path}: np.load"

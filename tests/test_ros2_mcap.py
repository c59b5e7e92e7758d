"""ROS 2 recordings: Range layouts, pose sources, interpolation, mounts, skips and errors.

Recordings are written by mcap_ros2's own writer (tests/ros2_recording.py), and the
key test fuses a recording and the equivalent CSV log to identical labels.
"""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np
import pytest
from mcap.writer import Writer as McapWriter
from ros2_recording import Recording, collect

from sonarmap.config import Config, Infrared, PoseSource, RosConfig, load_config
from sonarmap.errors import ConfigError, InputError
from sonarmap.fuse import fuse, fuse_sources
from sonarmap.io import iter_log, log_options, read_log
from sonarmap.io.csv_log import LogOptions
from sonarmap.io.ros2_frames import Planar, Timeline
from sonarmap.io.ros2_transducers import name_number
from sonarmap.readings import READING_FIELDS, concat_logs
from sonarmap.ring import ring_mounts

ROOT = Path(__file__).resolve().parents[1]
S = 1_000_000_000  # ns
FOV32 = float(np.float32(math.radians(30)))


def options(**ros: object) -> LogOptions:
    return LogOptions(sensor_count=20, ros=RosConfig(**ros))  # type: ignore[arg-type]


def odometry_line(recording: Recording, times_s: list[float], xs: list[float],
                  yaws: list[float]) -> None:
    for t, x, yaw in zip(times_s, xs, yaws, strict=True):
        recording.odometry(round(t * S), x, 0.0, yaw)


@pytest.mark.parametrize("layout", ["range_humble", "range_jazzy"])
def test_both_range_layouts_read_the_same(tmp_path: Path, layout: str) -> None:
    path = tmp_path / "r.mcap"
    with Recording(path, layout) as rec:
        odometry_line(rec, [1.0, 2.0], [0.0, 1.0], [0.0, 0.0])
        rec.range("/sonar_2", S + S // 2, "sonar_2", 1.5)
    log = collect(path)
    assert log is not None
    assert log.range_m.tolist() == [1.5]
    assert log.sensor.tolist() == [2]
    assert log.time_s.tolist() == [1.5]
    assert log.robot_x_m.tolist() == [0.5]
    assert log.beam_width_rad is not None and log.beam_width_rad.tolist() == [FOV32]


def test_odometry_is_interpolated_linearly_and_exact_at_stamps(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    with Recording(path) as rec:
        odometry_line(rec, [1.0, 2.0, 3.0], [0.0, 1.0, 3.0], [0.0, 0.5, 1.0])
        for t in (1.0, 1.25, 2.0, 2.5, 3.0):
            rec.range("/sonar_0", round(t * S), "sonar_0", 2.0)
    log = collect(path)
    assert log is not None
    np.testing.assert_allclose(log.robot_x_m, [0.0, 0.25, 1.0, 2.0, 3.0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(log.robot_theta_rad, [0.0, 0.125, 0.5, 0.75, 1.0], atol=1e-12)
    assert log.robot_x_m[[0, 2, 4]].tolist() == [0.0, 1.0, 3.0]  # a stamp gets its pose exactly


def test_heading_interpolates_along_the_shorter_arc_across_pi() -> None:
    timeline = Timeline()
    timeline.append(0, Planar(0.0, 0.0, math.pi - 0.1))
    timeline.append(10, Planar(0.0, 0.0, -math.pi + 0.1))
    _, _, yaw, inside = timeline.at(np.array([0, 5, 10, 11], dtype=np.int64))
    assert abs(abs(yaw[1]) - math.pi) < 1e-12  # through 180°, not through 0°
    np.testing.assert_allclose(yaw[[0, 2]], [math.pi - 0.1, -math.pi + 0.1], atol=1e-12)
    assert inside.tolist() == [True, True, True, False]


def test_readings_outside_the_pose_timeline_are_skipped_and_counted(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    with Recording(path) as rec:
        odometry_line(rec, [1.0, 2.0], [0.0, 1.0], [0.0, 0.0])
        for t in (0.5, 1.5, 2.5, 3.0):
            rec.range("/sonar_0", round(t * S), "sonar_0", 2.0)
    log = collect(path)
    assert log is not None and log.time_s.tolist() == [1.5]
    assert log.skipped["outside_pose_timeline"] == 3


def test_readings_are_sorted_by_their_stamp(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    with Recording(path) as rec:
        odometry_line(rec, [1.0, 3.0], [0.0, 2.0], [0.0, 0.0])
        rec.range("/sonar_1", round(2.0 * S), "sonar_1", 1.0, log_time_ns=round(1.1 * S))
        rec.range("/sonar_0", round(1.5 * S), "sonar_0", 2.0, log_time_ns=round(1.2 * S))
    log = collect(path)
    assert log is not None
    assert log.time_s.tolist() == [1.5, 2.0] and log.sensor.tolist() == [0, 1]


def test_tf_chain_from_map_through_odom_is_the_pose(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    with Recording(path) as rec:
        rec.transforms(0, [("base_footprint", "base_link", 0.0, 0.0, 0.0)], static=True)
        for t in (1.0, 2.0):
            rec.transforms(round(t * S), [("map", "odom", 1.0, 0.0, math.pi / 2)])
        for t, x in ((1.0, 0.0), (2.0, 2.0)):
            rec.transforms(round(t * S), [("odom", "base_footprint", x, 0.0, 0.0)])
        rec.odometry(round(1.5 * S), 9.0, 9.0, 0.0, topic="/wheel_odom")  # not /odom: not the only one
        rec.odometry(round(1.6 * S), 9.0, 9.0, 0.0, topic="/odometry/filtered")
        rec.range("/sonar_0", round(1.5 * S), "sonar_0", 2.0)
    log = collect(path)
    assert log is not None
    # map -> odom turns by 90°: 1 m along odom's x is 1 m along map's y.
    np.testing.assert_allclose([log.robot_x_m[0], log.robot_y_m[0], log.robot_theta_rad[0]],
                               [1.0, 1.0, math.pi / 2], atol=1e-12)


def test_each_pose_source_can_be_chosen(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    with Recording(path) as rec:
        for t in (1.0, 2.0):
            rec.odometry(round(t * S), 1.0, 0.0, 0.0)
            rec.transforms(round(t * S), [("odom", "base_link", 2.0, 0.0, 0.0)])
            rec.pose_stamped(round(t * S), 3.0, 0.0, 0.0)
        rec.range("/sonar_0", round(1.5 * S), "sonar_0", 2.0)
    found = {}
    for source in PoseSource:
        log = collect(path, options(pose_source=source))
        assert log is not None
        found[source] = log.robot_x_m[0]
    assert found == {PoseSource.AUTO: 1.0, PoseSource.ODOMETRY: 1.0, PoseSource.TF: 2.0,
                     PoseSource.POSE_STAMPED: 3.0}
    log = collect(path, options(pose_topic="/robot_pose"))  # auto follows the topic's type
    assert log is not None and log.robot_x_m[0] == 3.0


def test_no_pose_is_an_error_that_says_what_the_file_has(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    with Recording(path) as rec:
        rec.pose_stamped(S, 3.0, 0.0, 0.0, topic="/a")
        rec.pose_stamped(S, 3.0, 0.0, 0.0, topic="/b")
        rec.range("/sonar_0", S, "sonar_0", 2.0)
    with pytest.raises(InputError, match=r"no robot pose.*PoseStamped on /a, /b"):
        collect(path)
    with pytest.raises(InputError, match="ros.pose_source is odometry, but there is no nav_msgs"):
        collect(path, options(pose_source=PoseSource.ODOMETRY))


def test_mounts_from_tf_static_else_the_ring_else_skipped(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    with Recording(path) as rec:
        rec.transforms(0, [("base_link", "sonar_ring", 0.1, 0.0, 0.0),
                           ("sonar_ring", "sonar_3", 0.2, 0.0, math.pi / 2)], static=True)
        odometry_line(rec, [1.0, 2.0], [0.0, 0.0], [0.0, 0.0])
        rec.range("/sonar_3", round(1.1 * S), "sonar_3", 1.0)
        rec.range("/ring/us5", round(1.2 * S), "", 1.0)  # no frame: the topic names it
        rec.range("/bumper_sonar", round(1.3 * S), "bumper", 1.0)
    log = collect(path)
    assert log is not None
    assert log.sensor.tolist() == [3, 5]
    ring_x, ring_y, ring_yaw = ring_mounts(Config().sensors)
    assert log.mount_x_m is not None and log.mount_y_m is not None and log.mount_yaw_rad is not None
    np.testing.assert_allclose(log.mount_x_m, [0.3, ring_x[5]], atol=1e-12)
    np.testing.assert_allclose(log.mount_y_m, [0.0, ring_y[5]], atol=1e-12)
    np.testing.assert_allclose(log.mount_yaw_rad, [math.pi / 2, ring_yaw[5]], atol=1e-12)
    sources = dict(log.mount_sources)
    assert sources[3] == "sonar_3 on /sonar_3: /tf_static base_link -> sonar_ring -> sonar_3"
    assert sources[5].startswith("/ring/us5 on /ring/us5: configured ring, transducer 5")
    assert log.skipped["no_mount"] == 1
    assert any("bumper" in w and "skipped" in w for w in log.warnings)


def test_unnumbered_transducers_are_numbered_by_mount_yaw(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    with Recording(path) as rec:
        rec.transforms(0, [("base_link", "right", 0.0, -0.1, -math.pi / 2),
                           ("base_link", "front", 0.1, 0.0, 0.0),
                           ("base_link", "left", 0.0, 0.1, math.pi / 2)], static=True)
        odometry_line(rec, [1.0, 2.0], [0.0, 0.0], [0.0, 0.0])
        for k, frame in enumerate(("right", "front", "left")):
            rec.range(f"/{frame}", S + k, frame, 1.0)
    log = collect(path)
    assert log is not None
    assert log.sensor.tolist() == [2, 0, 1]  # counter-clockwise from the robot's +x


def test_name_numbers() -> None:
    assert [name_number(n) for n in ("sonar_3", "sonar3_link", "/sonar/12/range", "us_7_frame",
                                     "base_link", "sonar_front")] == [3, 3, 12, 7, None, None]


def test_range_limits_come_from_the_message_and_rep117_values_are_kept(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    with Recording(path) as rec:
        odometry_line(rec, [1.0, 2.0], [0.0, 0.0], [0.0, 0.0])
        values = [math.inf, -math.inf, math.nan, 9.5, 0.1]
        for k, value in enumerate(values):
            rec.range("/sonar_0", S + k, "sonar_0", value, field_of_view=0.25, min_range=0.5,
                      max_range=4.0)
        rec.range("/sonar_1", S + 10, "sonar_1", 1.0, field_of_view=0.0, min_range=2.0,
                  max_range=1.0)
    log = collect(path)
    assert log is not None
    assert log.range_m[:2].tolist() == [math.inf, -math.inf] and math.isnan(log.range_m[2])
    assert log.range_m[3:5].tolist() == [9.5, float(np.float32(0.1))]
    assert log.beam_width_rad is not None and log.min_range_m is not None
    assert log.max_range_m is not None
    assert log.beam_width_rad.tolist() == [0.25] * 5 + [math.radians(30)]  # ω 0: the config's
    assert log.min_range_m.tolist() == [0.5] * 5 + [0.2]
    assert log.max_range_m.tolist() == [4.0] * 5 + [7.0]
    assert sum("sonar_1" in w for w in log.warnings) == 2


@pytest.mark.parametrize("policy", list(Infrared))
def test_infrared_readings_are_skipped_unless_asked_for(tmp_path: Path, policy: Infrared) -> None:
    path = tmp_path / "r.mcap"
    with Recording(path) as rec:
        odometry_line(rec, [1.0, 2.0], [0.0, 0.0], [0.0, 0.0])
        rec.range("/sonar_0", S, "sonar_0", 1.0)
        rec.range("/ir_1", S + 1, "ir_1", 0.5, radiation_type=1, field_of_view=0.05)
    log = collect(path, options(infrared=policy))
    assert log is not None
    if policy is Infrared.SKIP:
        assert log.sensor.tolist() == [0] and log.skipped["infrared"] == 1
        assert any("INFRARED" in w for w in log.warnings)
    else:
        assert log.sensor.tolist() == [0, 1] and not log.skipped


def test_only_infrared_readings_is_an_error_that_says_how_to_use_them(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    with Recording(path) as rec:
        odometry_line(rec, [1.0, 2.0], [0.0, 0.0], [0.0, 0.0])
        rec.range("/ir_1", S, "ir_1", 0.5, radiation_type=1)
    with pytest.raises(InputError, match="infrared 1.*ros.infrared: use"):
        collect(path)


def test_range_topics_select_and_an_unmatched_selection_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    with Recording(path) as rec:
        odometry_line(rec, [1.0, 2.0], [0.0, 0.0], [0.0, 0.0])
        rec.range("/sonar_0", S, "sonar_0", 1.0)
        rec.range("/sonar_1", S, "sonar_1", 1.0)
    log = collect(path, options(range_topics=("/sonar_1",)))
    assert log is not None and log.sensor.tolist() == [1]
    with pytest.raises(InputError, match=r"ros.range_topics \(/front\); the file has them on "
                                         r"/sonar_0, /sonar_1"):
        collect(path, options(range_topics=("/front",)))


def test_unknown_schemas_are_counted_not_used(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    with Recording(path) as rec:
        odometry_line(rec, [1.0, 2.0], [0.0, 0.0], [0.0, 0.0])
        rec.string("/chatter", S, "hello")
        rec.string("/chatter", S + 1, "again")
        rec.range("/sonar_0", S, "sonar_0", 1.0)
    log = read_log(path, LogOptions(sensor_count=20))
    assert len(log) == 1 and not log.skipped and log.ignored_messages == {"std_msgs/msg/String": 2}


def undecodable_recording(path: Path) -> None:
    """Two good Range messages and, between them, one whose frame_id claims 2 GB of string."""
    with Recording(path, compressed=False) as rec:
        odometry_line(rec, [1.0, 2.0], [0.0, 0.0], [0.0, 0.0])
        rec.range("/sonar_0", S, "sonar_0", 1.0)
        rec.range("/sonar_0", S + 1, "broken_0", 1.0)
        rec.range("/sonar_0", S + 2, "sonar_0", 1.0)
    data = path.read_bytes()
    name = b"broken_0\x00"
    good = len(name).to_bytes(4, "little") + name
    assert data.count(good) == 1
    path.write_bytes(data.replace(good, b"\xff\xff\xff\x7f" + name))


def test_an_undecodable_message_is_an_error_naming_topic_time_and_offset(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    undecodable_recording(path)
    with pytest.raises(InputError, match=r"/sonar_0 message at log time 1000000001 ns \(record at "
                                         r"byte \d+\): the CDR data do not decode"):
        collect(path)


def test_skip_bad_counts_undecodable_messages(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    undecodable_recording(path)
    log = collect(path, LogOptions(sensor_count=20, skip_bad=True))
    assert log is not None and len(log) == 2
    assert log.skipped["undecodable_message"] == 1
    assert "1000000001 ns" in log.problems[0]


def test_a_schema_that_does_not_parse_is_an_undecodable_message(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    with path.open("wb") as stream:
        writer = McapWriter(stream)
        writer.start(profile="ros2")
        schema = writer.register_schema("sensor_msgs/msg/Range", "ros2msg", b"float32[ range\n")
        channel = writer.register_channel("/sonar_0", "cdr", schema)
        writer.add_message(channel, S, b"\x00\x01\x00\x00", S)
        writer.finish()
    with pytest.raises(InputError, match="its schema sensor_msgs/msg/Range does not parse"):
        collect(path)


def test_a_zero_stamp_falls_back_to_the_log_time(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    with Recording(path) as rec:
        odometry_line(rec, [1.0, 2.0], [0.0, 2.0], [0.0, 0.0])
        rec.range("/sonar_0", 0, "sonar_0", 1.0, log_time_ns=round(1.5 * S))
    log = collect(path)
    assert log is not None and log.time_s.tolist() == [1.5] and log.robot_x_m.tolist() == [1.0]
    assert "header.stamp is zero on /sonar_0; their log times are used instead" in log.warnings


def test_ros_config_keys_are_checked() -> None:
    config = load_config(None, ["ros.range_topics=[/a, /b]", "ros.pose_source=tf",
                                "ros.base_frame=base_footprint"])
    assert config.ros.range_topics == ("/a", "/b")
    assert config.ros.pose_source is PoseSource.TF
    assert log_options(config).ros == config.ros and log_options(config).sensors == config.sensors
    for bad, message in (("ros.range_topics=/a", "expected a list of names"),
                         ("ros.pose_topic=3", "expected a name"),
                         ("ros.base_frame='base link'", "no spaces"),
                         ("ros.pose_source=gps", "expected one of auto, odometry, tf")):
        with pytest.raises(ConfigError, match=message):
            load_config(None, [bad])


def csv_twin(source: Path, mcap_path: Path, csv_path: Path, readings: int) -> None:
    """A ROS 2 recording of the first readings of a CSV log, and the CSV log it is equivalent to.

    Poses are sent at exactly the readings' stamps; even transducers are mounted by
    /tf_static at the configured ring's places, odd ones are left to the ring.
    Ranges are float32 in a Range, so the CSV twin holds the float32 values.
    """
    log = read_log(source, LogOptions(sensor_count=20))
    ring_x, ring_y, ring_yaw = ring_mounts(Config().sensors)
    rows = ["time,x,y,theta,sensor,range"]
    with Recording(mcap_path) as rec:
        rec.transforms(0, [("base_link", f"sonar_{k}", ring_x[k], ring_y[k], ring_yaw[k])
                           for k in range(0, 20, 2)], static=True)
        last = None
        for i in range(readings):
            time_ns = round(float(log.time_s[i]) * S)
            pose = (float(log.robot_x_m[i]), float(log.robot_y_m[i]), float(log.robot_theta_rad[i]))
            if (time_ns, pose) != last:
                rec.odometry(time_ns, *pose)
                last = (time_ns, pose)
            k = int(log.sensor[i])
            rec.range(f"/sonar_{k}", time_ns, f"sonar_{k}", float(log.range_m[i]),
                      field_of_view=FOV32, min_range=0.25, max_range=7.0)
            value = float(np.float32(log.range_m[i]))
            rows.append(f"{time_ns / S!r},{pose[0]!r},{pose[1]!r},{pose[2]!r},{k},{value!r}")
    csv_path.write_text("\n".join(rows) + "\n", encoding="utf-8")


def test_a_ros2_recording_fuses_to_the_labels_of_its_csv_twin(tmp_path: Path) -> None:
    mcap_path, csv_path = tmp_path / "room.mcap", tmp_path / "room.csv"
    csv_twin(ROOT / "samples" / "square_room.csv", mcap_path, csv_path, readings=800)
    # The configured ω is the recording's float32 field_of_view, to the last bit.
    config = load_config(None, [f"sensors.beam_width_deg={math.degrees(FOV32)!r}",
                                "sensors.min_range_m=0.25", "sensors.max_range_m=7.0"])
    assert config.sensors.beam_width_rad == FOV32
    from_mcap = fuse([mcap_path], config)
    from_csv = fuse([csv_path], config)
    assert from_mcap.summary["readings"] == from_csv.summary["readings"]
    assert from_mcap.summary["readings"]["used"] > 500
    assert np.array_equal(from_mcap.labels(), from_csv.labels())
    np.testing.assert_allclose(from_mcap.occupancy(), from_csv.occupancy(), rtol=0, atol=1e-9)


def test_fuse_uses_the_ros_config_and_reports_mount_sources(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    with Recording(path) as rec:
        rec.transforms(0, [("base_link", "sonar_0", 0.2, 0.0, 0.0)], static=True)
        for t in (1.0, 2.0):
            rec.odometry(round(t * S), 0.0, 0.0, 0.0, child="base_footprint")
            rec.transforms(round(t * S), [("odom", "base_link", 0.0, 0.0, 0.0)])
        rec.range("/sonar_0", round(1.5 * S), "sonar_0", 2.0)
        rec.range("/sonar_1", round(1.5 * S), "sonar_1", 2.0)
    summary = fuse([path], load_config(None, ["ros.pose_source=tf", "sensors.count=2"])).summary
    assert summary["mount_sources"] == [
        {"log": str(path), "sensor": 0, "source": "sonar_0 on /sonar_0: /tf_static base_link -> sonar_0"},
        {"log": str(path), "sensor": 1, "source": "sonar_1 on /sonar_1: configured ring, transducer 1 "
                                                  "(named by its frame sonar_1; no /tf_static chain "
                                                  "from base_link)"}]
    assert summary["readings"]["read"] == 2


def jittered_recording(path: Path, lags_s: dict[int, float], readings: int = 60) -> list[float]:
    """Readings of 4 transducers every 0.05 s (stamps), each logged ``lags_s[i]`` after its
    stamp (0.01 s by default), so that log-time order is not stamp order; the stamps."""
    stamps = [1.0 + 0.05 * i for i in range(readings)]
    with Recording(path) as rec:
        odometry_line(rec, [0.5, 1.0 + 0.05 * readings], [0.0, 3.0], [0.0, 0.3])
        for i in sorted(range(readings), key=lambda i: stamps[i] + lags_s.get(i, 0.01)):
            rec.range(f"/sonar_{i % 4}", round(stamps[i] * S), f"sonar_{i % 4}", 1.0 + 0.01 * i,
                      log_time_ns=round((stamps[i] + lags_s.get(i, 0.01)) * S))
    return [round(t * S) / S for t in stamps]


def test_out_of_order_stamps_within_the_window_come_out_sorted(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    lags = {i: 0.9 * ((i * 7) % 5) / 4 for i in range(60)}  # up to 0.9 s late: within 1 s
    stamps = jittered_recording(path, lags)
    chunks = list(iter_log(path, options(), chunk_readings=7))
    log = concat_logs(chunks)
    np.testing.assert_array_equal(log.time_s, np.array(stamps))
    np.testing.assert_array_equal(log.range_m, np.float32(1.0 + 0.01 * np.arange(60)))
    assert not log.skipped and not any("late" in w for w in log.warnings)
    assert len(chunks) >= 4 and all(np.all(np.diff(c.time_s) >= 0) for c in chunks)


def test_a_recording_read_in_small_chunks_gives_the_readings_read_whole(tmp_path: Path) -> None:
    mcap_path, csv_path = tmp_path / "room.mcap", tmp_path / "room.csv"
    csv_twin(ROOT / "samples" / "square_room.csv", mcap_path, csv_path, readings=300)
    whole = read_log(mcap_path, options())
    chunks = list(iter_log(mcap_path, options(), chunk_readings=7))
    assert len(chunks) > 10 and all(len(c) >= 7 for c in chunks[:-1])
    assert all(not c.mount_sources and not c.warnings for c in chunks[:-1])
    joined = concat_logs(chunks)
    for name in READING_FIELDS:
        ours, theirs = getattr(joined, name), getattr(whole, name)
        assert (ours is None and theirs is None) or np.array_equal(ours, theirs), name
    assert joined.mount_sources == whole.mount_sources and joined.warnings == whole.warnings
    assert joined.skipped == whole.skipped


def test_a_ros2_recording_fused_in_small_chunks_has_the_labels_of_its_csv_twin(
        tmp_path: Path) -> None:
    mcap_path, csv_path = tmp_path / "room.mcap", tmp_path / "room.csv"
    csv_twin(ROOT / "samples" / "square_room.csv", mcap_path, csv_path, readings=800)
    config = load_config(None, [f"sensors.beam_width_deg={math.degrees(FOV32)!r}",
                                "sensors.min_range_m=0.25", "sensors.max_range_m=7.0"])
    chunked = fuse_sources([functools.partial(iter_log, mcap_path, log_options(config), 7)], config)
    from_csv = fuse([csv_path], config)
    assert chunked.summary["readings"] == from_csv.summary["readings"]
    assert np.array_equal(chunked.labels(), from_csv.labels())
    np.testing.assert_allclose(chunked.occupancy(), from_csv.occupancy(), rtol=0, atol=1e-9)


def test_a_stamp_later_than_the_window_is_counted_late_with_a_warning(tmp_path: Path) -> None:
    path = tmp_path / "r.mcap"
    stamps = jittered_recording(path, {10: 1.6})  # stamped 1.5 s, logged after those of 3.1 s
    log = read_log(path, options())
    assert log.skipped == {"late_stamp": 1} and len(log) == 59
    np.testing.assert_array_equal(log.time_s, np.delete(np.array(stamps), 10))
    [warning] = [w for w in log.warnings if "late_stamp" in w]
    assert warning.startswith("1 Range readings are stamped more than ros.reorder_window_s (1 s)")
    assert "raise ros.reorder_window_s" in warning
    wider = read_log(path, options(reorder_window_s=2.0))
    assert not wider.skipped and wider.time_s.tolist() == stamps
    summary = fuse([path], load_config(None, ["sensors.count=4"])).summary
    assert summary["readings"]["skipped"] == {"late_stamp": 1}

"""``sonarmap info``: topics, counts, time span, pose source and transducers, without fusing."""

from __future__ import annotations

import math
from pathlib import Path

from click.testing import CliRunner, Result
from ros2_recording import Recording

from sonarmap.cli import main
from sonarmap.io.csv_log import LogOptions
from sonarmap.io.log_info import TopicInfo, TransducerInfo, log_info

S = 1_000_000_000


def run(*args: str) -> Result:
    result = CliRunner().invoke(main, list(args))
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    return result


def recording(path: Path, *, with_pose: bool = True) -> Path:
    with Recording(path) as rec:
        rec.transforms(0, [("base_link", "sonar_ring", 0.1, 0.0, 0.0),
                           ("sonar_ring", "sonar_3", 0.2, 0.0, math.pi / 2)], static=True)
        if with_pose:
            for t in (1.0, 2.0, 3.0):
                rec.odometry(round(t * S), t, 0.0, 0.0)
        for t in (1.5, 2.5, 3.5):
            rec.range("/sonar_3", round(t * S), "sonar_3", 1.0)
        rec.range("/sonar_7", round(2.0 * S), "sonar_7", 2.0)
        rec.string("/chatter", round(2.0 * S), "hello")
    return path


def test_log_info_of_a_ros2_recording(tmp_path: Path) -> None:
    info = log_info(recording(tmp_path / "r.mcap"), LogOptions(sensor_count=20))
    assert info.kind == "MCAP, ROS 2 recording"
    assert info.topics == (
        TopicInfo("/chatter", "std_msgs/msg/String", "ros2msg/cdr", 1),
        TopicInfo("/odom", "nav_msgs/msg/Odometry", "ros2msg/cdr", 3),
        TopicInfo("/sonar_3", "sensor_msgs/msg/Range", "ros2msg/cdr", 3),
        TopicInfo("/sonar_7", "sensor_msgs/msg/Range", "ros2msg/cdr", 1),
        TopicInfo("/tf_static", "tf2_msgs/msg/TFMessage", "ros2msg/cdr", 1),
    )
    assert info.log_time_ns == (0, 3_500_000_000)
    assert (info.readings, info.time_s) == (3, (1.5, 2.5))
    assert info.pose == "nav_msgs/msg/Odometry on /odom, odom -> base_link"
    assert info.transducers[0] == TransducerInfo(
        3, 2, "sonar_3 on /sonar_3: /tf_static base_link -> sonar_ring -> sonar_3")
    assert info.transducers[1].sensor == 7
    assert info.transducers[1].mount.startswith("sonar_7 on /sonar_7: configured ring, transducer 7")
    assert info.skipped == {"outside_pose_timeline": 1}
    assert info.ignored_messages == {"std_msgs/msg/String": 1}
    assert info.error is None


def test_info_command_lists_what_it_found(tmp_path: Path) -> None:
    result = run("info", str(recording(tmp_path / "r.mcap")))
    assert result.exit_code == 0, result.output
    out = result.stdout
    assert "MCAP, ROS 2 recording" in out and "log time: 0.000000000 s to 3.500000000 s" in out
    assert "/sonar_3    sensor_msgs/msg/Range" in out
    assert "readings: 3, 1.500 s to 2.500 s" in out
    assert "pose: nav_msgs/msg/Odometry on /odom" in out
    assert "/tf_static base_link -> sonar_ring -> sonar_3" in out
    assert "skipped: outside_pose_timeline 1" in out and "not used: std_msgs/msg/String 1" in out


def test_info_follows_the_ros_config(tmp_path: Path) -> None:
    path = recording(tmp_path / "r.mcap")
    result = run("info", str(path), "--set", "ros.range_topics=[/sonar_7]")
    assert result.exit_code == 0, result.output
    assert "transducers (1):" in result.stdout and "readings: 1," in result.stdout


def test_info_of_a_csv_log(tmp_path: Path) -> None:
    path = tmp_path / "log.csv"
    path.write_text("time,x,y,theta,sensor,range\n0.5,0,0,0,1,1.0\n1.5,0,0,0,1,\n2.0,0,0,0,4,2.0\n",
                    encoding="utf-8")
    result = run("info", str(path))
    assert result.exit_code == 0, result.output
    assert "CSV log" in result.stdout and "topics" not in result.stdout
    assert "readings: 3, 0.500 s to 2.000 s (1.500 s)" in result.stdout
    assert "   1         2 readings  configured ring" in result.stdout


def test_a_recording_without_a_pose_is_described_then_exit_1(tmp_path: Path) -> None:
    result = run("info", str(recording(tmp_path / "r.mcap", with_pose=False)))
    assert result.exit_code == 1
    assert "/sonar_3    sensor_msgs/msg/Range" in result.stdout
    assert "unusable:" in result.stdout and "no robot pose" in result.stderr


def test_a_missing_log_is_one_line_exit_1(tmp_path: Path) -> None:
    result = run("info", str(tmp_path / "none.mcap"))
    assert result.exit_code == 1 and "no such file" in result.stderr

"""Building ROS 2 recordings (MCAP) for tests with an independent writer (mcap_ros2.writer).

The schemas are the .msg texts of ros2/common_interfaces and ros2/geometry2
(comments dropped), each followed by its dependencies as the ROS 2 MCAP
profile lays them out: a line of 80 ``=`` and ``MSG: pkg/Type``.
"""

from __future__ import annotations

import math
from pathlib import Path
from types import TracebackType

from mcap.records import Schema
from mcap.writer import CompressionType
from mcap_ros2.writer import Writer

from sonarmap.io.csv_log import LogOptions
from sonarmap.io.mcap_records import McapReadReport, iter_mcap_messages
from sonarmap.io.ros2_mcap import Ros2Collector
from sonarmap.readings import SonarLog

SEPARATOR = "=" * 80

TIME = "int32 sec\nuint32 nanosec\n"
HEADER = "builtin_interfaces/Time stamp\nstring frame_id\n"
POINT = VECTOR3 = "float64 x\nfloat64 y\nfloat64 z\n"
QUATERNION = "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"
POSE = "Point position\nQuaternion orientation\n"
TRANSFORM = "Vector3 translation\nQuaternion rotation\n"
RANGE_HUMBLE = """std_msgs/Header header
uint8 ULTRASOUND=0
uint8 INFRARED=1
uint8 radiation_type
float32 field_of_view
float32 min_range
float32 max_range
float32 range
"""
RANGE_JAZZY = RANGE_HUMBLE + "float32 variance\n"
ODOMETRY = """std_msgs/Header header
string child_frame_id
geometry_msgs/PoseWithCovariance pose
geometry_msgs/TwistWithCovariance twist
"""
POSE_WITH_COVARIANCE = "Pose pose\nfloat64[36] covariance\n"
TWIST_WITH_COVARIANCE = "Twist twist\nfloat64[36] covariance\n"
TWIST = "Vector3  linear\nVector3  angular\n"
POSE_STAMPED = "std_msgs/Header header\nPose pose\n"
TF_MESSAGE = "geometry_msgs/TransformStamped[] transforms\n"
TRANSFORM_STAMPED = "std_msgs/Header header\nstring child_frame_id\nTransform transform\n"

DEPENDENCIES = {
    "std_msgs/Header": HEADER, "builtin_interfaces/Time": TIME,
    "geometry_msgs/PoseWithCovariance": POSE_WITH_COVARIANCE, "geometry_msgs/Pose": POSE,
    "geometry_msgs/Point": POINT, "geometry_msgs/Quaternion": QUATERNION,
    "geometry_msgs/TwistWithCovariance": TWIST_WITH_COVARIANCE, "geometry_msgs/Twist": TWIST,
    "geometry_msgs/Vector3": VECTOR3, "geometry_msgs/TransformStamped": TRANSFORM_STAMPED,
    "geometry_msgs/Transform": TRANSFORM,
}
SCHEMAS = {
    "range_humble": ("sensor_msgs/msg/Range", RANGE_HUMBLE, ["std_msgs/Header",
                                                              "builtin_interfaces/Time"]),
    "range_jazzy": ("sensor_msgs/msg/Range", RANGE_JAZZY, ["std_msgs/Header",
                                                            "builtin_interfaces/Time"]),
    "odometry": ("nav_msgs/msg/Odometry", ODOMETRY, [
        "std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/PoseWithCovariance",
        "geometry_msgs/Pose", "geometry_msgs/Point", "geometry_msgs/Quaternion",
        "geometry_msgs/TwistWithCovariance", "geometry_msgs/Twist", "geometry_msgs/Vector3"]),
    "tf": ("tf2_msgs/msg/TFMessage", TF_MESSAGE, [
        "geometry_msgs/TransformStamped", "std_msgs/Header", "builtin_interfaces/Time",
        "geometry_msgs/Transform", "geometry_msgs/Vector3", "geometry_msgs/Quaternion"]),
    "pose_stamped": ("geometry_msgs/msg/PoseStamped", POSE_STAMPED, [
        "std_msgs/Header", "builtin_interfaces/Time", "geometry_msgs/Pose",
        "geometry_msgs/Point", "geometry_msgs/Quaternion"]),
    "string": ("std_msgs/msg/String", "string data\n", []),
}


def schema_text(key: str) -> str:
    _, text, dependencies = SCHEMAS[key]
    return text + "".join(f"{SEPARATOR}\nMSG: {name}\n{DEPENDENCIES[name]}" for name in dependencies)


def stamp(time_ns: int) -> dict[str, int]:
    return {"sec": time_ns // 1_000_000_000, "nanosec": time_ns % 1_000_000_000}


def header(time_ns: int, frame: str) -> dict[str, object]:
    return {"stamp": stamp(time_ns), "frame_id": frame}


def quaternion(yaw_rad: float) -> dict[str, float]:
    return {"x": 0.0, "y": 0.0, "z": math.sin(yaw_rad / 2), "w": math.cos(yaw_rad / 2)}


def pose(x: float, y: float, yaw: float) -> dict[str, object]:
    return {"position": {"x": x, "y": y, "z": 0.0}, "orientation": quaternion(yaw)}


class Recording:
    """A ROS 2 MCAP being written: one method per message kind, times in ns."""

    def __init__(self, path: Path, range_layout: str = "range_jazzy", *,
                 compressed: bool = True) -> None:
        self.path = path
        self.range_layout = range_layout
        # Uncompressed and without CRCs, a test can damage one message's bytes in place.
        self.writer = Writer(str(path), compression=CompressionType.ZSTD if compressed
                             else CompressionType.NONE, enable_crcs=compressed)
        self.schemas: dict[str, Schema] = {}

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 trace: TracebackType | None) -> None:
        self.writer.finish()

    def _write(self, key: str, topic: str, message: dict[str, object], log_time_ns: int) -> None:
        if key not in self.schemas:
            self.schemas[key] = self.writer.register_msgdef(SCHEMAS[key][0], schema_text(key))
        self.writer.write_message(topic, self.schemas[key], message, log_time=log_time_ns)

    def range(self, topic: str, time_ns: int, frame: str, range_m: float, *,
              field_of_view: float = math.radians(30), min_range: float = 0.25,
              max_range: float = 7.0, radiation_type: int = 0, log_time_ns: int | None = None
              ) -> None:
        message: dict[str, object] = {
            "header": header(time_ns, frame), "radiation_type": radiation_type,
            "field_of_view": field_of_view, "min_range": min_range, "max_range": max_range,
            "range": range_m, "variance": 0.0,
        }
        self._write(self.range_layout, topic, message, log_time_ns or time_ns)

    def odometry(self, time_ns: int, x: float, y: float, yaw: float, *, topic: str = "/odom",
                 frame: str = "odom", child: str = "base_link") -> None:
        self._write("odometry", topic, {
            "header": header(time_ns, frame), "child_frame_id": child,
            "pose": {"pose": pose(x, y, yaw), "covariance": [0.0] * 36},
            "twist": {"twist": {"linear": {"x": 0.0, "y": 0.0, "z": 0.0},
                                "angular": {"x": 0.0, "y": 0.0, "z": 0.0}},
                      "covariance": [0.0] * 36},
        }, time_ns)

    def pose_stamped(self, time_ns: int, x: float, y: float, yaw: float, *,
                     topic: str = "/robot_pose", frame: str = "map") -> None:
        self._write("pose_stamped", topic, {"header": header(time_ns, frame),
                                            "pose": pose(x, y, yaw)}, time_ns)

    def transforms(self, time_ns: int, links: list[tuple[str, str, float, float, float]], *,
                   static: bool = False) -> None:
        """(parent, child, x, y, yaw) links on /tf, or on /tf_static."""
        self._write("tf", "/tf_static" if static else "/tf", {"transforms": [
            {"header": header(time_ns, parent), "child_frame_id": child,
             "transform": {"translation": {"x": x, "y": y, "z": 0.1}, "rotation": quaternion(yaw)}}
            for parent, child, x, y, yaw in links]}, time_ns)

    def string(self, topic: str, time_ns: int, text: str) -> None:
        self._write("string", topic, {"data": text}, time_ns)


def collect(path: Path, options: LogOptions | None = None) -> SonarLog | None:
    """Feed every message of ``path`` to a :class:`Ros2Collector`, as the MCAP reader does."""
    collector = Ros2Collector(path, options or LogOptions(sensor_count=20))
    for message in iter_mcap_messages(path, McapReadReport()):
        collector.accept(message)
    return collector.finish()

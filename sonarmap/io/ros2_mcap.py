"""ROS 2 recordings (MCAP, ``ros2msg`` schemas, CDR messages) as sonar logs.

A recording is read in two passes over its messages, in file order, keeping only
numbers (compact arrays, never message objects).  The first,
:class:`Ros2Collector`, keeps the poses and transforms and notes the Range
topics and frames; then :meth:`~Ros2Collector.second_pass` decides the pose
source, the base frame and the transducers' indices and mounts, and the second,
:class:`~sonarmap.io.ros2_readings.Ros2Readings`, reads the Range messages
again and gives their readings as they come, in stamp order, each with the pose
at its stamp (:mod:`sonarmap.io.ros2_readings`: the reorder window,
``late_stamp``).  Memory holds the poses and a bounded window of readings,
whatever the number of Range messages.  What it uses:

readings
    ``sensor_msgs/msg/Range`` on every topic (or those of ``ros.range_topics``),
    decoded by the schema embedded in the file, so both the Humble layout and
    the Iron/Jazzy one with ``float32 variance`` read the same (variance is not
    used).  ``header.stamp`` is the reading's time; ranges keep their REP 117
    meaning (-inf too close, +inf no echo, NaN erroneous) and a finite range
    outside [min_range, max_range] is kept, for the classification to judge
    against that reading's limits.  ``field_of_view`` (ω), ``min_range`` and
    ``max_range`` override the ``sensors.*`` values for that reading; a value
    that cannot be one (ω not in (0, 90°), a negative or non-finite limit,
    max < min) falls back to the configured one with a warning.
infrared
    ``radiation_type`` INFRARED readings are skipped and counted (``infrared``)
    unless ``ros.infrared: use``: the spatial interpretation models of §3 and
    the safety circle of §4 are the wide ultrasonic lobe's and its specular
    reflections; an infrared ranger's narrow beam and different failures are
    not what they model, and mixed into a sonar ring they would take part in
    its half-scans.
robot pose
    ``nav_msgs/msg/Odometry`` (``ros.pose_topic``, default ``/odom``), the
    ``/tf`` chain (``tf2_msgs/msg/TFMessage``) from ``ros.fixed_frame`` (map,
    else odom) to ``ros.base_frame``, or ``geometry_msgs/msg/PoseStamped``;
    ``ros.pose_source: auto`` takes the first of these the file has.  The pose
    at each reading's stamp is interpolated (:mod:`sonarmap.io.ros2_frames`);
    readings outside the pose timeline are skipped and counted
    (``outside_pose_timeline``).
mounts
    ``/tf_static``, else the configured ring (:mod:`sonarmap.io.ros2_transducers`);
    ``mount_sources`` says which, per transducer.

A message that does not decode (or lacks the fields of its type) is an
:class:`InputError` naming the topic, log time and byte offset, or with
``skip_bad`` a skip counted as ``undecodable_message``.  Messages of other types
are not accepted; the caller counts them.  A zero stamp (a driver that never
set it) is replaced by the log time, with a warning.

References: the message definitions of ros2/common_interfaces
(sensor_msgs/msg/Range.msg, nav_msgs/msg/Odometry.msg,
geometry_msgs/msg/PoseStamped.msg, TransformStamped.msg) and ros2/geometry2
(tf2_msgs/msg/TFMessage.msg); REP 103 (units, axes), REP 105 (map, odom,
base_link), REP 117 (non-finite ranges); the MCAP ROS 2 profile
(https://mcap.dev/spec/registry: schema encoding ``ros2msg``, message
encoding ``cdr``).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory

from sonarmap.config import Infrared
from sonarmap.errors import InputError
from sonarmap.io.csv_log import MAX_PROBLEMS_KEPT, LogOptions
from sonarmap.io.mcap_records import McapMessage, McapReadReport, iter_mcap_messages
from sonarmap.io.ros2_cdr import fast_decoder
from sonarmap.io.ros2_frames import FrameTree, Planar, Timeline, quaternion_yaw
from sonarmap.io.ros2_poses import PoseChoice, choose_pose
from sonarmap.io.ros2_readings import FirstPass, RangeReading, Ros2Readings
from sonarmap.io.ros2_transducers import Transducer, place_transducers, unplaced_message
from sonarmap.readings import SonarLog

RANGE = "sensor_msgs/msg/Range"
ODOMETRY = "nav_msgs/msg/Odometry"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
TF_TOPICS = ("/tf", "/tf_static")
INFRARED = 1  # sensor_msgs/Range radiation_type
_ROS2_SCHEMA, _CDR = "ros2msg", "cdr"


def _with_fast_path(schema: Schema, general: Callable[[bytes], Any]) -> Callable[[bytes], Any]:
    """``general`` itself, or :func:`~sonarmap.io.ros2_cdr.fast_decoder`'s falling back to it."""
    try:
        fast = fast_decoder(schema.name, schema.data.decode("utf-8"))
    except UnicodeDecodeError:
        fast = None
    if fast is None:
        return general

    def decode(data: bytes) -> Any:
        message = fast(data)
        return general(data) if message is None else message
    return decode


def type_name(schema: Schema | None, message_encoding: str) -> str | None:
    """``pkg/msg/Type`` of a ROS 2 message (``pkg/Type`` spelled either way), else None."""
    if schema is None or schema.encoding != _ROS2_SCHEMA or message_encoding != _CDR:
        return None
    package, _, name = schema.name.rpartition("/")
    return f"{package.removesuffix('/msg')}/msg/{name}" if package else schema.name


class PoseTopic:
    """The poses of one Odometry or PoseStamped topic, and its frames as first seen."""

    def __init__(self, frame: str, child_frame: str) -> None:
        self.frame = frame
        self.child_frame = child_frame
        self.timeline = Timeline()


class Ros2Collector:
    """The first pass over a ROS 2 recording: its poses, transforms and Range frames.

    See the module docstring; :meth:`finish` runs the second pass too, for the
    whole log at once.
    """

    def __init__(self, path: Path, options: LogOptions) -> None:
        self.path = path
        self.options = options
        self.ros = options.ros
        self.sensors = options.ring()
        self._factory = DecoderFactory()
        self._decoders: dict[int, Callable[[bytes], Any]] = {}
        self._broken: dict[int, str] = {}
        self._handlers: dict[str, Callable[[McapMessage, Any], None]] = {
            RANGE: self._range, ODOMETRY: self._odometry, TF_MESSAGE: self._tf,
            POSE_STAMPED: self._pose_stamped,
        }
        self.transducers: list[Transducer] = []
        self._ids: dict[str, int] = {}  # frame (or topic) -> place in transducers
        self._first_pass = True  # the second pass neither counts nor reports what the first did
        self.odometry: dict[str, PoseTopic] = {}
        self.poses: dict[str, PoseTopic] = {}
        self.frames = FrameTree()
        self.unselected: Counter[str] = Counter()
        self.range_messages = 0
        self.unstamped: dict[str, None] = {}  # topics with zero stamps, in order
        self.skipped: Counter[str] = Counter()
        self.problems: list[str] = []
        self.warnings: dict[str, None] = {}  # ordered, without repeats
        self.pose: PoseChoice | None = None

    def accept(self, message: McapMessage) -> bool:
        """Use ``message`` if it is a type this collector reads; False for any other message."""
        kind = type_name(message.schema, message.channel.message_encoding)
        handler = self._handlers.get(kind or "")
        topic = message.channel.topic
        if handler is None or (kind == TF_MESSAGE and topic not in TF_TOPICS):
            return False
        if kind == RANGE:
            if self.ros.range_topics and topic not in self.ros.range_topics:
                self.unselected[topic] += 1
                return True
            self.range_messages += 1
        decoded = self._decode(message)
        if decoded is not None:
            try:
                handler(message, decoded)
            except NotFinite as err:
                self._bad(message, str(err))
            except (AttributeError, TypeError, ValueError, OverflowError) as err:
                self._bad(message, f"it lacks the fields of {kind} ({err})")
        return True

    def _decode(self, message: McapMessage) -> Any:
        schema = message.schema
        assert schema is not None  # type_name() checked it
        decoder = self._decoders.get(schema.id)
        if decoder is None and schema.id not in self._broken:
            try:
                found = self._factory.decoder_for(message.channel.message_encoding, schema)
            except Exception as err:  # the msg-definition parser raises many kinds on bad text
                self._broken[schema.id] = f"its schema {schema.name} does not parse ({err})"
            else:
                if found is None:
                    self._broken[schema.id] = f"no decoder for schema {schema.name}"
                else:
                    decoder = self._decoders[schema.id] = _with_fast_path(schema, found)
        if decoder is None:
            self._bad(message, self._broken[schema.id])
            return None
        try:
            return decoder(message.data)
        except Exception as err:  # CDR parsing of arbitrary bytes: struct, index, unicode errors
            self._bad(message, f"the CDR data do not decode as {schema.name} "
                               f"({type(err).__name__}: {err})")
            return None

    def _bad(self, message: McapMessage, problem: str) -> None:
        if not self._first_pass:
            return
        text = (f"{self.path}: {message.channel.topic} message at log time "
                f"{message.log_time_ns} ns (record at byte {message.offset}): {problem}")
        if not self.options.skip_bad:
            raise InputError(text + " (--skip-bad skips such messages, counting them)")
        self.skipped["undecodable_message"] += 1
        if len(self.problems) < MAX_PROBLEMS_KEPT:
            self.problems.append(text)

    def _stamp_ns(self, message: McapMessage, header: Any) -> int:
        stamp_ns = int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)
        if stamp_ns == 0 and message.log_time_ns != 0:
            self.unstamped[message.channel.topic] = None
            return message.log_time_ns
        return stamp_ns

    def _range(self, message: McapMessage, msg: Any) -> None:
        found = self._range_fields(message, msg)
        if found is None:
            return
        frame, topic = found[0], message.channel.topic
        key = frame or topic
        number = self._ids.get(key)
        if number is None:
            number = self._ids[key] = len(self.transducers)
            self.transducers.append(Transducer(frame, topic))
        self.transducers[number].readings += 1

    def _range_fields(self, message: McapMessage, msg: Any
                      ) -> tuple[str, int, float, float, float, float] | None:
        """Frame, stamp, range, field_of_view, min_range, max_range; None: INFRARED, skipped."""
        frame = _frame(msg.header.frame_id)
        stamp_ns = self._stamp_ns(message, msg.header)
        values = (float(msg.range), float(msg.field_of_view), float(msg.min_range),
                  float(msg.max_range))
        if int(msg.radiation_type) == INFRARED and self.ros.infrared is Infrared.SKIP:
            if self._first_pass:
                self.skipped["infrared"] += 1
                self.warnings[f"{message.channel.topic}: INFRARED Range readings are skipped "
                              f"(ros.infrared: skip; the beam models are the sonar's)"] = None
            return None
        return (frame, stamp_ns, *values)

    def reading_of(self, message: McapMessage) -> RangeReading | None:
        """In the second pass: the reading of a message the first pass counted as one, else None."""
        kind = type_name(message.schema, message.channel.message_encoding)
        topic = message.channel.topic
        if kind != RANGE or (self.ros.range_topics and topic not in self.ros.range_topics):
            return None
        decoded = self._decode(message)
        if decoded is None:
            return None
        try:
            found = self._range_fields(message, decoded)
        except (AttributeError, TypeError, ValueError, OverflowError):
            return None  # the first pass counted it (or stopped the run)
        if found is None:
            return None
        frame, stamp_ns, range_m, fov, low, high = found
        number = self._ids.get(frame or topic)
        return None if number is None else (number, stamp_ns, range_m, fov, low, high)

    def _odometry(self, message: McapMessage, msg: Any) -> None:
        self._pose_message(self.odometry, message, msg, msg.pose.pose, _frame(msg.child_frame_id))

    def _pose_stamped(self, message: McapMessage, msg: Any) -> None:
        self._pose_message(self.poses, message, msg, msg.pose, "")

    def _pose_message(self, topics: dict[str, PoseTopic], message: McapMessage, msg: Any,
                      pose: Any, child_frame: str) -> None:
        stamp_ns = self._stamp_ns(message, msg.header)
        planar = _planar(pose.position, pose.orientation)
        topic = topics.get(message.channel.topic)
        if topic is None:
            topic = topics[message.channel.topic] = PoseTopic(_frame(msg.header.frame_id), child_frame)
        topic.timeline.append(stamp_ns, planar)

    def _tf(self, message: McapMessage, msg: Any) -> None:
        static = message.channel.topic == "/tf_static"
        # every transform checked before any is used: a bad message is skipped whole
        links = [(_frame(t.header.frame_id), _frame(t.child_frame_id), t.header,
                  _planar(t.transform.translation, t.transform.rotation)) for t in msg.transforms]
        for parent, child, header, planar in links:
            if static:
                self.frames.add_static(parent, child, planar)
            else:
                self.frames.add_dynamic(parent, child, self._stamp_ns(message, header), planar)

    # Readings need the whole pose timeline and the tf tree, known only at the end of
    # the file: the first pass gives none; the second pass gives them.
    pending = 0

    def take(self) -> SonarLog:
        raise AssertionError("a ROS 2 recording's readings come in the second pass")

    def second_pass(self) -> Ros2Readings | None:
        """After the first pass: decide the pose source, the base frame and the mounts, and
        return the collector of the second pass; None when the file has no Range readings."""
        if not self.transducers:
            self._check_no_readings()
            return None
        self._first_pass = False
        self.pose = choose_pose(self.path, self.ros, self.odometry, self.poses, self.frames)
        placements = place_transducers(self.transducers, self.frames, self.pose.base_frame,
                                       self.sensors)
        for transducer, placement in zip(self.transducers, placements, strict=True):
            if placement is None:
                self.warnings[unplaced_message(transducer, self.pose.base_frame, self.sensors)] = None
        if self.unstamped:
            self.warnings[f"header.stamp is zero on {', '.join(self.unstamped)}; their log times "
                          f"are used instead"] = None
        for conflict in sorted(self.frames.conflicts):
            self.warnings[f"tf: frame {conflict} has two parents; the first is kept"] = None
        first = FirstPass(self.path, self.pose, tuple(self.transducers), tuple(placements),
                          self.sensors, round(self.ros.reorder_window_s * 1e9),
                          Counter(self.skipped), tuple(self.problems), tuple(self.warnings))
        return Ros2Readings(first, self.reading_of)

    def finish(self) -> SonarLog | None:
        """The whole log, or None when the file has no Range messages.

        The second pass runs here, over the file once more, its readings held
        together; :func:`~sonarmap.io.mcap_log.iter_mcap_log` runs it itself and
        gives them in chunks.
        """
        readings = self.second_pass()
        if readings is None:
            return None
        for message in iter_mcap_messages(self.path, McapReadReport(),
                                          skip_bad=self.options.skip_bad):
            readings.accept(message)
        return readings.finish()

    def _check_no_readings(self) -> None:
        """Range messages none of which can be used are an error, not "no Range messages"."""
        if self.range_messages:
            why = ", ".join(f"{reason} {count:,}" for reason, count in self.skipped.most_common())
            first = f"; the first: {self.problems[0]}" if self.problems else ""
            hint = "; set ros.infrared: use to read them" if self.skipped["infrared"] else ""
            raise InputError(f"{self.path}: no usable Range readings: all {self.range_messages:,} "
                             f"are skipped ({why}){first}{hint}")
        if self.unselected:
            found = ", ".join(sorted(self.unselected))
            raise InputError(f"{self.path}: no sensor_msgs/msg/Range messages on ros.range_topics "
                             f"({', '.join(self.ros.range_topics)}); the file has them on {found}")


def _frame(name: str) -> str:
    """A frame name as tf2 spells it (no leading slash)."""
    return str(name).lstrip("/")


class NotFinite(ValueError):
    """A pose or transform with a NaN or infinite coordinate: no place for a robot or a sonar."""


def _planar(position: Any, orientation: Any) -> Planar:
    values = (float(position.x), float(position.y), float(orientation.x), float(orientation.y),
              float(orientation.z), float(orientation.w))
    if not all(map(math.isfinite, values)):
        raise NotFinite(f"its pose is not finite: position x, y {values[0]!r}, {values[1]!r}, "
                        f"orientation x, y, z, w {', '.join(map(repr, values[2:]))}")
    return Planar(values[0], values[1], quaternion_yaw(*values[2:]))


__all__ = ["Ros2Collector", "type_name"]

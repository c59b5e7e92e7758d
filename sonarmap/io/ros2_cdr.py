"""Direct CDR decoders for the four ROS 2 message types a sonar recording is made of.

The general decoder (``mcap_ros2``) reads any message field by field from its
schema, in Python, one ``struct`` call per number: an Odometry message (two 6×6
covariances) takes ~75 of them, and the poses and Range readings of a recording
are decoded in both of its passes.  These four types have fixed layouts, so when
a schema *is* one of them, exactly as ROS 2 defines it, its messages are read
here with a few ``struct`` calls, skipping the fields sonarmap does not use.

The layouts are the ``.msg`` definitions of ros2/common_interfaces (Range,
Odometry, PoseStamped, Header, Time, Pose, ...) and ros2/geometry2 (TFMessage,
TransformStamped); Range has ``variance`` since Jazzy.  Their encoding is OMG CDR
as ROS 2's rmw writes it: a 4-byte encapsulation header whose second byte's low
bit says little-endian, then each primitive aligned to its size counted from
after the header; a string is a uint32 length counting its terminating NUL, then
its bytes; a sequence a uint32 count, then its elements.

:func:`fast_decoder` recognises a schema from its text, dependencies included,
and returns None for anything else (the general decoder takes those).  A fast
decoder returns None for data it does not read exactly as the general decoder
would (short, a string past the end or not UTF-8), so the caller falls back to
the general one and errors are reported one way.  Tested against ``mcap_ros2``
on generated and on damaged messages.
"""

from __future__ import annotations

import re
import struct
from collections.abc import Callable
from typing import Any, NamedTuple

# The definitions (type, name) of every type the four messages are made of.
DEFINITIONS: dict[str, tuple[tuple[str, str], ...]] = {
    "builtin_interfaces/Time": (("int32", "sec"), ("uint32", "nanosec")),
    "std_msgs/Header": (("builtin_interfaces/Time", "stamp"), ("string", "frame_id")),
    "geometry_msgs/Point": (("float64", "x"), ("float64", "y"), ("float64", "z")),
    "geometry_msgs/Vector3": (("float64", "x"), ("float64", "y"), ("float64", "z")),
    "geometry_msgs/Quaternion": (("float64", "x"), ("float64", "y"), ("float64", "z"),
                                 ("float64", "w")),
    "geometry_msgs/Pose": (("geometry_msgs/Point", "position"),
                           ("geometry_msgs/Quaternion", "orientation")),
    "geometry_msgs/PoseWithCovariance": (("geometry_msgs/Pose", "pose"),
                                         ("float64[36]", "covariance")),
    "geometry_msgs/Twist": (("geometry_msgs/Vector3", "linear"), ("geometry_msgs/Vector3", "angular")),
    "geometry_msgs/TwistWithCovariance": (("geometry_msgs/Twist", "twist"),
                                          ("float64[36]", "covariance")),
    "geometry_msgs/Transform": (("geometry_msgs/Vector3", "translation"),
                                ("geometry_msgs/Quaternion", "rotation")),
    "geometry_msgs/TransformStamped": (("std_msgs/Header", "header"), ("string", "child_frame_id"),
                                       ("geometry_msgs/Transform", "transform")),
    "geometry_msgs/PoseStamped": (("std_msgs/Header", "header"), ("geometry_msgs/Pose", "pose")),
    "nav_msgs/Odometry": (("std_msgs/Header", "header"), ("string", "child_frame_id"),
                          ("geometry_msgs/PoseWithCovariance", "pose"),
                          ("geometry_msgs/TwistWithCovariance", "twist")),
    "tf2_msgs/TFMessage": (("geometry_msgs/TransformStamped[]", "transforms"),),
    "sensor_msgs/Range": (("std_msgs/Header", "header"), ("uint8", "radiation_type"),
                          ("float32", "field_of_view"), ("float32", "min_range"),
                          ("float32", "max_range"), ("float32", "range")),
}
_RANGE_JAZZY = (*DEFINITIONS["sensor_msgs/Range"], ("float32", "variance"))


class Stamp(NamedTuple):
    sec: int
    nanosec: int


class Header(NamedTuple):
    stamp: Stamp
    frame_id: str


class Vector(NamedTuple):
    """A Point or a Vector3."""

    x: float
    y: float
    z: float


class Quaternion(NamedTuple):
    x: float
    y: float
    z: float
    w: float


class Pose(NamedTuple):
    position: Vector
    orientation: Quaternion


class Covariant(NamedTuple):
    """A PoseWithCovariance, without its covariance."""

    pose: Pose


class Odometry(NamedTuple):
    """The fields of ``nav_msgs/msg/Odometry`` sonarmap reads (not the covariance, not the twist)."""

    header: Header
    child_frame_id: str
    pose: Covariant


class PoseStamped(NamedTuple):
    header: Header
    pose: Pose


class Transform(NamedTuple):
    translation: Vector
    rotation: Quaternion


class TransformStamped(NamedTuple):
    header: Header
    child_frame_id: str
    transform: Transform


class TFMessage(NamedTuple):
    transforms: list[TransformStamped]


class Range(NamedTuple):
    """The fields of ``sensor_msgs/msg/Range`` sonarmap reads (not ``variance``)."""

    header: Header
    radiation_type: int
    field_of_view: float
    min_range: float
    max_range: float
    range: float


class _Decline(Exception):
    """The data are not read here: the general decoder decides what they are."""


def _structs(little: bool) -> dict[str, struct.Struct]:
    order = "<" if little else ">"
    return {name: struct.Struct(order + code) for name, code in
            (("u32", "I"), ("stamp", "iI"), ("pose", "7d"))}


_STRUCTS = {True: _structs(True), False: _structs(False)}
_POSE_BYTES = 7 * 8
_COVARIANCE_BYTES = 36 * 8
_TWIST_WITH_COVARIANCE_BYTES = 6 * 8 + _COVARIANCE_BYTES


class _Reader:
    """A position in CDR data, read as the general decoder reads it."""

    __slots__ = ("data", "offset", "s")

    def __init__(self, data: bytes) -> None:
        if len(data) < 4:
            raise _Decline
        self.data, self.offset, self.s = data, 4, _STRUCTS[data[1] & 1 == 1]

    def align(self, size: int) -> None:
        self.offset += -(self.offset - 4) % size

    def skip(self, size: int, count: int = 1) -> None:
        """Pass ``count`` aligned primitives of ``size`` bytes (they must be there)."""
        self.align(size)
        self.offset += size * count
        if self.offset > len(self.data):
            raise _Decline

    def unpack(self, layout: str, size: int) -> tuple[Any, ...]:
        self.align(size)
        shape = self.s[layout]
        if self.offset + shape.size > len(self.data):
            raise _Decline
        values = shape.unpack_from(self.data, self.offset)
        self.offset += shape.size
        return values

    def string(self) -> str:
        (length,) = self.unpack("u32", 4)
        start = self.offset
        self.offset += length
        if self.offset >= len(self.data):  # a string is never the last field of these messages
            raise _Decline
        try:
            return self.data[start:self.offset - 1].decode("utf-8") if length > 1 else ""
        except UnicodeDecodeError:
            raise _Decline from None

    def header(self) -> Header:
        sec, nanosec = self.unpack("stamp", 4)
        return Header(Stamp(sec, nanosec), self.string())

    def pose(self) -> Pose:
        px, py, pz, qx, qy, qz, qw = self.unpack("pose", 8)
        return Pose(Vector(px, py, pz), Quaternion(qx, qy, qz, qw))


def _odometry(reader: _Reader) -> Odometry:
    header, child = reader.header(), reader.string()
    pose = reader.pose()
    reader.skip(8, 36 + 6 + 36)  # the pose's covariance, the twist and its covariance
    return Odometry(header, child, Covariant(pose))


def _pose_stamped(reader: _Reader) -> PoseStamped:
    return PoseStamped(reader.header(), reader.pose())


def _tf_message(reader: _Reader) -> TFMessage:
    (count,) = reader.unpack("u32", 4)
    # each transform takes at least 12 + 4 + 56 bytes: a count beyond the data is damage
    if count * 72 > len(reader.data) - reader.offset:
        raise _Decline
    transforms = []
    for _ in range(count):
        header, child = reader.header(), reader.string()
        pose = reader.pose()
        transforms.append(TransformStamped(header, child, Transform(*pose)))
    return TFMessage(transforms)


def _range(floats: int) -> Callable[[bytes], Range | None]:
    """Range, read flat: it is most of a recording's messages."""
    heads = {little: struct.Struct(("<" if little else ">") + "iII") for little in (True, False)}
    values = {little: struct.Struct(("<" if little else ">") + "f" * floats) for little in (True, False)}

    def read(data: bytes) -> Range | None:
        if len(data) < 16:
            return None
        little = data[1] & 1 == 1
        sec, nanosec, length = heads[little].unpack_from(data, 4)
        end = 16 + length  # after frame_id
        if end >= len(data):
            return None
        try:
            frame_id = data[16:end - 1].decode("utf-8") if length > 1 else ""
        except UnicodeDecodeError:
            return None
        start = end + 1 + -(end + 1 - 4) % 4  # radiation_type, then aligned to 4
        layout = values[little]
        if start + layout.size > len(data):
            return None
        fov, low, high, range_m = layout.unpack_from(data, start)[:4]
        return Range(Header(Stamp(sec, nanosec), frame_id), data[end], fov, low, high, range_m)
    return read


_PRIMITIVES = frozenset({"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16",
                         "uint16", "int32", "uint32", "int64", "uint64", "string", "wstring"})
# how mcap_ros2 cuts a schema into sections and names them (mcap_ros2._dynamic._for_each_msgdef)
_SEPARATOR_LINE = re.compile(r"^={3,}$", re.MULTILINE)
_MSG_LINE = re.compile(r"^MSG:\s+(\S+)$", re.MULTILINE)


def _short(name: str) -> str:
    """The key mcap_ros2 also files a section under: ``pkg/Type`` of ``pkg/.../Type``."""
    parts = name.split("/")
    return f"{parts[0]}/{parts[-1]}"


def _fields(section: str, package: str) -> tuple[tuple[str, str], ...] | None:
    """(type, name) of each field of a .msg text; constants and comments dropped.

    As ROS 2's msg parser resolves them: a type without a package is ``package``'s.
    None for anything that parser might read otherwise (a type ``pkg/msg/Type``, a
    line that is neither a field nor a constant).
    """
    fields = []
    for line in section.splitlines():
        words = line.split("#", 1)[0].split()
        if not words or "=" in "".join(words[1:]):
            continue
        if len(words) not in (2, 3):  # type, name and an optional default value
            return None
        kind = words[0]
        base = kind.split("[", 1)[0]
        if "/" not in base and base not in _PRIMITIVES:
            kind = f"{package}/{kind}"
        elif base.count("/") > 1:
            return None
        fields.append((kind, words[1]))
    return tuple(fields)


def _matches(schema_name: str, schema_text: str) -> str | None:
    """The layout of the schema (a key of DEFINITIONS, or "range_jazzy"), if it is one of ours.

    The sections are found and named as mcap_ros2 does (empty lines dropped, a line of
    three or more ``=`` between sections, ``MSG: name`` naming one, filed under its name
    and its ``pkg/Type``); a schema where two sections share a key is declined, since
    which of them the general decoder uses then depends on its internals.
    """
    text = "\n".join(line for line in schema_text.splitlines() if line.strip())
    # (without a Time section mcap_ros2 uses a Time of its own, sec unsigned: declined below)
    defs: dict[str, tuple[tuple[str, str], ...] | None] = {}
    name = schema_name
    for section in _SEPARATOR_LINE.split(text):
        section = section.strip()
        found = _MSG_LINE.match(section)
        if found:
            name = found.group(1)
            section = _MSG_LINE.sub("", section)
        keys = {name, _short(name)}
        if keys & defs.keys():
            return None
        fields = _fields(section, name.split("/")[0])
        defs.update(dict.fromkeys(keys, fields))
    main, layout = defs.get(schema_name), _short(schema_name)
    if layout == "sensor_msgs/Range" and main == _RANGE_JAZZY:
        main, layout = DEFINITIONS[layout], "range_jazzy"
    if layout not in _DECODERS or main != DEFINITIONS.get(_short(schema_name)):
        return None
    needed = [kind.split("[", 1)[0] for kind, _ in DEFINITIONS[_short(schema_name)] if "/" in kind]
    for kind in needed:  # everything the type is made of, each exactly as ROS 2 has it
        if defs.get(kind) != DEFINITIONS[kind]:
            return None
        needed.extend(field.split("[", 1)[0] for field, _ in DEFINITIONS[kind] if "/" in field)
    return layout


def _reading(read: Callable[[_Reader], Any]) -> Callable[[bytes], Any]:
    def decode(data: bytes) -> Any:
        try:
            return read(_Reader(data))
        except _Decline:
            return None
    return decode


_DECODERS: dict[str, Callable[[bytes], Any]] = {
    "nav_msgs/Odometry": _reading(_odometry),
    "geometry_msgs/PoseStamped": _reading(_pose_stamped),
    "tf2_msgs/TFMessage": _reading(_tf_message),
    "sensor_msgs/Range": _range(4),
    "range_jazzy": _range(5),
}


def fast_decoder(schema_name: str, schema_text: str) -> Callable[[bytes], Any] | None:
    """A decoder for messages of this schema, or None when it is not exactly one of the four.

    The decoder returns the message (the fields sonarmap reads, by the same names)
    or None when the data are for the general decoder to judge.
    """
    layout = _matches(schema_name, schema_text)
    return None if layout is None else _DECODERS.get(layout)


__all__ = ["DEFINITIONS", "fast_decoder"]

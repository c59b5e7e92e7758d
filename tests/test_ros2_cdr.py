"""The direct CDR decoders read exactly what mcap_ros2's general decoder reads, or decline."""

from __future__ import annotations

import struct
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic
from ros2_recording import RANGE_HUMBLE, SCHEMAS, SEPARATOR, schema_text

from sonarmap.io.ros2_cdr import fast_decoder

OURS = ("range_humble", "range_jazzy", "odometry", "tf", "pose_stamped")

# sensor_msgs/msg/Range.msg as ros2/common_interfaces has it (Jazzy), comments and all, as
# rosbag2 records it
COMMENTED_RANGE = """# Single range reading from an active ranger that emits energy and reports
# one range reading that is valid along an arc at the distance measured.

std_msgs/Header header  # timestamp in the header is the time the ranger
                        # returned the distance reading

# Radiation type enums
# If you want a value added to this list, send an email to the ros-users list
uint8 ULTRASOUND=0
uint8 INFRARED=1

uint8 radiation_type    # the type of radiation used by the sensor
                        # (sound, IR, etc) [enum]

float32 field_of_view   # the size of the arc that the distance reading is
float32 min_range       # minimum range value [m]
float32 max_range       # maximum range value [m]
float32 range           # range data [m]
float32 variance        # variance of the range sensor
"""


def _name(key: str) -> str:
    return SCHEMAS[key][0]


def _general(key: str, text: str | None = None) -> Any:
    return generate_dynamic(_name(key), text or schema_text(key))[_name(key)]


def _fast(key: str, text: str | None = None) -> Any:
    decoder = fast_decoder(_name(key), text or schema_text(key))
    assert decoder is not None
    return decoder


def _encode(key: str, message: dict[str, Any]) -> bytes:
    return bytes(serialize_dynamic(_name(key), schema_text(key))[_name(key)](message))


def _header(m: Any) -> tuple[Any, ...]:
    return m.stamp.sec, m.stamp.nanosec, m.frame_id


def _pose(position: Any, orientation: Any) -> tuple[float, ...]:
    return (position.x, position.y, position.z, orientation.x, orientation.y, orientation.z,
            orientation.w)


def _posed(m: Any) -> tuple[float, ...]:
    return _pose(m.position, m.orientation)


def _read(key: str, m: Any) -> tuple[Any, ...]:
    """What sonarmap reads of a message of ``key``."""
    if key.startswith("range"):
        return (*_header(m.header), m.radiation_type, m.field_of_view, m.min_range, m.max_range,
                m.range)
    if key == "odometry":
        return (*_header(m.header), m.child_frame_id, *_posed(m.pose.pose))
    if key == "pose_stamped":
        return (*_header(m.header), *_posed(m.pose))
    return tuple((*_header(t.header), t.child_frame_id, *_pose(t.transform.translation, t.transform.rotation))
                 for t in m.transforms)


@pytest.mark.parametrize("key", OURS)
def test_the_types_sonarmap_reads_are_recognised(key: str) -> None:
    assert fast_decoder(_name(key), schema_text(key)) is not None
    assert fast_decoder(_name(key).replace("/msg/", "/"), schema_text(key)) is not None


def test_the_commented_text_rosbag2_records_is_recognised() -> None:
    text = schema_text("range_jazzy")
    assert fast_decoder(_name("range_jazzy"), text.replace(text.split(SEPARATOR)[0],
                                                           COMMENTED_RANGE)) is not None


def test_other_types_are_left_to_the_general_decoder() -> None:
    assert fast_decoder(_name("string"), schema_text("string")) is None


@pytest.mark.parametrize(("key", "change"), [
    ("range_humble", ("float32 range", "float64 range")),                    # another type
    ("range_humble", ("float32 min_range\nfloat32 max_range",
                      "float32 max_range\nfloat32 min_range")),              # another order
    ("range_humble", ("uint8 radiation_type\n", "")),                        # a field missing
    ("range_humble", ("float32 range\n", "float32 range\nfloat32[] extra\n")),  # a field more
    ("range_humble", ("string frame_id", "string frame")),                   # in a dependency
    ("range_humble", ("uint32 nanosec", "int32 nanosec")),                   # deeper
    ("odometry", ("float64[36] covariance", "float64[9] covariance")),
    ("tf", ("geometry_msgs/TransformStamped[] transforms",
            "geometry_msgs/TransformStamped[2] transforms")),
    ("pose_stamped", ("float64 w 1", "float32 w 1")),
])
def test_any_other_layout_is_left_to_the_general_decoder(key: str, change: tuple[str, str]) -> None:
    text = schema_text(key)
    assert change[0] in text
    assert fast_decoder(_name(key), text.replace(*change, 1)) is None


def _appended(key: str, name: str, body: str) -> str:
    return f"{schema_text(key)}{SEPARATOR}\nMSG: {name}\n{body}"


@pytest.mark.parametrize(("name", "text"), [
    # mcap_ros2 resolves an unqualified Header in the message's own package (sensor_msgs/Header)
    (_name("range_humble"), schema_text("range_humble").replace("std_msgs/Header header",
                                                                "Header header", 1)),
    # a second section filed under the main type's key: the general decoder reads that one
    (_name("range_humble"), _appended("range_humble", "sensor_msgs/Range",
                                      RANGE_HUMBLE.replace("float32 range", "float64 range"))),
    # std_msgs/x/Header is filed under std_msgs/Header too, over the real one
    (_name("range_humble"), _appended("range_humble", "std_msgs/x/Header",
                                      "builtin_interfaces/Time stamp\nstring frame_id\nuint32 pad\n")),
    # the schema named short, a longer-named section filed under the same key
    ("sensor_msgs/Range", _appended("range_humble", "sensor_msgs/v2/Range",
                                    RANGE_HUMBLE.replace("float32 range", "float64 range"))),
    # without a Time section mcap_ros2 reads sec unsigned
    (_name("range_humble"),
     schema_text("range_humble").split(f"{SEPARATOR}\nMSG: builtin_interfaces/Time")[0]),
])
def test_schemas_the_general_decoder_reads_otherwise_are_declined(name: str, text: str) -> None:
    assert fast_decoder(name, text) is None


def test_sections_are_found_as_mcap_ros2_finds_them() -> None:
    # three '=' make a separator, and empty lines go, for mcap_ros2 as for the fast path
    text = schema_text("range_humble").replace(SEPARATOR, "===").replace("\n", "\n\n")
    data = _encode("range_humble", {"header": {"stamp": {"sec": -5, "nanosec": 7}, "frame_id": "s"},
                                    "radiation_type": 0, "field_of_view": 0.5, "min_range": 0.2,
                                    "max_range": 7.0, "range": 3.0})
    assert _read("range_humble", _fast("range_humble", text)(data)) == _read(
        "range_humble", _general("range_humble", text)(data))


def test_dependencies_must_be_given() -> None:
    assert fast_decoder(_name("range_humble"), schema_text("range_humble").split(SEPARATOR)[0]) is None


int32s, uint32s = st.integers(-2**31, 2**31 - 1), st.integers(0, 2**32 - 1)
frames = st.text(max_size=10)
doubles = st.floats(allow_nan=False)
headers = st.fixed_dictionaries({"stamp": st.fixed_dictionaries({"sec": int32s, "nanosec": uint32s}),
                                 "frame_id": frames})
vectors = st.fixed_dictionaries({"x": doubles, "y": doubles, "z": doubles})
quaternions = st.fixed_dictionaries({"x": doubles, "y": doubles, "z": doubles, "w": doubles})
poses = st.fixed_dictionaries({"position": vectors, "orientation": quaternions})
covariances = st.lists(doubles, min_size=36, max_size=36)
MESSAGES = {
    "range_humble": st.fixed_dictionaries({
        "header": headers, "radiation_type": st.integers(0, 255),
        **{name: st.floats(width=32, allow_nan=False)
           for name in ("field_of_view", "min_range", "max_range", "range", "variance")}}),
    "odometry": st.fixed_dictionaries({
        "header": headers, "child_frame_id": frames,
        "pose": st.fixed_dictionaries({"pose": poses, "covariance": covariances}),
        "twist": st.fixed_dictionaries({
            "twist": st.fixed_dictionaries({"linear": vectors, "angular": vectors}),
            "covariance": covariances})}),
    "pose_stamped": st.fixed_dictionaries({"header": headers, "pose": poses}),
    "tf": st.fixed_dictionaries({"transforms": st.lists(st.fixed_dictionaries({
        "header": headers, "child_frame_id": frames,
        "transform": st.fixed_dictionaries({"translation": vectors, "rotation": quaternions})}),
        max_size=3)}),
}
MESSAGES["range_jazzy"] = MESSAGES["range_humble"]


@settings(max_examples=300, deadline=None)
@given(data=st.data(), key=st.sampled_from(OURS))
def test_equal_to_the_general_decoder(data: st.DataObject, key: str) -> None:
    encoded = _encode(key, data.draw(MESSAGES[key]))
    fast = _fast(key)(encoded)
    assert fast is not None
    assert _read(key, fast) == _read(key, _general(key)(encoded))


@settings(max_examples=400, deadline=None)
@given(data=st.data(), key=st.sampled_from(OURS), cut=st.integers(0, 80),
       flips=st.lists(st.tuples(st.integers(0, 120), st.integers(0, 255)), max_size=4))
def test_damaged_data_decode_as_the_general_decoder_reads_them_or_not_at_all(
        data: st.DataObject, key: str, cut: int, flips: list[tuple[int, int]]) -> None:
    encoded = bytearray(_encode(key, data.draw(MESSAGES[key])))
    for at, value in flips:
        if at < len(encoded):
            encoded[at] = value
    damaged = bytes(encoded[:max(0, len(encoded) - cut)])
    fast = _fast(key)(damaged)
    if fast is not None:  # then the general decoder reads it too, the same (NaN included)
        assert repr(_read(key, fast)) == repr(_read(key, _general(key)(damaged)))


def test_big_endian_data() -> None:
    frame = b"sonar_3\x00"
    data = (b"\x00\x00\x00\x00" + struct.pack(">iII", 7, 9, len(frame)) + frame + b"\x00"
            + b"\x00" * 3 + struct.pack(">4f", 0.5, 0.25, 7.0, 2.5))
    fast = _fast("range_humble")(data)
    assert fast is not None
    assert _read("range_humble", fast) == _read("range_humble", _general("range_humble")(data)) == (
        7, 9, "sonar_3", 0, 0.5, 0.25, 7.0, 2.5)

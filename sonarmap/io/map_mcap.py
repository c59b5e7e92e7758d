"""map.mcap: the fused map, the robot's path, every reading's beam and the doorways, for Foxglove.

One MCAP file (ZSTD chunks) that opens in Foxglove with everything in frame ``map``:

============  ==============================  ==========================================
topic         schema (encoding)               what
============  ==============================  ==========================================
``/map``      nav_msgs/msg/OccupancyGrid      the labels, -1 / 0 / 100, as grid.npz's
              (ros2msg, cdr)                  ``labels``; latched (transient-local QoS)
``/map_grid`` foxglove.Grid (jsonschema,      the same map: ``occupancy`` float32 and
              json)                           ``label`` int8 per cell
``/path``     foxglove.SceneUpdate (json)     the robot's path, one line strip per log
``/beams``    foxglove.SceneUpdate (json)     each reading's sector, ω wide, R long, at
                                              its own time, one entity per transducer
``/doorways`` foxglove.SceneUpdate (json)     a "D" at each doorway reading's point B (§5)
============  ==============================  ==========================================

The SceneUpdate messages (path, beams, doorways) are built in :mod:`sonarmap.io.scene_update`.

Times: a message's log time is its reading's log time in integer nanoseconds (logs are shifted
forward as a whole if any time is negative, since MCAP times are unsigned).  The map and the path
are what the whole run produced; ROS publishes such a map latched, so a late subscriber still gets
it.  A bag has no "late subscriber", so they are logged twice, at the first and at the last
reading's time: Foxglove shows the latest message at or before the playhead, and the copy at the
start makes the map visible as soon as the file opens.  Scrubbing the timeline then moves the
beams and adds the doorways over the final map.  Every beam entity has the id of its transducer,
so the newest beam of each transducer stays drawn until that transducer fires again (a ring
shows as a ring).

Order in the file: :class:`MapMcapWriter` writes each chunk's beams as soon as it is fused (in
time order within the chunk), so that memory does not grow with the number of readings, and the
map, the path and the doorways once the run is complete, after them.  The file is therefore not
in log-time order (and logs that overlap in time interleave their beams' times); MCAP readers
order messages by log time through the chunk index, as Foxglove does and as
``mcap.reader.make_reader(stream).iter_messages(log_time_order=True)`` (the default) does, which
breaks ties by position in the file.

There is no ``foxglove.FrameTransform``: every message is in the one frame ``map`` (Foxglove's
3D panel displays it without a transform), and a ``base_link`` transform would need the robot's
heading, which the fused beams do not keep.

References used (read, not copied, except the schemas, which are data):

- MCAP ROS 2 profile, foxglove/mcap ``docs/specification/profiles/ros2.md``: schema encoding
  ``ros2msg``, message encoding ``cdr``, the channel's ``offered_qos_profiles`` metadata
  (required); ``mcap_ros2.writer.Writer`` omits it, so channels are registered here with
  ``mcap.writer.Writer``.  The QoS YAML is rosbag2's (``rosbag2_transport/qos.cpp``, integer
  rmw enums as Humble writes them and later releases still read).
- ROS 2 message definitions, ros2/common_interfaces (``nav_msgs/msg/OccupancyGrid.msg``,
  ``MapMetaData.msg``, ``std_msgs/msg/Header.msg``, ``geometry_msgs/msg/Pose.msg``, ``Point.msg``,
  ``Quaternion.msg``) and ros2/rcl_interfaces ``builtin_interfaces/msg/Time.msg``; their fields
  (comments left out) concatenated with 80 ``=`` and ``MSG: pkg/Type`` as rosbag2 does.
- Foxglove schemas, foxglove/foxglove-sdk ``schemas/jsonschema/Grid.json`` and
  ``SceneUpdate.json`` (MIT licence), shipped unchanged in ``foxglove_schemas/``.
- map_server's latched map: nav2 ``map_server`` publishes ``/map`` with
  ``rclcpp::QoS(1).transient_local().reliable()``.
"""

from __future__ import annotations

import base64
from importlib import resources
from pathlib import Path
from types import TracebackType
from typing import IO, TYPE_CHECKING, Any

import numpy as np
from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer
from mcap_ros2._dynamic import serialize_dynamic

from sonarmap import __version__
from sonarmap.decision import label_cells
from sonarmap.errors import OutputError
from sonarmap.io.scene_update import (
    FRAME_ID,
    IDENTITY_POSE,
    McapTimes,
    beam_updates_json,
    doorway_updates,
    encode_json,
    foxglove_time,
    path_update_json,
)

if TYPE_CHECKING:
    from sonarmap.batch import BeamChunk
    from sonarmap.fuse import FuseResult

TOPIC_MAP = "/map"
TOPIC_GRID = "/map_grid"
TOPIC_PATH = "/path"
TOPIC_BEAMS = "/beams"
TOPIC_DOORWAYS = "/doorways"

_RULE = "=" * 80
OCCUPANCY_GRID_TYPE = "nav_msgs/msg/OccupancyGrid"
OCCUPANCY_GRID_MSG = "\n".join([
    "std_msgs/Header header",
    "MapMetaData info",
    "int8[] data",
    _RULE, "MSG: std_msgs/Header",
    "builtin_interfaces/Time stamp",
    "string frame_id",
    _RULE, "MSG: builtin_interfaces/Time",
    "int32 sec",
    "uint32 nanosec",
    _RULE, "MSG: nav_msgs/MapMetaData",
    "builtin_interfaces/Time map_load_time",
    "float32 resolution",
    "uint32 width",
    "uint32 height",
    "geometry_msgs/Pose origin",
    _RULE, "MSG: geometry_msgs/Pose",
    "Point position",
    "Quaternion orientation",
    _RULE, "MSG: geometry_msgs/Point",
    "float64 x",
    "float64 y",
    "float64 z",
    _RULE, "MSG: geometry_msgs/Quaternion",
    "float64 x 0",
    "float64 y 0",
    "float64 z 0",
    "float64 w 1",
]) + "\n"

# nav2 map_server's /map publisher: QoS(1).transient_local().reliable(), i.e. history
# KEEP_LAST (1) depth 1, reliability RELIABLE (1), durability TRANSIENT_LOCAL (1), liveliness
# AUTOMATIC (1); zero durations are the rmw defaults ("unspecified").
LATCHED_QOS_YAML = """\
- history: 1
  depth: 1
  reliability: 1
  durability: 1
  deadline:
    sec: 0
    nsec: 0
  lifespan:
    sec: 0
    nsec: 0
  liveliness: 1
  liveliness_lease_duration:
    sec: 0
    nsec: 0
  avoid_ros_namespace_conventions: false
"""

# foxglove.NumericType
_FLOAT32, _INT8 = 7, 2
GRID_CELL = np.dtype({"names": ["occupancy", "label"], "formats": ["<f4", "i1"],
                      "offsets": [0, 4], "itemsize": 5})  # packed: foxglove reads unaligned


class MapMcapWriter:
    """Context manager writing map.mcap as fusion goes; a :class:`sonarmap.fuse.BeamSink`.

    >>> with MapMcapWriter(path) as writer:                       # doctest: +SKIP
    ...     result = fuse(logs, config, beam_sink=writer)
    ...     writer.finish(result)

    :meth:`add` writes a chunk's beams at once, so that no more than a chunk's are
    held; :meth:`finish` writes the map, the path and the doorways and closes the
    file.  Leaving the context without :meth:`finish` (a failed run) closes the
    file and removes it.

    Raises
    ------
    OutputError
        The file cannot be created or written.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._handle: IO[bytes] | None = None
        self._writer: Writer | None = None
        self._channels: dict[str, int] = {}
        self._times: McapTimes | None = None
        self._finished = False

    def __enter__(self) -> MapMcapWriter:
        try:
            self._handle = open(self.path, "wb")
            writer = Writer(self._handle, compression=CompressionType.ZSTD)
            # No profile: the file mixes ROS 2 (cdr) and Foxglove (json) channels; the ros2
            # channel still carries what the ros2 profile asks of it.
            writer.start(profile="", library=f"sonarmap {__version__}")
            self._channels = _register_channels(writer)
        except OSError as err:
            self._close()
            raise OutputError(f"{self.path}: cannot write there: {err}") from err
        self._writer = writer
        return self

    def begin(self, time_span_s: tuple[float, float]) -> None:
        """Take the earliest and latest reading time, s, before any :meth:`add`."""
        assert self._times is None, "begin is called once, before the first add"
        self._times = McapTimes.of(time_span_s)

    def add(self, chunk: BeamChunk) -> None:
        """Write the beams of ``chunk`` (see :func:`beam_updates_json`)."""
        assert self._writer is not None, "use MapMcapWriter as a context manager"
        assert self._times is not None, "begin comes before add"
        beams = self._channels["beams"]
        try:
            for stamp_ns, data in beam_updates_json(chunk, self._times):
                # a view of the text, which the writer copies into its chunk (any buffer will do)
                self._writer.add_message(beams, stamp_ns, data, stamp_ns)  # type: ignore[arg-type]
        except OSError as err:
            raise OutputError(f"{self.path}: writing failed: {err}") from err

    def finish(self, result: FuseResult) -> None:
        """Write the map and the path at the first and last reading's time and the doorways;
        close the file.  Without :meth:`begin`, the times are ``result.time_span_s``."""
        writer, channels = self._writer, self._channels
        assert writer is not None and self._handle is not None, "use MapMcapWriter as a context manager"
        if self._times is None:
            self.begin(result.time_span_s)
        assert self._times is not None
        times = self._times
        encode_grid = serialize_dynamic(OCCUPANCY_GRID_TYPE, OCCUPANCY_GRID_MSG)[OCCUPANCY_GRID_TYPE]
        cells = base64.b64encode(grid_cells(result))

        def latched(stamp_ns: int) -> None:
            writer.add_message(channels["map"], stamp_ns,
                               occupancy_grid_cdr(encode_grid, result, stamp_ns, times.end_ns),
                               stamp_ns)
            writer.add_message(channels["grid"], stamp_ns, foxglove_grid_json(result, stamp_ns, cells),
                               stamp_ns)
            writer.add_message(channels["path"], stamp_ns, path_update_json(result, stamp_ns), stamp_ns)

        try:
            latched(times.start_ns)
            for stamp_ns, update in doorway_updates(result, times):
                _add_json(writer, channels["doorways"], stamp_ns, update)
            if times.end_ns != times.start_ns:
                latched(times.end_ns)
            writer.finish()  # type: ignore[no-untyped-call]
            self._handle.close()
        except OSError as err:
            raise OutputError(f"{self.path}: writing failed: {err}") from err
        self._finished = True

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 trace: TracebackType | None) -> None:
        self._close()
        if not self._finished:
            self.path.unlink(missing_ok=True)

    def _close(self) -> None:
        if self._handle is not None and not self._handle.closed:
            self._handle.close()


def write_map_mcap(path: str | Path, result: FuseResult, beams: BeamChunk | None = None) -> None:
    """Write map.mcap for ``result`` and all its ``beams`` at once (see :class:`MapMcapWriter`).

    ``beams`` are the fused beams of every log, e.g. those :func:`sonarmap.batch.beams_from_logs`
    gives; without them the file has no ``/beams`` messages.
    """
    with MapMcapWriter(path) as writer:
        writer.begin(result.time_span_s)
        if beams is not None:
            writer.add(beams)
        writer.finish(result)


def _register_channels(writer: Writer) -> dict[str, int]:
    ros2 = writer.register_schema(OCCUPANCY_GRID_TYPE, SchemaEncoding.ROS2,
                                  OCCUPANCY_GRID_MSG.encode())
    grid = writer.register_schema("foxglove.Grid", SchemaEncoding.JSONSchema, _schema("Grid"))
    scene = writer.register_schema("foxglove.SceneUpdate", SchemaEncoding.JSONSchema,
                                   _schema("SceneUpdate"))
    channels = {"map": writer.register_channel(TOPIC_MAP, MessageEncoding.CDR, ros2,
                                               {"offered_qos_profiles": LATCHED_QOS_YAML})}
    for name, topic, schema in (("grid", TOPIC_GRID, grid), ("path", TOPIC_PATH, scene),
                                ("beams", TOPIC_BEAMS, scene), ("doorways", TOPIC_DOORWAYS, scene)):
        channels[name] = writer.register_channel(topic, MessageEncoding.JSON, schema)
    return channels


def _schema(name: str) -> bytes:
    return (resources.files("sonarmap.io") / "foxglove_schemas" / f"{name}.json").read_bytes()


def _add_json(writer: Writer, channel: int, stamp_ns: int, message: dict[str, Any]) -> None:
    writer.add_message(channel, stamp_ns, encode_json(message), stamp_ns)


def occupancy_grid_cdr(encode: Any, result: FuseResult, stamp_ns: int, made_ns: int) -> bytes:
    """``nav_msgs/msg/OccupancyGrid`` of ``result.labels()`` in CDR, stamped ``stamp_ns``.

    ``info.map_load_time`` is ``made_ns``, when the map was complete.  mcap_ros2 encodes
    ``int8[]`` one Python int at a time (seconds for a large grid); ``data`` is the message's
    last field and CDR puts nothing after a sequence's bytes, so the message is encoded with
    an empty ``data`` and the labels' bytes are spliced in place of its zero length.
    """
    grid = result.grid
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    made_sec, made_nanosec = divmod(made_ns, 1_000_000_000)
    message = {
        "header": {"stamp": {"sec": sec, "nanosec": nanosec}, "frame_id": FRAME_ID},
        "info": {
            "map_load_time": {"sec": made_sec, "nanosec": made_nanosec},
            "resolution": grid.resolution_m,
            "width": grid.width,
            "height": grid.height,
            "origin": {"position": {"x": grid.origin_x_m, "y": grid.origin_y_m, "z": 0.0},
                       "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}},
        },
        "data": [],
    }
    head: bytes = encode(message)
    assert head[-4:] == b"\0\0\0\0", "an empty int8[] ends the encoded message"
    # row 0 = lowest y, as ROS; built strip by strip, so that no float64 copy of the grid is made
    labels = b"".join(result.labels(lo, hi).tobytes() for lo, hi in reversed(list(result.strips())))
    little = head[1] == 1  # CDR encapsulation: 0x0001 little-endian, 0x0000 big-endian
    size = len(labels).to_bytes(4, "little" if little else "big")
    return head[:-4] + size + labels


def foxglove_grid(result: FuseResult, stamp_ns: int) -> dict[str, Any]:
    """``foxglove.Grid`` of the occupancy (float32) and the labels (int8), cell (0, 0) at the corner:
    the plain form of :func:`foxglove_grid_json`, which the tests check it against."""
    return {**_grid_fields(result, stamp_ns), "data": base64.b64encode(grid_cells(result)).decode("ascii")}


def foxglove_grid_json(result: FuseResult, stamp_ns: int, data: bytes) -> bytes:
    """:func:`foxglove_grid` as JSON (:func:`encode_json`'s bytes), ``data`` the cells in base64
    (computed once for both copies of the map).  Base64 has nothing JSON escapes, so it goes
    in as it is, not through a str (tens of MB for a large grid)."""
    head = encode_json({**_grid_fields(result, stamp_ns), "data": ""})
    assert head.endswith(b'"data":""}'), "data is the message's last field"
    return head[:-3] + b'"' + data + b'"}'


def grid_cells(result: FuseResult) -> bytes:
    """The grid's cells as :data:`GRID_CELL` records, row 0 the lowest y."""
    grid = result.grid
    cells = np.empty(grid.shape, dtype=GRID_CELL)
    for lo, hi in result.strips():
        occupancy = result.occupancy(lo, hi)
        cells["occupancy"][lo:hi] = occupancy
        cells["label"][lo:hi] = label_cells(occupancy, result.config.decision)
    return cells.tobytes()


def _grid_fields(result: FuseResult, stamp_ns: int) -> dict[str, Any]:
    grid = result.grid
    return {
        "timestamp": foxglove_time(stamp_ns),
        "frame_id": FRAME_ID,
        "pose": {"position": {"x": grid.origin_x_m, "y": grid.origin_y_m, "z": 0.0},
                 "orientation": IDENTITY_POSE["orientation"]},
        "column_count": grid.width,
        "cell_size": {"x": grid.resolution_m, "y": grid.resolution_m},
        "row_stride": GRID_CELL.itemsize * grid.width,
        "cell_stride": GRID_CELL.itemsize,
        "fields": [
            {"name": "occupancy", "offset": 0, "type": _FLOAT32},
            {"name": "label", "offset": 4, "type": _INT8},
        ],
    }

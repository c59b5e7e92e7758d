"""The ``foxglove.SceneUpdate`` messages of map.mcap: the robot's path, every reading's beam and
the doorways, as the JSON :mod:`sonarmap.io.map_mcap` writes (see its docstring for the topics,
the times and the references used).

A beam's JSON is built from a template in one compiled loop (:func:`beam_updates_json`), byte for byte the
``json`` encoding of the dicts :func:`beam_updates` makes, which stays as its readable reference.
"""

from __future__ import annotations

import functools
import json
import math
import re
from collections.abc import Iterator
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from sonarmap.io import json_text

if TYPE_CHECKING:
    from sonarmap.batch import BeamChunk
    from sonarmap.fuse import FuseResult

FRAME_ID = "map"

# foxglove.LineType
_LINE_STRIP, _LINE_LOOP = 0, 1

ARC_POINTS = 5
"""Points on a beam's arc; with the transducer, a closed outline of 6 points per reading."""
COORD_DECIMALS = 3  # millimetres: far below any grid's resolution, and it keeps the JSON short
PATH_RGBA = (214 / 255, 39 / 255, 40 / 255, 1.0)  # map.png's path colour
ECHO_RGBA = (0.12, 0.47, 0.71, 0.9)
NO_ECHO_RGBA = (0.5, 0.5, 0.5, 0.6)  # a no-echo reading that clears its beam (sensors.no_echo)
DOORWAY_RGBA = (0.0, 0.6, 0.0, 1.0)
IDENTITY_POSE = {"position": {"x": 0.0, "y": 0.0, "z": 0.0},
                 "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}


@dataclass(frozen=True)
class McapTimes:
    """Log time (s) -> MCAP time (ns): shifted so that no time is negative."""

    offset_s: float
    start_ns: int
    end_ns: int

    @classmethod
    def of(cls, time_span_s: tuple[float, float]) -> McapTimes:
        first, last = time_span_s
        offset_s = max(0.0, -first)
        return cls(offset_s, mcap_ns(first + offset_s), mcap_ns(last + offset_s))

    def ns(self, time_s: float) -> int:
        return mcap_ns(time_s + self.offset_s)


def mcap_ns(time_s: float) -> int:
    """A time in s as MCAP's integer nanoseconds."""
    return round(time_s * 1e9)


def encode_json(message: dict[str, Any]) -> bytes:
    """``message`` as compact JSON (no NaN or infinity), the encoding of the json channels."""
    return _JSON_ENCODER.encode(message).encode()


# json.dumps(message, separators=(",", ":"), allow_nan=False), without a new encoder per call
_JSON_ENCODER = json.JSONEncoder(separators=(",", ":"), allow_nan=False)


def foxglove_time(stamp_ns: int) -> dict[str, int]:
    """A foxglove ``Time`` of integer nanoseconds."""
    sec, nsec = divmod(stamp_ns, 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def _color(rgba: tuple[float, float, float, float]) -> dict[str, float]:
    return dict(zip("rgba", rgba, strict=True))


def _points(x_m: npt.NDArray[np.float64], y_m: npt.NDArray[np.float64]) -> list[dict[str, float]]:
    xs = np.round(x_m, COORD_DECIMALS).tolist()
    ys = np.round(y_m, COORD_DECIMALS).tolist()
    return [{"x": x, "y": y, "z": 0.0} for x, y in zip(xs, ys, strict=True)]


def _line(kind: int, points: list[Any], rgba: tuple[float, float, float, float],
          thickness_px: float) -> dict[str, Any]:
    return {"type": kind, "pose": IDENTITY_POSE, "thickness": thickness_px,
            "scale_invariant": True, "points": points, "color": _color(rgba), "colors": [],
            "indices": []}


def _entity(entity_id: str, stamp_ns: int, *, lines: list[dict[str, Any]] | None = None,
            texts: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    """A ``foxglove.SceneEntity`` in frame ``map`` that stays until replaced (zero lifetime)."""
    return {"timestamp": foxglove_time(stamp_ns), "frame_id": FRAME_ID, "id": entity_id,
            "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": False, "metadata": [],
            "arrows": [], "cubes": [], "spheres": [], "cylinders": [], "lines": lines or [],
            "triangles": [], "texts": texts or [], "models": []}


def path_update(result: FuseResult, stamp_ns: int) -> dict[str, Any]:
    """The robot's path of each log as a line strip, entity ``path/<log index>``."""
    entities = [_entity(f"path/{k}", stamp_ns,
                        lines=[_line(_LINE_STRIP, _points(xy[:, 0], xy[:, 1]), PATH_RGBA, 3.0)])
                for k, xy in enumerate(result.path_m)]
    return {"deletions": [], "entities": entities}


def path_update_json(result: FuseResult, stamp_ns: int) -> bytes:
    """:func:`path_update` as the JSON map.mcap holds, byte for byte: each path's points written
    by :func:`sonarmap.io.json_text.records` (``json`` costs ~2 µs a point), spliced into the
    rest.  Points the records cannot hold (see :func:`beam_updates_json`) take the dicts."""
    texts = []
    for xy in result.path_m:
        x, y = np.round(xy[:, 0], COORD_DECIMALS), np.round(xy[:, 1], COORD_DECIMALS)
        if not (json_text.fits(x, json_text.MAX_DECIMAL) and json_text.fits(y, json_text.MAX_DECIMAL)):
            return encode_json(path_update(result, stamp_ns))
        text, _ = json_text.records(_POINT_JSON, ("x", "y"), integers={}, decimals={"x": x, "y": y},
                                    choices={}, places=COORD_DECIMALS, groups=np.array([x.size]),
                                    separator=",")
        texts.append(bytes(text))  # an empty path: no text (its group is its empty head and tail)
    entities = [_entity(f"path/{k}", stamp_ns, lines=[_line(_LINE_STRIP, [_POINTS_MARK], PATH_RGBA, 3.0)])
                for k in range(len(texts))]
    parts = encode_json({"deletions": [], "entities": entities}).split(f'"{_POINTS_MARK}"'.encode())
    return parts[0] + b"".join(text + part for text, part in zip(texts, parts[1:], strict=True))


_POINT_JSON = ('{"x":', ',"y":', ',"z":0.0}')
_POINTS_MARK = "@points@"  # a path's points in the update's JSON, before they are spliced in


def beam_outlines(chunk: BeamChunk) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """Each reading's sector ω wide and R long as (n, 1 + ARC_POINTS) x and y, world frame, m.

    Column 0 is the transducer; the others run along the arc at R from yaw - ω/2 to yaw + ω/2.
    """
    beams = chunk.batch
    half_rad = chunk.beam_width_rad[:, None] / 2.0
    bearing = beams.sensor_yaw_rad[:, None] + np.linspace(-1.0, 1.0, ARC_POINTS)[None, :] * half_rad
    x = beams.sensor_x_m[:, None] + beams.range_m[:, None] * np.cos(bearing)
    y = beams.sensor_y_m[:, None] + beams.range_m[:, None] * np.sin(bearing)
    return (np.concatenate([beams.sensor_x_m[:, None], x], axis=1),
            np.concatenate([beams.sensor_y_m[:, None], y], axis=1))


def beam_updates(chunk: BeamChunk, times: McapTimes) -> Iterator[tuple[int, dict[str, Any]]]:
    """One SceneUpdate per distinct reading time of ``chunk``, in time order: its readings' beams.

    Each beam is entity ``beam/<transducer>``, so it replaces that transducer's previous beam.
    Readings of one time in two chunks (a log cut there, or logs overlapping in time) make
    two updates of that time; a player applies both.
    """
    if len(chunk.batch) == 0:
        return
    order = np.argsort(chunk.time_s, kind="stable")  # fuse_logs' chunk may hold several logs
    x, y = beam_outlines(chunk)
    echo = chunk.batch.occ_weight > 0
    time_s = chunk.time_s[order]
    starts = np.flatnonzero(np.r_[True, time_s[1:] != time_s[:-1]])
    ends = np.r_[starts[1:], time_s.size]
    for start, end in zip(starts.tolist(), ends.tolist(), strict=True):
        stamp_ns = times.ns(float(time_s[start]))
        entities = [_beam_entity(int(chunk.sensor[k]), stamp_ns, _points(x[k], y[k]), bool(echo[k]))
                    for k in order[start:end].tolist()]
        yield stamp_ns, {"deletions": [], "entities": entities}


def _beam_entity(sensor: int, stamp_ns: int, points: list[dict[str, Any]],
                 echo: bool) -> dict[str, Any]:
    return _entity(f"beam/{sensor}", stamp_ns,
                   lines=[_line(_LINE_LOOP, points, ECHO_RGBA if echo else NO_ECHO_RGBA, 1.5)])


def beam_updates_json(chunk: BeamChunk, times: McapTimes) -> Iterator[tuple[int, bytes | memoryview]]:
    """:func:`beam_updates` as the JSON map.mcap holds, byte for byte, compiled (views of a block's text).

    ``json.dumps`` of the nested dicts costs ~165 µs an update of ten beams; here
    every beam of a block fills the template of its entity's JSON
    (:func:`_beam_template`) in one compiled loop (:mod:`sonarmap.io.json_text`),
    which also writes each update's text around its beams'.
    Values that template cannot hold (non-finite or huge coordinates, which the
    dicts turn into ``json``'s ``ValueError`` or an exponent) take the dicts.
    """
    if len(chunk.batch) == 0:
        return
    x, y = beam_outlines(chunk)
    x, y = np.round(x, COORD_DECIMALS), np.round(y, COORD_DECIMALS)
    order = np.argsort(chunk.time_s, kind="stable")
    time_s = chunk.time_s[order]
    starts = np.flatnonzero(np.r_[True, time_s[1:] != time_s[:-1]])
    stamps_ns = [times.ns(t) for t in time_s[starts].tolist()]
    sensor = chunk.sensor[order]
    if not (json_text.fits(x, json_text.MAX_DECIMAL) and json_text.fits(y, json_text.MAX_DECIMAL)
            and max(stamps_ns) // 1_000_000_000 < json_text.MAX_INTEGER
            and sensor.min() >= 0 and sensor.max() < json_text.MAX_INTEGER):
        yield from ((stamp_ns, encode_json(update)) for stamp_ns, update in beam_updates(chunk, times))
        return
    stamp_of_beam = np.repeat(np.array(stamps_ns, dtype=np.int64), np.diff(np.r_[starts, order.size]))
    columns = {"sec": stamp_of_beam // 1_000_000_000, "nsec": stamp_of_beam % 1_000_000_000,
               "sensor": sensor, "echo": (chunk.batch.occ_weight[order] > 0).astype(np.intp)}
    for i in range(1 + ARC_POINTS):
        columns[f"x{i}"], columns[f"y{i}"] = x[order, i], y[order, i]
    bounds = np.r_[starts, order.size]
    for first in range(0, len(starts), _UPDATES_A_BLOCK):
        block = bounds[first:first + _UPDATES_A_BLOCK + 1]
        text, ends = _beam_updates({name: column[block[0]:block[-1]] for name, column in columns.items()},
                                   block[1:] - block[0])
        for stamp_ns, begin, end in zip(stamps_ns[first:first + len(block) - 1], [0, *ends[:-1].tolist()],
                                        ends.tolist(), strict=True):
            yield stamp_ns, text[begin:end]


_UPDATES_A_BLOCK = 256  # ~2,500 beams: ~2 MB of text at a time


def _beam_updates(columns: dict[str, npt.NDArray[Any]], groups: npt.NDArray[np.int64]
                  ) -> tuple[memoryview, npt.NDArray[np.int64]]:
    """The updates' JSON, one after another, each of the beams up to its end in ``groups``, and
    where each ends."""
    constants, holes = _beam_template()
    integers = {name: columns[name] for name in ("sec", "nsec", "sensor")}
    head, tail = _UPDATE_JSON
    return json_text.records(constants, holes, integers=integers,
                             decimals={hole: columns[hole] for hole in holes
                                       if hole not in integers and hole != "color"},
                             choices={"color": (_BEAM_COLORS, columns["echo"])},
                             places=COORD_DECIMALS, groups=groups, head=head, separator=",", tail=tail)


@functools.cache
def _beam_template() -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The JSON of :func:`_beam_entity`, split around its variable parts.

    Returns the constant texts and, between each two, the name of what goes there:
    ``sec``, ``nsec``, ``sensor``, ``x<i>``, ``y<i>`` (outline point i) or ``color``.
    """
    points = [{"x": f"@x{i}@", "y": f"@y{i}@", "z": 0.0} for i in range(1 + ARC_POINTS)]
    entity = _beam_entity(0, 0, points, True)
    entity["id"] = "beam/@sensor@"
    entity["timestamp"] = {"sec": "@sec@", "nsec": "@nsec@"}
    entity["lines"][0]["color"] = "@color@"
    parts = re.split(r'"@(\w+)@"|@(\w+)@', _JSON_ENCODER.encode(entity))
    constants = tuple(parts[0::3])
    holes = tuple(quoted or bare for quoted, bare in zip(parts[1::3], parts[2::3], strict=True))
    return constants, holes


_BEAM_COLORS = (_JSON_ENCODER.encode(_color(NO_ECHO_RGBA)), _JSON_ENCODER.encode(_color(ECHO_RGBA)))
_UPDATE_JSON = tuple(_JSON_ENCODER.encode({"deletions": [], "entities": ["@@"]}).split('"@@"'))


def doorway_updates(result: FuseResult, times: McapTimes) -> Iterator[tuple[int, dict[str, Any]]]:
    """Each doorway reading (§5) as a text "D" at its point B, entity ``doorway/<index>``, at its time."""
    doors = result.doorways
    for k in np.argsort(doors.time_s, kind="stable").tolist():
        x, y = float(doors.point_x_m[k]), float(doors.point_y_m[k])
        if not (math.isfinite(x) and math.isfinite(y)):
            continue
        stamp_ns = times.ns(float(doors.time_s[k]))
        text = {"pose": {"position": {"x": round(x, COORD_DECIMALS), "y": round(y, COORD_DECIMALS),
                                      "z": 0.0},
                         "orientation": IDENTITY_POSE["orientation"]},
                "billboard": True, "font_size": 16.0, "scale_invariant": True,
                "color": _color(DOORWAY_RGBA), "text": "D"}
        yield stamp_ns, {"deletions": [], "entities": [_entity(f"doorway/{k}", stamp_ns, texts=[text])]}


__all__ = ["ARC_POINTS", "FRAME_ID", "McapTimes", "beam_outlines", "beam_updates", "beam_updates_json",
           "doorway_updates", "encode_json", "foxglove_time", "path_update", "path_update_json"]

"""map.mcap read back with the mcap library: the map equals grid.npz, the scene lands where it should."""

from __future__ import annotations

import base64
import dataclasses
import functools
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from sonarmap.batch import BeamChunk, beams_from_logs
from sonarmap.config import load_config
from sonarmap.fuse import FuseResult, first_fusion, fuse
from sonarmap.io import iter_log, log_options, read_log
from sonarmap.io.export import StagedOutput
from sonarmap.io.map_mcap import MapMcapWriter, write_map_mcap
from sonarmap.io.scene_update import ARC_POINTS

# the laboratory has doorways (§5) and no-echo readings, and fuses in well under a second
SAMPLE = Path(__file__).resolve().parents[1] / "samples" / "laboratory.csv"
TOPICS = ("/map", "/map_grid", "/path", "/beams", "/doorways")


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory) -> tuple[FuseResult, Path]:
    """``sonarmap fuse``'s way: map.mcap takes the beams while fusing."""
    out = tmp_path_factory.mktemp("mcap") / "run"
    with StagedOutput(out) as staged:
        result = fuse([SAMPLE], load_config(), beam_sink=staged.beam_sink())
        staged.write(result)
    return result, out


@pytest.fixture(scope="module")
def result(run: tuple[FuseResult, Path]) -> FuseResult:
    return run[0]


@pytest.fixture(scope="module")
def out_dir(run: tuple[FuseResult, Path]) -> Path:
    return run[1]


@pytest.fixture(scope="module")
def beams() -> BeamChunk:
    """Every beam fused from the sample, read whole (the chunked reading is tested below)."""
    config = load_config()
    log = read_log(SAMPLE, log_options(config))
    return beams_from_logs([log], config, first_fusion([log], config))[1]


def messages(path: Path, topic: str) -> list[tuple[int, Any]]:
    """(log time ns, message) on ``topic`` in log-time order: CDR decoded, JSON parsed."""
    with open(path, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        if topic == "/map":
            return [(m.log_time, decoded)
                    for _, _, m, decoded in reader.iter_decoded_messages(topics=[topic])]
        return [(m.log_time, json.loads(m.data)) for _, _, m in reader.iter_messages(topics=[topic])]


def raw_messages(path: Path, log_time_order: bool = True) -> list[tuple[str, int, bytes]]:
    """(topic, log time ns, data) of every message, in log-time order or in the file's."""
    with open(path, "rb") as stream:
        return [(channel.topic, m.log_time, m.data) for _, channel, m
                in make_reader(stream).iter_messages(log_time_order=log_time_order)]


def fuse_to_mcap(path: Path, logs: list[Path]) -> FuseResult:
    """Fuse ``logs`` with a :class:`MapMcapWriter` at ``path`` taking the beams."""
    with MapMcapWriter(path) as writer:
        result = fuse(logs, load_config(), beam_sink=writer)
        writer.finish(result)
    return result


def test_channels_have_their_schemas_encodings_and_the_latched_qos(out_dir: Path) -> None:
    with open(out_dir / "map.mcap", "rb") as stream:
        summary = make_reader(stream).get_summary()
    assert summary is not None
    channels = {c.topic: c for c in summary.channels.values()}
    expected = {
        "/map": ("nav_msgs/msg/OccupancyGrid", "ros2msg", "cdr"),
        "/map_grid": ("foxglove.Grid", "jsonschema", "json"),
        "/path": ("foxglove.SceneUpdate", "jsonschema", "json"),
        "/beams": ("foxglove.SceneUpdate", "jsonschema", "json"),
        "/doorways": ("foxglove.SceneUpdate", "jsonschema", "json"),
    }
    assert set(channels) == set(expected) == set(TOPICS)
    for topic, (name, schema_encoding, message_encoding) in expected.items():
        schema = summary.schemas[channels[topic].schema_id]
        assert (schema.name, schema.encoding, channels[topic].message_encoding) == (
            name, schema_encoding, message_encoding)
    text = summary.schemas[channels["/map"].schema_id].data.decode()
    for dependency in ("std_msgs/Header", "builtin_interfaces/Time", "nav_msgs/MapMetaData",
                       "geometry_msgs/Pose", "geometry_msgs/Point", "geometry_msgs/Quaternion"):
        assert f"{'=' * 80}\nMSG: {dependency}\n" in text
    (qos,) = yaml.safe_load(channels["/map"].metadata["offered_qos_profiles"])
    assert (qos["durability"], qos["reliability"], qos["history"], qos["depth"]) == (1, 1, 1, 1)
    assert {chunk.compression for chunk in summary.chunk_indexes} == {"zstd"}


def test_occupancy_grid_is_grid_npz_labels_at_the_grids_origin(result: FuseResult,
                                                               out_dir: Path) -> None:
    maps = messages(out_dir / "map.mcap", "/map")
    times = [time for time, _ in maps]
    assert result.time_span_s[0] == 0.0
    assert times == [0, round(result.time_span_s[1] * 1e9)]  # latched: at the start and end
    with np.load(out_dir / "grid.npz", allow_pickle=False) as npz:
        labels, origin = npz["labels"], npz["origin_m"]
    grid = result.grid
    for time, message in maps:
        assert message.header.frame_id == "map"
        assert message.header.stamp.sec * 10**9 + message.header.stamp.nanosec == time
        info = message.info
        assert (info.width, info.height) == (grid.width, grid.height)
        assert info.resolution == pytest.approx(grid.resolution_m)
        assert (info.origin.position.x, info.origin.position.y) == tuple(origin.tolist())
        assert info.origin.orientation.w == 1.0
        np.testing.assert_array_equal(np.array(message.data, dtype=np.int8).reshape(labels.shape),
                                      labels)
    assert set(np.unique(labels).tolist()) == {-1, 0, 100}


def test_foxglove_grid_holds_the_same_labels_and_the_occupancy(result: FuseResult,
                                                               out_dir: Path) -> None:
    (_, grid_message), _ = messages(out_dir / "map.mcap", "/map_grid")
    fields = {f["name"]: f for f in grid_message["fields"]}
    assert (fields["occupancy"]["type"], fields["label"]["type"]) == (7, 2)  # FLOAT32, INT8
    stride = grid_message["cell_stride"]
    width = grid_message["column_count"]
    assert grid_message["row_stride"] == stride * width == stride * result.grid.width
    cells = np.frombuffer(base64.b64decode(grid_message["data"]), dtype=np.uint8)
    cells = cells.reshape(-1, width, stride)

    def field(name: str, dtype: str) -> np.ndarray:
        offset = fields[name]["offset"]
        size = np.dtype(dtype).itemsize
        return np.ascontiguousarray(cells[:, :, offset:offset + size]).view(dtype)[..., 0]

    np.testing.assert_array_equal(field("label", "i1"), result.labels())
    np.testing.assert_array_equal(field("occupancy", "<f4"), result.occupancy().astype(np.float32))
    assert grid_message["pose"]["position"] == {"x": result.grid.origin_x_m,
                                                "y": result.grid.origin_y_m, "z": 0.0}
    assert grid_message["cell_size"] == {"x": result.grid.resolution_m, "y": result.grid.resolution_m}
    assert grid_message["frame_id"] == "map"


def test_path_is_the_robots_path(result: FuseResult, out_dir: Path) -> None:
    for _, update in messages(out_dir / "map.mcap", "/path"):
        (entity,) = update["entities"]
        (line,) = entity["lines"]
        points = np.array([[p["x"], p["y"]] for p in line["points"]])
        np.testing.assert_allclose(points, result.path_m[0], atol=5e-4)
        assert entity["frame_id"] == "map" and line["type"] == 0  # LINE_STRIP


def test_each_reading_is_a_sector_at_its_own_time(result: FuseResult, beams: BeamChunk,
                                                  out_dir: Path) -> None:
    updates = messages(out_dir / "map.mcap", "/beams")
    assert [time for time, _ in updates] == sorted({round(t * 1e9) for t in beams.time_s.tolist()})
    entities = [entity for _, update in updates for entity in update["entities"]]
    assert len(entities) == len(beams.batch) == result.summary["readings"]["used"]
    half_rad = result.config.sensors.beam_width_rad / 2
    for k in (0, len(entities) // 2, len(entities) - 1):
        entity = entities[k]
        assert entity["id"] == f"beam/{beams.sensor[k]}"
        assert entity["timestamp"]["sec"] + entity["timestamp"]["nsec"] / 1e9 == pytest.approx(
            beams.time_s[k])
        points = entity["lines"][0]["points"]
        assert len(points) == 1 + ARC_POINTS
        sx, sy = points[0]["x"], points[0]["y"]
        batch = beams.batch
        assert (sx, sy) == pytest.approx((batch.sensor_x_m[k], batch.sensor_y_m[k]), abs=5e-4)
        for point, offset in zip(points[1:], np.linspace(-half_rad, half_rad, ARC_POINTS),
                                 strict=True):
            dx, dy = point["x"] - sx, point["y"] - sy
            assert math.hypot(dx, dy) == pytest.approx(batch.range_m[k], abs=2e-3)
            bearing = math.atan2(dy, dx) - batch.sensor_yaw_rad[k]
            assert math.remainder(bearing - offset, 2 * math.pi) == pytest.approx(0, abs=1e-3)


def test_doorways_are_marked_d_where_and_when_recognised(result: FuseResult, out_dir: Path) -> None:
    doors = result.doorways
    assert len(doors) > 0
    updates = messages(out_dir / "map.mcap", "/doorways")
    assert len(updates) == len(doors)
    for k, (time, update) in enumerate(updates):
        (entity,) = update["entities"]
        (text,) = entity["texts"]
        assert text["text"] == "D"
        assert time == round(float(doors.time_s[k]) * 1e9)
        position = text["pose"]["position"]
        assert (position["x"], position["y"]) == pytest.approx(
            (doors.point_x_m[k], doors.point_y_m[k]), abs=5e-4)


def required_missing(schema: dict[str, Any], value: Any, where: str = "") -> list[str]:
    """Keys a JSON schema's ``required`` lists that ``value`` lacks, at any depth."""
    if isinstance(value, list):
        return [m for k, item in enumerate(value)
                for m in required_missing(schema.get("items", {}), item, f"{where}[{k}]")]
    if not isinstance(value, dict):
        return []
    missing = [f"{where}.{key}" for key in schema.get("required", []) if key not in value]
    properties = schema.get("properties", {})
    return missing + [m for key, item in value.items() if key in properties
                      for m in required_missing(properties[key], item, f"{where}.{key}")]


def test_json_messages_carry_every_field_their_foxglove_schema_requires(out_dir: Path) -> None:
    with open(out_dir / "map.mcap", "rb") as stream:
        for schema, channel, message in make_reader(stream).iter_messages():
            if channel.message_encoding == "json":
                spec = json.loads(schema.data)
                assert spec["title"] == schema.name
                assert required_missing(spec, json.loads(message.data)) == [], channel.topic


def test_a_reader_gets_the_messages_in_log_time_order_though_the_file_is_not(
        tmp_path: Path) -> None:
    """Beams are written as fused and the map at the end: mcap's reader orders them by log time
    through the chunk index, as Foxglove does, even for two logs that overlap in time."""
    fuse_to_mcap(tmp_path / "map.mcap", [SAMPLE, SAMPLE])
    in_file = raw_messages(tmp_path / "map.mcap", log_time_order=False)
    in_time = raw_messages(tmp_path / "map.mcap")
    assert [t for _, t, _ in in_file] != sorted(t for _, t, _ in in_file)
    assert [t for _, t, _ in in_time] == sorted(t for _, t, _ in in_time)
    assert sorted(in_time) == sorted(in_file)


def test_beams_are_the_same_fused_in_one_chunk_or_many(tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    fuse_to_mcap(tmp_path / "whole.mcap", [SAMPLE])
    monkeypatch.setattr("sonarmap.fuse.iter_log", functools.partial(iter_log, chunk_readings=64))
    fuse_to_mcap(tmp_path / "chunked.mcap", [SAMPLE])
    whole, chunked = raw_messages(tmp_path / "whole.mcap"), raw_messages(tmp_path / "chunked.mcap")
    assert ([m for m in chunked if m[0] != "/beams"] == [m for m in whole if m[0] != "/beams"])

    def beam_entities(path: Path) -> list[tuple[int, Any]]:
        return [(time, entity) for time, update in messages(path, "/beams")
                for entity in update["entities"]]

    every = beam_entities(tmp_path / "whole.mcap")
    assert beam_entities(tmp_path / "chunked.mcap") == every
    assert len(every) == 1277


def test_write_map_mcap_of_the_whole_beams_writes_what_the_sink_wrote(
        result: FuseResult, beams: BeamChunk, out_dir: Path, tmp_path: Path) -> None:
    write_map_mcap(tmp_path / "map.mcap", result, beams)
    assert raw_messages(tmp_path / "map.mcap") == raw_messages(out_dir / "map.mcap")
    write_map_mcap(tmp_path / "no_beams.mcap", result)
    assert raw_messages(tmp_path / "no_beams.mcap") == [
        m for m in raw_messages(out_dir / "map.mcap") if m[0] != "/beams"]


def test_a_writer_left_unfinished_removes_its_file(beams: BeamChunk, tmp_path: Path) -> None:
    path = tmp_path / "map.mcap"
    with pytest.raises(RuntimeError), MapMcapWriter(path) as writer:
        writer.begin((0.0, 60.0))
        writer.add(beams)
        assert path.exists()
        raise RuntimeError("fusion fails")
    assert not path.exists()


def test_negative_log_times_are_shifted_to_zero(tmp_path: Path) -> None:
    log = tmp_path / "log.csv"
    log.write_text("time,x,y,theta,sensor,range\n-1.5,1,1,0,0,1.0\n-0.5,1.1,1,0,1,1.2\n")
    with MapMcapWriter(tmp_path / "map.mcap") as writer:
        result = fuse([log], load_config(None, ["safety_circle.enabled=false"]), beam_sink=writer)
        writer.finish(result)
    assert result.time_span_s == (-1.5, -0.5)
    assert [t for t, _ in messages(tmp_path / "map.mcap", "/beams")] == [0, 10**9]
    assert [t for t, _ in messages(tmp_path / "map.mcap", "/map")] == [0, 10**9]


@pytest.mark.parametrize("block", [7, 256])
def test_beam_json_is_byte_for_byte_the_json_of_the_beam_dicts(
        result: FuseResult, beams: BeamChunk, block: int, monkeypatch: pytest.MonkeyPatch) -> None:
    from sonarmap.io import scene_update

    monkeypatch.setattr(scene_update, "_UPDATES_A_BLOCK", block)
    times = scene_update.McapTimes.of(result.time_span_s)
    fast = list(scene_update.beam_updates_json(beams, times))
    assert fast == [(stamp_ns, scene_update.encode_json(update))
                    for stamp_ns, update in scene_update.beam_updates(beams, times)]


def test_beams_the_template_cannot_hold_take_the_dicts(result: FuseResult,
                                                       beams: BeamChunk) -> None:
    from sonarmap.io.scene_update import McapTimes, beam_updates, beam_updates_json, encode_json

    times = McapTimes.of(result.time_span_s)
    far = dataclasses.replace(beams, batch=dataclasses.replace(
        beams.batch, sensor_x_m=beams.batch.sensor_x_m + 2e9))  # beyond json_text.MAX_DECIMAL
    assert list(beam_updates_json(far, times)) == [
        (stamp_ns, encode_json(update)) for stamp_ns, update in beam_updates(far, times)]
    broken = dataclasses.replace(beams, batch=dataclasses.replace(
        beams.batch, range_m=np.where(np.arange(len(beams.batch)) == 5, np.inf,
                                      beams.batch.range_m)))
    with pytest.raises(ValueError, match="not JSON compliant"):
        list(beam_updates_json(broken, times))


def test_path_and_grid_json_are_byte_for_byte_the_json_of_their_dicts(result: FuseResult) -> None:
    from sonarmap.io.map_mcap import foxglove_grid, foxglove_grid_json, grid_cells
    from sonarmap.io.scene_update import encode_json, path_update, path_update_json

    stamp_ns = 1_234_567_891_234
    assert path_update_json(result, stamp_ns) == encode_json(path_update(result, stamp_ns))
    assert (foxglove_grid_json(result, stamp_ns, base64.b64encode(grid_cells(result)))
            == encode_json(foxglove_grid(result, stamp_ns)))
    two = dataclasses.replace(result, path_m=[result.path_m[0], result.path_m[0][:0],
                                              result.path_m[0][::-3] + 0.0004])  # also an empty path
    assert path_update_json(two, stamp_ns) == encode_json(path_update(two, stamp_ns))
    far = dataclasses.replace(result, path_m=[result.path_m[0] + 2e9])  # beyond json_text.MAX_DECIMAL
    assert path_update_json(far, stamp_ns) == encode_json(path_update(far, stamp_ns))

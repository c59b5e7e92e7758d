"""map.mcap read back with the mcap library: the map equals grid.npz, the scene lands where it should."""

from __future__ import annotations

import base64
import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from sonarmap.config import load_config
from sonarmap.fuse import FuseResult, fuse
from sonarmap.io.export import StagedOutput
from sonarmap.io.map_mcap import ARC_POINTS, write_map_mcap

# the laboratory has doorways (§5) and no-echo readings, and fuses in well under a second
SAMPLE = Path(__file__).resolve().parents[1] / "samples" / "laboratory.csv"


@pytest.fixture(scope="module")
def result() -> FuseResult:
    return fuse([SAMPLE], load_config())


@pytest.fixture(scope="module")
def out_dir(result: FuseResult, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("mcap") / "run"
    with StagedOutput(out) as staged:
        staged.write(result)
    return out


def messages(path: Path, topic: str) -> list[tuple[int, Any]]:
    """(log time ns, message) on ``topic`` in log-time order: CDR decoded, JSON parsed."""
    with open(path, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        if topic == "/map":
            return [(m.log_time, decoded)
                    for _, _, m, decoded in reader.iter_decoded_messages(topics=[topic])]
        return [(m.log_time, json.loads(m.data)) for _, _, m in reader.iter_messages(topics=[topic])]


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
    assert set(channels) == set(expected)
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
    assert times == [0, round(float(result.time_s.max()) * 1e9)]  # latched: at the start and end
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

    np.testing.assert_array_equal(field("label", "i1"), result.labels)
    np.testing.assert_array_equal(field("occupancy", "<f4"), result.occupancy.astype(np.float32))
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


def test_each_reading_is_a_sector_at_its_own_time(result: FuseResult, out_dir: Path) -> None:
    updates = messages(out_dir / "map.mcap", "/beams")
    assert [time for time, _ in updates] == sorted({round(t * 1e9) for t in result.time_s.tolist()})
    entities = [entity for _, update in updates for entity in update["entities"]]
    assert len(entities) == len(result.beams)
    half_rad = result.config.sensors.beam_width_rad / 2
    beams = result.beams
    for k in (0, len(entities) // 2, len(entities) - 1):
        entity = entities[k]
        assert entity["id"] == f"beam/{result.sensor[k]}"
        assert entity["timestamp"]["sec"] + entity["timestamp"]["nsec"] / 1e9 == pytest.approx(
            result.time_s[k])
        points = entity["lines"][0]["points"]
        assert len(points) == 1 + ARC_POINTS
        sx, sy = points[0]["x"], points[0]["y"]
        assert (sx, sy) == pytest.approx((beams.sensor_x_m[k], beams.sensor_y_m[k]), abs=5e-4)
        for point, offset in zip(points[1:], np.linspace(-half_rad, half_rad, ARC_POINTS),
                                 strict=True):
            dx, dy = point["x"] - sx, point["y"] - sy
            assert math.hypot(dx, dy) == pytest.approx(beams.range_m[k], abs=2e-3)
            bearing = math.atan2(dy, dx) - beams.sensor_yaw_rad[k]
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


def test_messages_are_written_in_log_time_order(out_dir: Path) -> None:
    with open(out_dir / "map.mcap", "rb") as stream:
        times = [m.log_time for _, _, m in make_reader(stream).iter_messages(log_time_order=False)]
    assert times == sorted(times)


def test_negative_log_times_are_shifted_to_zero(tmp_path: Path) -> None:
    log = tmp_path / "log.csv"
    log.write_text("time,x,y,theta,sensor,range\n-1.5,1,1,0,0,1.0\n-0.5,1.1,1,0,1,1.2\n")
    result = fuse([log], load_config(None, ["safety_circle.enabled=false"]))
    write_map_mcap(tmp_path / "map.mcap", result)
    assert [t for t, _ in messages(tmp_path / "map.mcap", "/beams")] == [0, 10**9]
    assert [t for t, _ in messages(tmp_path / "map.mcap", "/map")] == [0, 10**9]


@pytest.mark.parametrize("block", [7, 256])
def test_beam_json_is_byte_for_byte_the_json_of_the_beam_dicts(
        result: FuseResult, block: int, monkeypatch: pytest.MonkeyPatch) -> None:
    from sonarmap.io import map_mcap

    monkeypatch.setattr(map_mcap, "_UPDATES_A_BLOCK", block)
    times = map_mcap._Times.of(result)
    fast = list(map_mcap.beam_updates_json(result, times))
    assert fast == [(stamp_ns, map_mcap._json(update))
                    for stamp_ns, update in map_mcap.beam_updates(result, times)]


def test_beams_the_template_cannot_hold_take_the_dicts(result: FuseResult) -> None:
    import dataclasses

    from sonarmap.io.map_mcap import _json, _Times, beam_updates, beam_updates_json

    far = dataclasses.replace(result, beams=dataclasses.replace(
        result.beams, sensor_x_m=result.beams.sensor_x_m + 2e9))  # beyond json_text.MAX_DECIMAL
    times = _Times.of(far)
    assert list(beam_updates_json(far, times)) == [
        (stamp_ns, _json(update)) for stamp_ns, update in beam_updates(far, times)]
    broken = dataclasses.replace(result, beams=dataclasses.replace(
        result.beams, range_m=np.where(np.arange(len(result.beams)) == 5, np.inf,
                                       result.beams.range_m)))
    with pytest.raises(ValueError, match="not JSON compliant"):
        list(beam_updates_json(broken, _Times.of(broken)))

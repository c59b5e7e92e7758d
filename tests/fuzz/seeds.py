"""Small valid inputs for every parser, which the mutations start from.

MCAP seeds come in each compression the spec allows, with small chunks (so a
file has several) and, uncompressed, without CRCs, so that mutations reach the
records and messages inside the chunks instead of only tripping the CRC.
"""

from __future__ import annotations

import functools
import io
import json
import math
import tempfile
from pathlib import Path

import numpy as np
from mcap.writer import CompressionType, Writer

from sonarmap.config import DoorwayConfig, thresholds_to_yaml
from sonarmap.io.native_mcap import READING_SCHEMA, SCHEMA_NAME, SCHEMA_VERSION, TOPIC
from sonarmap.record.protocols import arcos_wire as wire

ROOT = Path(__file__).resolve().parents[2]

CSV_LOG = b"""# a tiny log
time,x,y,theta,sensor,range
0.0,1.0,1.0,0.0,0,3.87
0.0,1.0,1.0,0.0,2,1.46
0.0,1.0,1.0,0.0,4,
0.4,1.05,1.0,0.1,1,inf
0.4,1.05,1.0,0.1,3,-inf
0.8,1.1,1.0,0.2,5,nan
"""
CSV_LOG_MOUNTS = b"""time,x,y,theta,sensor,range,sensor_x,sensor_y,sensor_yaw,scan
0.0,0.0,0.0,0.0,0,2.5,0.1,0.0,0.0,0
0.1,0.0,0.0,0.0,1,2.6,0.0,0.1,1.5707963,0
0.2,0.1,0.0,0.0,7,,0.0,-0.1,-1.5707963,1
"""


def _readings(mounts: bool = False) -> list[dict[str, object]]:
    out: list[dict[str, object]] = []
    for k in range(12):
        reading: dict[str, object] = {"time": 0.1 * k, "x": 1.0 + 0.01 * k, "y": 2.0, "theta": 0.05 * k,
                                      "sensor": k % 8, "range": ["inf", 2.5, "-inf", "nan"][k % 4]
                                      if k % 3 == 0 else 1.0 + 0.1 * k}
        if mounts:
            reading.update(sensor_x=0.1, sensor_y=0.0, sensor_yaw=0.3 * k, scan=k // 4)
        out.append(reading)
    return out


def native_mcap(compression: CompressionType, *, mounts: bool = False, chunk_size: int = 300,
                crcs: bool = True, messages: list[bytes] | None = None) -> bytes:
    """A native recording (as :class:`~sonarmap.io.native_mcap.NativeMcapWriter` lays it out)."""
    buffer = io.BytesIO()
    writer = Writer(buffer, chunk_size=chunk_size, compression=compression, enable_crcs=crcs)
    writer.start(profile="", library="fuzz seed")
    writer.add_metadata("sonarmap", {"version": "0", "schema_version": SCHEMA_VERSION})
    schema = writer.register_schema(SCHEMA_NAME, "jsonschema", json.dumps(READING_SCHEMA).encode())
    channel = writer.register_channel(TOPIC, "json", schema)
    if messages is None:
        messages = [json.dumps(r, separators=(",", ":")).encode() for r in _readings(mounts)]
    for k, data in enumerate(messages):
        writer.add_message(channel, log_time=k * 100_000_000, publish_time=k * 100_000_000, data=data)
    writer.finish()  # type: ignore[no-untyped-call]
    return buffer.getvalue()


@functools.cache
def native_mcap_seeds() -> tuple[bytes, ...]:
    return (
        native_mcap(CompressionType.ZSTD),
        native_mcap(CompressionType.LZ4, mounts=True),
        native_mcap(CompressionType.NONE, crcs=False),
        native_mcap(CompressionType.NONE, mounts=True, crcs=False, chunk_size=10_000),
    )


def ros2_mcap(compressed: bool, layout: str = "range_jazzy", pose: str = "odometry") -> bytes:
    """A ROS 2 recording: odometry (or /tf, or PoseStamped), /tf_static mounts, Range, a String."""
    from ros2_recording import Recording  # the test helper writes with mcap_ros2.writer

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "seed.mcap"
        with Recording(path, layout, compressed=compressed) as rec:
            rec.writer._writer._Writer__chunk_size = 400  # several chunks in a tiny file
            rec.transforms(0, [("base_link", "sonar_0", 0.1, 0.0, 0.0),
                               ("base_link", "sonar_1", 0.0, 0.1, math.pi / 2)], static=True)
            for k in range(8):
                t = k * 100_000_000
                if pose == "odometry":
                    rec.odometry(t, 0.1 * k, 0.0, 0.05 * k)
                elif pose == "tf":
                    rec.transforms(t, [("odom", "base_link", 0.1 * k, 0.0, 0.05 * k)])
                else:
                    rec.pose_stamped(t, 0.1 * k, 0.0, 0.05 * k)
                rec.range(f"/sonar_{k % 2}", t + 50_000_000, f"sonar_{k % 2}", 1.0 + 0.1 * k)
            rec.string("/battery", 0, "ok")
        return path.read_bytes()


@functools.cache
def ros2_mcap_seeds() -> tuple[bytes, ...]:
    return (ros2_mcap(True), ros2_mcap(False, "range_humble", "tf"),
            ros2_mcap(False, "range_jazzy", "pose_stamped"))


@functools.cache
def config_seeds() -> tuple[bytes, ...]:
    return tuple(p.read_bytes() for p in sorted((ROOT / "configs").glob("*.yaml")))


@functools.cache
def world_seeds() -> tuple[bytes, ...]:
    return tuple(p.read_bytes() for p in sorted((ROOT / "samples" / "worlds").glob("*.yaml")))


def thresholds_seeds() -> tuple[bytes, ...]:
    return (thresholds_to_yaml(DoorwayConfig(max_angle_deg=17.0, max_dist_m=0.22),
                               "trained on four worlds").encode(),
            b"doorway:\n  max_angle_deg: 12\n  max_dist_m: 0.2\n  exemption: false\n")


def record_csv_seeds() -> tuple[bytes, ...]:
    body = CSV_LOG.replace(b"\n", b"\r\n")
    return (CSV_LOG, body, CSV_LOG_MOUNTS, b"0.0,1,1,0,3,2.0\n0.1,1,1,0,4,2.1,0\n")


def arcos_stream(sips: int = 4) -> bytes:
    """A robot's side after the handshake: standard SIPs with sonar readings."""
    out = b""
    for k in range(sips):
        sip = wire.StandardSip(wire.SIP_MOVING, 32760 + 3 * k, 100 + k, 10 * k,
                               tuple((n, 500 + 40 * n + k) for n in range(k % 3, 16, 3)))
        out += wire.packet(sip.encode())
    return out


def arcos_handshake() -> bytes:
    """The robot's answers to SYNC0, SYNC1 and SYNC2 (a p3dx)."""
    return (wire.packet(bytes([wire.SYNC0])) + wire.packet(bytes([wire.SYNC1]))
            + wire.packet(wire.sync2_reply("fuzzbot", wire.ROBOTS["p3dx"])))


def arcos_seeds() -> tuple[bytes, ...]:
    return (arcos_stream(), arcos_stream(1), b"\xfa\xfb\x03\x00\x00\x00" + arcos_stream(2))


def grid_npz(**changes: object) -> bytes:
    """A grid.npz as ``fuse`` writes it (a tiny map)."""
    labels = np.array([[-1, 0, 100], [0, 0, 100]], dtype=np.int8)
    arrays: dict[str, object] = {
        "labels": labels, "occupancy": np.array([[0.5, 0.1, 0.9], [0.1, 0.1, 0.9]], dtype=np.float32),
        "log_odds": np.zeros((2, 3), dtype=np.float32), "resolution_m": np.float64(0.1),
        "origin_m": np.array([0.0, 0.0]), "config_yaml": np.array("grid: {}"),
    }
    arrays.update(changes)
    buffer = io.BytesIO()
    np.savez_compressed(buffer, **arrays)  # type: ignore[arg-type]
    return buffer.getvalue()


def maps_seeds() -> tuple[bytes, ...]:
    buffer = io.BytesIO()
    labels = np.zeros((3, 4), dtype=np.int8)
    np.savez(buffer, labels=labels, occupancy=np.zeros((3, 4), dtype=np.float32),
             resolution_m=np.float64(0.05), origin_m=np.array([1.0, -2.0]))
    return (grid_npz(), buffer.getvalue())

"""One fuzz target per parser, and the hypothesis strategy that feeds it.

A target is ``bytes -> None``: it hands the bytes to the parser (through a file
where the parser reads files) and checks the invariants of what comes back.
It lets only :class:`~sonarmap.errors.SonarmapError` escape; the protocol
parsers never raise for bad bytes, they return problems, so for them any
exception at all is a defect.
"""

from __future__ import annotations

import contextlib
import math
import signal
import struct
import tempfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import FrameType

import numpy as np
from hypothesis import strategies as st
from mcap.writer import CompressionType

from fuzz import seeds
from fuzz.mutate import mutated, mutated_lines, mutated_mcap, one_of_inputs
from sonarmap.config import SensorConfig, load_config
from sonarmap.errors import SonarmapError
from sonarmap.io import LogOptions, read_log
from sonarmap.io.csv_stream import CsvStreamWriter
from sonarmap.io.maps import read_fused_map
from sonarmap.io.native_mcap import NativeMcapWriter
from sonarmap.readings import SonarLog
from sonarmap.record.protocols import ProtocolOptions
from sonarmap.record.protocols import arcos_wire as wire
from sonarmap.record.protocols.arcos import ArcosProtocol
from sonarmap.record.protocols.base import Decoded, DeviceProtocol, Reading
from sonarmap.record.protocols.csv_lines import MAX_LINE_BYTES, CsvLineProtocol
from sonarmap.record.validate import ReadingGuard
from sonarmap.world import load_world

SENSORS = 20


class InputTimeout(AssertionError):
    """One input took longer than its time bound: a hang."""


@contextlib.contextmanager
def time_limit(seconds: float) -> Iterator[None]:
    """Raise :class:`InputTimeout` in the main thread if the block runs longer than ``seconds``."""
    def expire(signum: int, frame: FrameType | None) -> None:
        raise InputTimeout(f"an input ran longer than {seconds} s")

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


_workdir: Path | None = None


def workdir() -> Path:
    """A directory for this process's input files (reused: one file per target)."""
    global _workdir
    if _workdir is None:
        _workdir = Path(tempfile.mkdtemp(prefix="sonarmap-fuzz-"))
    return _workdir


def _file(name: str, data: bytes) -> Path:
    path = workdir() / name
    path.write_bytes(data)
    return path


# --- what a log reader's result must satisfy ---------------------------------------------------

def check_log(log: SonarLog, sensor_count: int = SENSORS) -> None:
    """The promises every log reader makes about the readings it returns.

    A negative range is malformed in the CSV contract; a ROS 2 Range keeps any
    finite range for the classification to judge against its limits (below
    min_range), so it is only checked where no per-reading limits are given.
    """
    n = len(log)
    columns = [log.time_s, log.robot_x_m, log.robot_y_m, log.robot_theta_rad, log.sensor]
    optional = [log.mount_x_m, log.mount_y_m, log.mount_yaw_rad, log.scan, log.beam_width_rad,
                log.min_range_m, log.max_range_m]
    assert all(c.shape == (n,) for c in columns + [c for c in optional if c is not None]), "lengths"
    for name, values in (("time", log.time_s), ("x", log.robot_x_m), ("y", log.robot_y_m),
                         ("theta", log.robot_theta_rad)):
        assert np.all(np.isfinite(values)), f"non-finite {name} in a parsed log"
    assert np.all(np.diff(log.time_s) >= 0), "time goes backwards in a parsed log"
    assert log.sensor.dtype == np.int64 and np.all(log.sensor >= 0), "negative transducer index"
    if log.min_range_m is None:
        assert not np.any(np.isfinite(log.range_m) & (log.range_m < 0)), "negative range"
    if log.mount_x_m is None:
        assert np.all(log.sensor < sensor_count), "a transducer the ring does not have"
    else:
        assert log.mount_y_m is not None and log.mount_yaw_rad is not None
        for values in (log.mount_x_m, log.mount_y_m, log.mount_yaw_rad):
            assert np.all(np.isfinite(values)), "non-finite mount"
    if log.scan is not None:
        assert np.all(log.scan >= 0) and np.all(np.diff(log.scan) >= 0), "scan negative or going back"


def _read_log(name: str, data: bytes) -> None:
    path = _file(name, data)
    for skip_bad in (False, True):
        check_log(read_log(path, LogOptions(SENSORS, skip_bad=skip_bad)))


# --- the targets ------------------------------------------------------------------------------

def csv_log(data: bytes) -> None:
    _read_log("log.csv", data)


def mcap_native(data: bytes) -> None:
    _read_log("native.mcap", data)


def mcap_ros2(data: bytes) -> None:
    _read_log("ros2.mcap", data)


def config(data: bytes) -> None:
    load_config(_file("config.yaml", data))


def thresholds(data: bytes) -> None:
    load_config(None, thresholds=_file("thresholds.yaml", data))


def world(data: bytes) -> None:
    load_world(_file("world.yaml", data))


def maps_npz(data: bytes) -> None:
    directory = workdir() / "map"
    directory.mkdir(exist_ok=True)
    (directory / "grid.npz").write_bytes(data)
    labels, occupancy = read_fused_map(directory)
    assert occupancy.shape == labels.cells.shape


def _pieces(data: bytes) -> Iterator[bytes]:
    """``data`` split as reads from a port would split it (sizes from its length, repeatable)."""
    sizes = (1, 7, 64, 3, 255, 2, 1024, 5)
    at, k = 0, len(data)
    while at < len(data):
        size = sizes[k % len(sizes)]
        yield data[at:at + size]
        at, k = at + size, k + 1


def _record(protocol: DeviceProtocol, data: bytes, start: bytes, bound: Callable[[], int]) -> None:
    """Feed ``data`` as the recorder does, write what the guard keeps, read the files back."""
    now = 1000.0
    protocol.start(now)
    if start:
        protocol.feed(start, now)
    guard = ReadingGuard(SensorConfig(count=SENSORS))
    out = workdir() / "record"
    out.mkdir(exist_ok=True)
    kept: list[Reading] = []
    with NativeMcapWriter(out / "rec.mcap", overwrite=True, streaming=True) as mcap, \
            CsvStreamWriter(out / "rec.csv", overwrite=True) as csv:
        for piece in _pieces(data):
            now += 0.01
            decoded = protocol.feed(piece, now)
            decoded.extend(protocol.poll(now))
            assert bound() <= MAX_BUFFER, f"the protocol holds {bound()} bytes"
            assert isinstance(decoded, Decoded)
            for reading in decoded.readings:
                for accepted in _guarded(guard.check(reading)):
                    mcap.write_reading(accepted.fields())
                    csv.write_reading(accepted.fields())
                    kept.append(accepted)
        protocol.pending()
        for accepted in _guarded(guard.finish() if hasattr(guard, "finish") else None):
            mcap.write_reading(accepted.fields())
            csv.write_reading(accepted.fields())
            kept.append(accepted)
    if not kept:
        return
    for name in ("rec.mcap", "rec.csv"):
        try:
            log = read_log(out / name, LogOptions(SENSORS))
        except SonarmapError as err:  # the recorder wrote what sonarmap cannot read
            raise AssertionError(f"{name} does not read back: {err}") from err
        check_log(log)
        assert len(log) == len(kept), f"{name}: {len(kept)} readings written, {len(log)} read back"


def _guarded(checked: object) -> list[Reading]:
    """The readings the guard lets through (a ``Checked``, or the older (reading, ...) tuple)."""
    if checked is None:
        return []
    if isinstance(checked, tuple):
        return [checked[0]] if checked[0] is not None else []
    readings: list[Reading] = checked.readings  # type: ignore[attr-defined]
    return readings


MAX_BUFFER = 3 + wire.MAX_COUNT + MAX_LINE_BYTES  # one incomplete packet or line (and a read)


def record_csv(data: bytes) -> None:
    protocol = CsvLineProtocol(ProtocolOptions())
    _record(protocol, data, b"", lambda: len(protocol.buffer))


def record_arcos(data: bytes) -> None:
    protocol = ArcosProtocol(ProtocolOptions())
    handshake = b"" if data[:1] == b"\x00" else seeds.arcos_handshake()
    _record(protocol, data, handshake, protocol.reader.pending)


# --- inputs -----------------------------------------------------------------------------------

CSV_TOKENS = ("", "inf", "-inf", "nan", "NaN", "1e308", "1e309", "-0", "0", "-1", "1_0", "0x10",
              " 3 ", "19", "20", "99999999999999999999", "9" * 400, "1" + "0" * 30, "é", "\x00",
              "4.2.1", "+1", "time", "\t")
YAML_TOKENS = ("0", "-1", "1e-3", "1e400", "9" * 400, "-" + "9" * 30, ".nan", ".inf", "-.inf",
               "null", "~", "true", "no", "''", "[]", "{}", "[1, 2]", "[[1, 2], [3]]", "!!float x",
               "!!python/object:os.system x", "&a [1, 2]", "*a", "*undefined", "|", "'", "\"",
               "[", "{", "\t", "x: y: z", "? [1]", "<<: *a", "!!binary AAAA", "2001-12-14")


def _yaml_specials() -> st.SearchStrategy[bytes]:
    """YAML that stresses the loader: deep nesting, alias expansion, tags, many documents."""
    depth = st.integers(1, 3000)
    laughs = ("a: &a [x, x, x, x, x, x, x, x, x]\nb: &b [*a, *a, *a, *a, *a, *a, *a, *a, *a]\n"
              "c: &c [*b, *b, *b, *b, *b, *b, *b, *b, *b]\nd: &d [*c, *c, *c, *c, *c, *c, *c, *c, *c]\n"
              "e: &e [*d, *d, *d, *d, *d, *d, *d, *d, *d]\nf: &f [*e, *e, *e, *e, *e, *e, *e, *e, *e]\n")
    keyed = ("a: &a {p: 1, q: 1, r: 1, s: 1, t: 1, u: 1, v: 1, w: 1}\n"
             "b: &b {p: *a, q: *a, r: *a, s: *a, t: *a, u: *a, v: *a, w: *a}\n"
             "c: &c {p: *b, q: *b, r: *b, s: *b, t: *b, u: *b, v: *b, w: *b}\n"
             "d: &d {p: *c, q: *c, r: *c, s: *c, t: *c, u: *c, v: *c, w: *c}\n"
             "e: &e {p: *d, q: *d, r: *d, s: *d, t: *d, u: *d, v: *d, w: *d}\n"
             "f: &f {p: *e, q: *e, r: *e, s: *e, t: *e, u: *e, v: *e, w: *e}\n"
             "g: &g {p: *f, q: *f, r: *f, s: *f, t: *f, u: *f, v: *f, w: *f}\n")
    keys = st.sampled_from(("grid", "grid:\n  origin_m", "grid:\n  resolution_m", "sensors:\n  count",
                            "ros:\n  range_topics", "doorway", "doorway:\n  max_dist_m", "walls",
                            "trajectory:\n  waypoints", "noise", "surfaces", "seed"))
    return st.one_of(
        depth.map(lambda n: ("grid: " + "[" * n + "]" * n + "\n").encode()),
        depth.map(lambda n: ("grid: " + "{a: " * n + "1" + "}" * n + "\n").encode()),
        st.tuples(st.sampled_from((laughs, keyed)), keys).map(
            lambda t: (t[0] + "\n".join(f"{line}" for line in t[1].split("\n")) + " *f\n").encode()),
        st.sampled_from(("---\ngrid: {}\n---\ngrid: {}\n", "%YAML 1.1\n---\n", "!!python/name:os.system\n",
                         "grid: !!python/object/apply:os.system [true]\n", "\ufeffgrid: {}\n",
                         "grid:\n\tresolution_m: 1\n", "doorway: !!set {a, b}\n")).map(str.encode),
    )


def _yaml(seeds_: tuple[bytes, ...]) -> st.SearchStrategy[bytes]:
    return one_of_inputs(mutated(seeds_), mutated_lines(seeds_, YAML_TOKENS),
                         mutated_lines(seeds_, tuple(f" {t}" for t in YAML_TOKENS)), _yaml_specials())


def _csv_rows() -> st.SearchStrategy[bytes]:
    """A header of known (and unknown) columns and rows of awkward fields."""
    columns = st.lists(st.sampled_from(("time", "x", "y", "theta", "sensor", "range", "sensor_x",
                                        "sensor_y", "sensor_yaw", "scan", "extra", "")),
                       min_size=1, max_size=11)
    field = st.one_of(st.sampled_from(CSV_TOKENS), st.floats().map(repr),
                      st.integers(-10, 10**20).map(str), st.text(max_size=8))
    rows = st.lists(st.lists(field, min_size=1, max_size=11).map(",".join), max_size=12)
    return st.tuples(columns, rows, st.sampled_from(("\n", "\r\n", "\r"))).map(
        lambda t: (",".join(t[0]) + t[2] + t[2].join(t[1])).encode("utf-8", "surrogatepass"))


def _native_messages() -> st.SearchStrategy[bytes]:
    """Well-framed native recordings whose messages carry awkward JSON."""
    import json

    value = st.one_of(st.sampled_from(("inf", "-inf", "nan", "", None, True, [], {})),
                      st.floats(allow_nan=False), st.integers(-10, 2**70), st.text(max_size=4))
    names = st.sampled_from(("time", "x", "y", "theta", "sensor", "range", "sensor_x", "sensor_y",
                             "sensor_yaw", "scan", "other"))
    message = st.one_of(
        st.dictionaries(names, value, max_size=11).map(lambda d: json.dumps(d).encode()),
        st.fixed_dictionaries({"time": st.floats(-1e300, 1e300), "x": st.floats(-1e3, 1e3),
                               "y": st.just(0.0), "theta": st.just(0.0),
                               "sensor": st.integers(0, 2**66), "range": value},
                              optional={"sensor_x": value, "sensor_y": value, "sensor_yaw": value,
                                        "scan": value}).map(lambda d: json.dumps(d).encode()),
        st.sampled_from((b"NaN", b"[1e999]", b"{\"time\": 1e999}", b"\xff", b"", b"{" * 2000)),
    )
    return st.lists(message, min_size=1, max_size=6).map(
        lambda m: seeds.native_mcap(CompressionType.NONE, crcs=False, messages=m))


def _ros2_messages() -> st.SearchStrategy[bytes]:
    """Valid ROS 2 recordings whose field values are awkward: NaN poses, huge frame numbers."""
    number = st.one_of(st.sampled_from((math.nan, math.inf, -math.inf, 0.0, -0.0, 1e308)),
                       st.floats(-10, 10))
    angle = st.one_of(st.just(math.nan), st.floats(-1e6, 1e6))  # the writer takes sin(yaw)
    number32 = st.one_of(st.sampled_from((math.nan, math.inf, -math.inf, -1.0, 3e38)),
                         st.floats(-10, 10, width=32))
    frame = st.sampled_from(("sonar_0", "sonar_1", "sonar_19", "sonar_20", "sonar_" + "9" * 25,
                             "", "/", "base_link", "odom", "sonar_00"))
    stamp = st.integers(0, 10**9)
    event = st.one_of(
        st.tuples(st.just("odom"), stamp, number, number, angle),
        st.tuples(st.just("range"), stamp, frame, number32, number32, number32, number32),
        st.tuples(st.just("static"), frame, frame, number, angle),
        st.tuples(st.just("tf"), stamp, frame, frame, number),
    )
    return st.lists(event, min_size=1, max_size=8).map(_ros2_recording)


def _ros2_recording(events: list[tuple[object, ...]]) -> bytes:
    from ros2_recording import Recording

    path = workdir() / "made-ros2.mcap"
    with Recording(path, compressed=False) as rec:
        rec.odometry(0, 0.0, 0.0, 0.0)
        for event in events:
            kind, rest = event[0], event[1:]
            if kind == "odom":
                t, x, y, yaw = rest
                rec.odometry(int(t), float(x), float(y), float(yaw))  # type: ignore[call-overload]
            elif kind == "range":
                t, frame, r, fov, low, high = rest
                rec.range("/sonar", int(t), str(frame), float(r), field_of_view=float(fov),  # type: ignore
                          min_range=float(low), max_range=float(high))  # type: ignore[arg-type]
            elif kind == "static":
                parent, child, x, yaw = rest
                rec.transforms(0, [(str(parent), str(child), float(x), 0.0, float(yaw))],  # type: ignore
                               static=True)
            else:
                t, parent, child, x = rest
                rec.transforms(int(t), [(str(parent), str(child), float(x), 0.0, 0.0)])  # type: ignore
        rec.odometry(10**9, 1.0, 0.0, 0.0)
    return path.read_bytes()


def _sips() -> st.SearchStrategy[bytes]:
    """Well-framed SIPs with awkward fields: any sonar number, range, position, heading."""
    sonar = st.tuples(st.integers(0, 255), st.integers(0, 0xFFFF))
    sip = st.builds(lambda kind, x, y, h, s: wire.packet(
        wire.StandardSip(kind, x, y, h, tuple(s)).encode()[:252]),
        st.sampled_from((0x32, 0x33, 0x30, 0x3F)), st.integers(0, 0xFFFF), st.integers(0, 0xFFFF),
        st.integers(-0x8000, 0x7FFF), st.lists(sonar, max_size=40))
    return st.lists(st.one_of(sip, st.binary(max_size=8)), max_size=6).map(b"".join)


def _npz_specials() -> st.SearchStrategy[bytes]:
    shapes = st.sampled_from(((1 << 40,), (1 << 20, 1 << 20), (0,), (2, 3, 1), (1 << 62, 4)))
    return shapes.map(_declared_shape_npz)


def _declared_shape_npz(shape: tuple[int, ...]) -> bytes:
    """A grid.npz whose labels' .npy header declares ``shape`` over a few bytes of data."""
    import io
    import zipfile

    header = f"{{'descr': '|i1', 'fortran_order': False, 'shape': {shape!r}, }}"
    header += " " * ((64 - (10 + len(header) + 1) % 64) % 64) + "\n"
    npy = b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header.encode() + bytes(6)
    base = io.BytesIO(seeds.grid_npz())
    out = io.BytesIO()
    with zipfile.ZipFile(base) as source, zipfile.ZipFile(out, "w") as target:
        for item in source.infolist():
            target.writestr(item.filename, npy if item.filename == "labels.npy"
                            else source.read(item.filename))
    return out.getvalue()


@dataclass(frozen=True)
class Target:
    """A parser's target and its inputs."""

    name: str
    run: Callable[[bytes], None]
    inputs: Callable[[], st.SearchStrategy[bytes]]


TARGETS: dict[str, Target] = {t.name: t for t in (
    Target("csv_log", csv_log, lambda: one_of_inputs(
        mutated((seeds.CSV_LOG, seeds.CSV_LOG_MOUNTS)),
        mutated_lines((seeds.CSV_LOG, seeds.CSV_LOG_MOUNTS), CSV_TOKENS), _csv_rows())),
    Target("config", config, lambda: _yaml(seeds.config_seeds())),
    Target("thresholds", thresholds, lambda: _yaml(seeds.thresholds_seeds())),
    Target("world", world, lambda: _yaml(seeds.world_seeds())),
    Target("mcap_native", mcap_native, lambda: one_of_inputs(
        mutated_mcap(seeds.native_mcap_seeds()), _native_messages())),
    Target("mcap_ros2", mcap_ros2, lambda: one_of_inputs(
        mutated_mcap(seeds.ros2_mcap_seeds()), _ros2_messages())),
    Target("record_csv", record_csv, lambda: one_of_inputs(
        mutated(seeds.record_csv_seeds()), mutated_lines(seeds.record_csv_seeds(), CSV_TOKENS))),
    Target("record_arcos", record_arcos, lambda: one_of_inputs(
        mutated(seeds.arcos_seeds()), _sips())),
    Target("maps_npz", maps_npz, lambda: one_of_inputs(mutated(seeds.maps_seeds()), _npz_specials())),
)}

__all__ = ["TARGETS", "InputTimeout", "Target", "check_log", "time_limit"]

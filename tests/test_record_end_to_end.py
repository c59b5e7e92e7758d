"""``sonarmap record`` against the fake device over pseudo-terminals and TCP, in both protocols."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from functools import cache
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from sonarmap.cli import main
from sonarmap.config import SensorConfig
from sonarmap.devices.fake_device import FakeDevice, device_run
from sonarmap.errors import InputError
from sonarmap.io import LogOptions, read_log
from sonarmap.io.mcap_records import McapReadReport, iter_mcap_messages
from sonarmap.io.native_collector import NativeCollector
from sonarmap.readings import SonarLog
from sonarmap.record import (
    ProtocolOptions,
    ReadingGuard,
    Recorder,
    RecordOptions,
    SerialSource,
    make_protocol,
)
from sonarmap.record.protocols import Reading
from sonarmap.record.protocols.arcos import ArcosSettings
from sonarmap.world import load_world

WORLD = Path(__file__).parent.parent / "samples" / "worlds" / "office.yaml"
SENSORS = SensorConfig()
RATE_HZ = 400.0


@cache
def run_of(protocol: str) -> SonarLog:
    return device_run(load_world(WORLD), SENSORS, protocol)


def recorded(path: Path) -> SonarLog:
    collector = NativeCollector(path, LogOptions(sensor_count=SENSORS.count))
    for message in iter_mcap_messages(path, McapReadReport()):
        collector.accept(message)
    log = collector.finish()
    assert log is not None
    return log


def assert_readings(log: SonarLog, expected: list[Reading], *, times: bool = True) -> None:
    """Every expected reading, in order, bit for bit (NaN equal to NaN)."""
    assert len(log) == len(expected)
    columns = {"robot_x_m": "x_m", "robot_y_m": "y_m", "robot_theta_rad": "theta_rad",
               "sensor": "sensor", "range_m": "range_m", **({"time_s": "time_s"} if times else {})}
    for column, name in columns.items():
        np.testing.assert_array_equal(getattr(log, column), [getattr(r, name) for r in expected],
                                      err_msg=column)
    if expected and expected[0].mount is not None:
        assert log.mount_x_m is not None and log.mount_yaw_rad is not None
        np.testing.assert_array_equal(log.mount_x_m, [r.mount[0] for r in expected if r.mount])
        np.testing.assert_array_equal(log.mount_yaw_rad, [r.mount[2] for r in expected if r.mount])


def record(device: FakeDevice, out: Path, protocol: str, *, stamp_host: bool = False,
           reconnect: bool = False, max_readings: int | None = None, duration_s: float = 20.0,
           csv: Path | None = None, stop_when: Callable[[Recorder], bool] | None = None
           ) -> tuple[Recorder, list[str]]:
    messages: list[str] = []
    options = ProtocolOptions(sensors=SENSORS, stamp_host=stamp_host,
                              settings={"arcos": ArcosSettings(sip_cycle_s=device.tick_s)})
    recorder = Recorder(SerialSource(device.address()), make_protocol(protocol, options),
                        ReadingGuard(SENSORS),
                        RecordOptions(out, csv=csv, max_readings=max_readings, duration_s=duration_s,
                                      reconnect=reconnect, reconnect_wait_s=0.05,
                                      flush_interval_s=0.2),
                        report=messages.append,
                        should_stop=lambda: stop_when is not None and stop_when(recorder))
    recorder.run()
    return recorder, messages


@pytest.mark.parametrize("protocol, tcp", [("csv", False), ("arcos", False), ("arcos", True)])
def test_every_reading_sent_arrives_exactly_and_in_order(tmp_path: Path, protocol: str,
                                                         tcp: bool) -> None:
    device = FakeDevice(run_of(protocol), protocol, rate_hz=RATE_HZ,
                        tcp=("127.0.0.1", 0) if tcp else None).start()
    try:
        total = len(run_of(protocol))
        recorder, _ = record(device, tmp_path / "r.mcap", protocol, max_readings=total,
                             csv=tmp_path / "r.csv")
    finally:
        device.stop()
    assert recorder.stats.readings == total and recorder.stats.bad == 0
    assert_readings(recorded(tmp_path / "r.mcap"), device.served)
    assert_readings(read_log(tmp_path / "r.csv", LogOptions(SENSORS.count)), device.served)
    if protocol == "csv":  # the simulator's own log, bit for bit
        sim = run_of("csv")
        np.testing.assert_array_equal(recorded(tmp_path / "r.mcap").range_m, sim.range_m)


DAMAGED_TICKS = {3: "garbage", 5: "bad_checksum", 7: "cut short"}


def _damage(tick: int, data: bytes) -> bytes:
    if tick == 3:
        return b"\x00\x13garbage\xfa" + data  # stays readable: garbage before the header
    if tick == 5:
        broken = bytearray(data)
        broken[-3] ^= 0x55  # a payload byte: the checksum fails
        return bytes(broken)
    if tick == 7:
        return data[: len(data) // 2]  # a frame cut short; the next header resynchronises
    return data


def test_arcos_garbage_bad_checksums_and_partial_frames_are_counted_and_skipped(
        tmp_path: Path) -> None:
    rounds = 30  # a short run: it ends, and then every reading sent is known
    whole = run_of("arcos")
    short = whole.readings(slice(0, int(np.searchsorted(whole.time_s,
                                                         np.unique(whole.time_s)[rounds]))))
    device = FakeDevice(short, "arcos", rate_hz=RATE_HZ)
    lost: list[Reading] = []
    sent = [0]

    def damage(tick: int, data: bytes) -> bytes:
        if tick in (5, 7):
            lost.extend(device.served[sent[0]:])
        sent[0] = len(device.served)
        return _damage(tick, data)

    def all_arrived(recorder: Recorder) -> bool:
        # stop once the run is over and what was not damaged has arrived (or at the bound)
        return device.finished and recorder.stats.readings >= len(device.served) - len(lost)

    device.corrupt = damage
    device.start()
    try:
        recorder, messages = record(device, tmp_path / "r.mcap", "arcos", stamp_host=True,
                                    duration_s=60.0, stop_when=all_arrived)
    finally:
        device.stop()
    problems = recorder.stats.problems
    assert problems["garbage"] >= 1 and problems["bad_checksum"] >= 2
    assert any("checksum" in m for m in messages) and any("outside any packet" in m for m in messages)
    assert lost
    kept = [r for r in device.served if all(r is not gone for gone in lost)]
    log = recorded(tmp_path / "r.mcap")
    assert_readings(log, kept[: len(log)], times=False)
    assert len(log) == len(kept)


def _csv_damage(tick: int, data: bytes) -> bytes:
    if tick == 4:
        return b"\xff\xfe\xfd\n" + data  # a line that is not text
    if tick == 6:
        return data.replace(b"\n", b",oops\n", 1)  # the first line gets a seventh field
    if tick == 8:
        return data + b"0.1,2"  # a partial line: the next tick's first line is joined to it
    return data


def test_csv_garbage_and_partial_lines_are_counted_and_skipped(tmp_path: Path) -> None:
    device = FakeDevice(run_of("csv"), "csv", rate_hz=RATE_HZ)
    lost: list[Reading] = []

    def damage(tick: int, data: bytes) -> bytes:
        if tick in (6, 9):
            lost.append(device.served[len(device.served) - data.count(b"\n")])
        return _csv_damage(tick, data)

    device.corrupt = damage
    device.start()
    try:
        recorder, messages = record(device, tmp_path / "r.mcap", "csv", max_readings=500)
    finally:
        device.stop()
    problems = recorder.stats.problems
    assert problems == {"garbage": 1, "malformed": 2}
    assert any("line" in m and "fields" in m for m in messages)
    kept = [r for r in device.served if all(r is not gone for gone in lost)]
    assert_readings(recorded(tmp_path / "r.mcap"), kept[:500])


def test_a_device_unplugged_mid_stream_is_reported_and_the_file_stays_readable(
        tmp_path: Path) -> None:
    device = FakeDevice(run_of("csv"), "csv", rate_hz=RATE_HZ, disconnect_after=300).start()
    try:
        recorder, messages = record(device, tmp_path / "r.mcap", "csv")
    finally:
        device.stop()
    assert recorder.stats.ended_by == "device lost"
    assert any(m.startswith("device lost") for m in messages)
    log = recorded(tmp_path / "r.mcap")
    per_round = math.ceil(SENSORS.count / 2)
    assert len(log) >= len(device.served) - per_round  # bytes in flight die with the device
    assert_readings(log, device.served[: len(log)])
    report = McapReadReport()
    list(iter_mcap_messages(tmp_path / "r.mcap", report))
    assert report.complete


def test_reconnect_resumes_into_the_same_files_and_marks_the_gap(tmp_path: Path) -> None:
    device = FakeDevice(run_of("csv"), "csv", rate_hz=RATE_HZ, tcp=("127.0.0.1", 0),
                        disconnect_after=300).start()
    total = len(run_of("csv"))
    try:
        recorder, messages = record(device, tmp_path / "r.mcap", "csv", reconnect=True,
                                    max_readings=total - 40, csv=tmp_path / "r.csv")
    finally:
        device.stop()
    assert recorder.stats.gaps == 1 and device.sessions == 2
    assert any("back after" in m for m in messages)
    assert "# gap: device lost" in (tmp_path / "r.csv").read_text()
    log = recorded(tmp_path / "r.mcap")
    assert len(log) == total - 40 and log.time_s[-1] > log.time_s[299]
    assert_readings(log, device.served[: len(log)])


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-c", "from sonarmap.cli import main; main()", *args]


def _wait_for(condition: Callable[[], bool], timeout_s: float = 10.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.01)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_ends_the_recording_cleanly(tmp_path: Path, sig: signal.Signals) -> None:
    device = FakeDevice(run_of("csv"), "csv", rate_hz=100).start()
    out = tmp_path / "r.mcap"
    try:
        process = subprocess.Popen(_cli("record", "--port", device.address(), "--out", str(out)),
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        _wait_for(lambda: len(device.served) > 50)
        process.send_signal(sig)
        stdout, stderr = process.communicate(timeout=10)
    finally:
        device.stop()
    assert process.returncode == 0, stderr
    assert "ended: stopped" in stderr and f"recording: {out}" in stdout
    report = McapReadReport()
    list(iter_mcap_messages(out, report))
    assert report.complete
    log = recorded(out)
    assert_readings(log, device.served[: len(log)])


def _durable(path: Path) -> int:
    """The readings a reader finds in a recording being written (0 before the first flush)."""
    collector = NativeCollector(path, LogOptions(sensor_count=SENSORS.count))
    try:
        for message in iter_mcap_messages(path, McapReadReport()):
            collector.accept(message)
    except (InputError, OSError):  # not there yet, or its header not yet written out
        return 0
    log = collector.finish()
    return 0 if log is None else len(log)


def test_sigkill_loses_nothing_older_than_the_flush_interval(tmp_path: Path) -> None:
    """What a reader found on disk before the kill is still there after it.

    No timing slack: the test watches the file grow flush by flush (each flush
    makes more readings readable), kills the recorder after a few, and checks
    that everything seen before the kill survived and that the flushes kept up.
    """
    flush_s = 0.2
    device = FakeDevice(run_of("csv"), "csv", rate_hz=100).start()
    out = tmp_path / "r.mcap"
    seen: list[int] = []
    try:
        process = subprocess.Popen(_cli("record", "--port", device.address(), "--out", str(out),
                                        "--flush-interval", str(flush_s), "--quiet"),
                                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

        def grew() -> bool:
            count = _durable(out)
            if count > (seen[-1] if seen else 0):
                seen.append(count)
            return len(seen) >= 3  # three flushes seen, each with more readings

        _wait_for(grew, timeout_s=60.0)
        os.kill(process.pid, signal.SIGKILL)
        process.wait(timeout=10)
    finally:
        device.stop()
    result = CliRunner().invoke(main, ["fuse", str(out), "--out", str(tmp_path / "map")])
    assert result.exit_code == 0, result.output
    assert "did not finish" in result.output  # fuse warns about the missing footer
    log = read_log(out, LogOptions(SENSORS.count))
    assert len(log) >= seen[-1] > seen[0] > 0
    assert_readings(log, device.served[: len(log)])


@pytest.mark.parametrize("protocol", ["csv", "arcos"])
def test_fusing_a_recording_gives_the_map_of_the_simulators_own_log(tmp_path: Path,
                                                                    protocol: str) -> None:
    device = FakeDevice(run_of(protocol), protocol, rate_hz=RATE_HZ).start()
    try:
        record(device, tmp_path / "r.mcap", protocol, max_readings=len(run_of(protocol)))
    finally:
        device.stop()
    from sonarmap.io.csv_writer import write_csv_log
    own = run_of("csv") if protocol == "csv" else _as_log(device.served)
    write_csv_log(tmp_path / "own.csv", own)
    runner = CliRunner()
    for name, log in (("rec", tmp_path / "r.mcap"), ("own", tmp_path / "own.csv")):
        result = runner.invoke(main, ["fuse", str(log), "--out", str(tmp_path / name), "-q"])
        assert result.exit_code == 0, result.output
    with np.load(tmp_path / "rec" / "grid.npz") as rec, np.load(tmp_path / "own" / "grid.npz") as own_grid:
        for key in ("labels", "origin_m"):
            np.testing.assert_array_equal(rec[key], own_grid[key], err_msg=key)
    assert (tmp_path / "rec" / "map.pgm").read_bytes() == (tmp_path / "own" / "map.pgm").read_bytes()


def _as_log(served: list[Reading]) -> SonarLog:
    from sonarmap.cli.fake_device_cmd import _served_log
    return _served_log(served, "served")

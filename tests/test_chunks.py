"""Fusing a log chunk by chunk is fusing it whole: the heuristics' context crosses chunk edges."""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import numpy as np
import pytest

from sonarmap.batch import BeamChunk, beams_from_logs, join_chunks
from sonarmap.chunks import in_context
from sonarmap.config import load_config
from sonarmap.errors import InputError
from sonarmap.fuse import first_fusion, fuse, fuse_logs, fuse_sources
from sonarmap.integrate import row_bands
from sonarmap.io import LogOptions, iter_log, read_log
from sonarmap.readings import SonarLog

ROOT = Path(__file__).resolve().parents[1]
LAB = ROOT / "samples" / "laboratory.csv"


def pieces(log: SonarLog, size: int) -> list[SonarLog]:
    return [log.readings(slice(k, k + size)) for k in range(0, len(log), size)]


def test_each_chunk_comes_with_every_reading_within_the_window() -> None:
    log = read_log(LAB, LogOptions(sensor_count=20))
    window = 0.7
    seen = []
    for part in in_context(pieces(log, 23), window):
        chunk = part.log.time_s[part.start:part.stop]
        seen.append(chunk)
        lo, hi = np.searchsorted(log.time_s, [chunk[0] - window, chunk[-1] + window],
                                 side="left")[0], np.searchsorted(log.time_s, chunk[-1] + window,
                                                                  side="right")
        np.testing.assert_array_equal(part.log.time_s, log.time_s[lo:hi])
    np.testing.assert_array_equal(np.concatenate(seen), log.time_s)


def test_a_burst_longer_than_a_chunk_is_held_back_until_its_window_is_complete() -> None:
    log = read_log(LAB, LogOptions(sensor_count=20))
    same_time = log.readings(slice(0, 60))
    burst = SonarLog(same_time.source, np.zeros(60), same_time.robot_x_m, same_time.robot_y_m,
                     same_time.robot_theta_rad, same_time.sensor, same_time.range_m)
    parts = list(in_context(pieces(burst, 7), 1.0))
    assert [p.stop - p.start for p in parts] == [7] * 8 + [4]
    assert all(len(p.log) == 60 for p in parts)  # every reading is within every other's window


@pytest.mark.parametrize("settings, size", [
    ([], 1), ([], 97), (["safety_circle.window_s=3.0"], 13),
    (["beam.model=quadratic", "integrator.method=addition", "decay.kind=constant"], 97),
])
def test_fusing_in_chunks_equals_fusing_whole(settings: list[str], size: int) -> None:
    config = load_config(None, settings)
    log = read_log(LAB, LogOptions(sensor_count=20))
    whole = fuse_logs([log], config)
    chunked = fuse_sources([functools.partial(pieces, log, size)], config)
    np.testing.assert_array_equal(chunked.state.dense(), whole.state.dense())
    for name in ("time_s", "point_x_m", "alpha_deg", "d_m"):
        np.testing.assert_array_equal(getattr(chunked.doorways, name), getattr(whole.doorways, name))
    assert len(whole.doorways) > 0
    drop = {"kernel_seconds", "compile_seconds"}
    assert ({k: v for k, v in chunked.summary.items() if k not in drop}
            == {k: v for k, v in whole.summary.items() if k not in drop})


def test_fuse_reads_files_in_chunks(monkeypatch: pytest.MonkeyPatch) -> None:
    """The file path through the readers' chunks gives the map of the log read whole."""
    config = load_config()
    whole = fuse_logs([read_log(LAB, LogOptions(sensor_count=20))], config)
    monkeypatch.setattr("sonarmap.fuse.iter_log", functools.partial(iter_log, chunk_readings=64))
    chunked = fuse([LAB], config)
    np.testing.assert_array_equal(chunked.state.dense(), whole.state.dense())
    np.testing.assert_array_equal(chunked.path_m[0], whole.path_m[0])


def test_the_beam_sink_gets_the_time_span_then_every_chunk_in_order(
        monkeypatch: pytest.MonkeyPatch) -> None:
    config = load_config()
    log = read_log(LAB, LogOptions(sensor_count=20))
    calls: list[tuple[float, float] | BeamChunk] = []

    class Sink:
        def begin(self, time_span_s: tuple[float, float]) -> None:
            calls.append(time_span_s)

        def add(self, chunk: BeamChunk) -> None:
            calls.append(chunk)

    monkeypatch.setattr("sonarmap.fuse.iter_log", functools.partial(iter_log, chunk_readings=64))
    result = fuse([LAB], config, beam_sink=Sink())
    span, *chunks = calls
    assert span == result.time_span_s == (log.time_s[0], log.time_s[-1])
    assert len(chunks) == -(-len(log) // 64) and all(isinstance(c, BeamChunk) for c in chunks)
    joined = join_chunks(chunks)
    whole = beams_from_logs([log], config, first_fusion([log], config))[1]
    for name in ("time_s", "sensor", "beam_width_rad"):
        np.testing.assert_array_equal(getattr(joined, name), getattr(whole, name))
    for name in whole.batch.__dataclass_fields__:
        np.testing.assert_array_equal(getattr(joined.batch, name), getattr(whole.batch, name))
    np.testing.assert_array_equal(result.doorways.time_s, whole.doorways.time_s)
    assert result.summary["readings"]["used"] == len(whole.batch)


def test_the_first_fusions_findings_cross_logs_and_chunks_alike() -> None:
    """Two logs, the second fusion given what the first found in both: in chunks as whole."""
    config = load_config()
    lab = read_log(LAB, LogOptions(sensor_count=20))
    square = read_log(ROOT / "samples" / "square_room.csv", LogOptions(sensor_count=20))
    whole = fuse_logs([lab, square], config)
    chunked = fuse_sources([functools.partial(pieces, lab, 53), functools.partial(pieces, square, 17)],
                           config)
    np.testing.assert_array_equal(chunked.state.dense(), whole.state.dense())
    once = load_config(None, ["safety_circle.known_surfaces=false", "doorway.clear_opening=false"])
    assert whole.summary["passes"] == 2 and len(whole.doorways) > 0
    assert not np.array_equal(fuse_logs([lab, square], once).state.dense(), whole.state.dense())


@pytest.mark.parametrize("settings", [
    [], ["decay.kind=distance"],
    ["beam.model=quadratic", "integrator.method=addition", "decay.kind=constant"],
])
@pytest.mark.parametrize("jobs", [2, 3])
def test_several_jobs_make_the_map_of_one_bit_for_bit(settings: list[str], jobs: int) -> None:
    config = load_config(None, settings)
    log = read_log(LAB, LogOptions(sensor_count=20))
    one = fuse_logs([log], config)
    many = fuse_logs([log], config, jobs=jobs)
    np.testing.assert_array_equal(many.state.dense(), one.state.dense())
    assert many.summary["cells_updated"] == one.summary["cells_updated"]


def test_row_bands_cover_the_grid_once_and_balance_the_work() -> None:
    config = load_config()
    log = read_log(LAB, LogOptions(sensor_count=20))
    result = fuse_logs([log], config)
    chunk = beams_from_logs([log], config)[1]
    bands = row_bands(chunk.batch, result.grid, config.sensors.max_error_m, chunk.beam_width_rad, 4)
    assert bands[0][0] == 0 and bands[-1][1] == result.grid.height
    assert all(a[1] == b[0] for a, b in zip(bands, bands[1:], strict=False))
    assert len(bands) == 4


def test_readings_exactly_a_window_apart_in_floating_point_are_in_each_others_context() -> None:
    """0.898 - 0.198 <= 0.7 for the heuristics, yet 0.198 + 0.7 < 0.898: the context must
    reach that reading (a reviewer's case: millisecond stamps 0.35 s apart, window 0.7 s)."""
    config = load_config(None, ["safety_circle.window_s=0.7"])
    base = read_log(LAB, LogOptions(sensor_count=20))
    times = np.round(0.198 + np.round(base.time_s / 0.4) * 0.35, 3)
    log = dataclasses.replace(base, time_s=times)
    whole = fuse_logs([log], config)
    for size in (1, 7, 20):
        chunked = fuse_sources([functools.partial(pieces, log, size)], config)
        np.testing.assert_array_equal(chunked.state.dense(), whole.state.dense())


@pytest.mark.parametrize("size", [64, 100, 500])
def test_the_drawn_path_does_not_depend_on_the_chunks(size: int) -> None:
    config = load_config()
    log = read_log(ROOT / "samples" / "square_room.csv", LogOptions(sensor_count=20))
    whole = fuse_logs([log], config).path_m[0]
    chunked = fuse_sources([functools.partial(pieces, log, size)], config).path_m[0]
    np.testing.assert_array_equal(chunked, whole)
    assert 0 < len(whole) <= 240  # at most the distinct positions, at least one a half cell


def test_a_log_that_changes_between_the_passes_is_an_error_not_a_wrong_map() -> None:
    log = read_log(LAB, LogOptions(sensor_count=20))
    calls = []

    def growing() -> list[SonarLog]:  # the second pass sees a transducer the first did not
        calls.append(1)
        part = log.readings(slice(0, 200))
        if len(calls) == 1:
            keep = part.sensor != 3
            return [SonarLog(part.source, part.time_s[keep], part.robot_x_m[keep],
                             part.robot_y_m[keep], part.robot_theta_rad[keep], part.sensor[keep],
                             part.range_m[keep])]
        return [part]

    with pytest.raises(InputError, match="the log changed while it was read"):
        fuse_sources([growing], load_config())


def test_a_log_that_changes_between_the_two_fusions_is_an_error_not_a_wrong_map() -> None:
    """The second fusion takes the first's safety radii and doorways chunk by chunk: a log read
    differently the third time (survey, first fusion, second) cannot be given them."""
    log = read_log(LAB, LogOptions(sensor_count=20))
    for changed in (log.readings(slice(0, 150)), log.readings(slice(0, 300))):
        calls: list[int] = []

        def source(changed: SonarLog = changed, calls: list[int] = calls) -> list[SonarLog]:
            calls.append(1)
            return pieces(log.readings(slice(0, 200)) if len(calls) < 3 else changed, 50)

        with pytest.raises(InputError, match="the log changed while it was read"):
            fuse_sources([source], load_config())
        assert len(calls) == 3


def test_the_second_fusion_reuses_the_first_fusions_heuristics(monkeypatch: pytest.MonkeyPatch) -> None:
    """The §4 bound and the §5 windows run in the first fusion only (the second's beams are those
    computed afresh, which test_the_beam_sink_gets_the_time_span_then_every_chunk_in_order pins)."""
    import sonarmap.batch

    calls = []
    bound = sonarmap.batch.surface_safe_radii
    monkeypatch.setattr(sonarmap.batch, "surface_safe_radii",
                        lambda *args: calls.append(1) or bound(*args))
    log = read_log(LAB, LogOptions(sensor_count=20))
    result = fuse_sources([functools.partial(pieces, log, 100)], load_config())
    assert result.summary["passes"] == 2 and len(calls) == -(-len(log) // 100)


def test_a_log_whose_values_change_between_the_two_fusions_is_an_error_not_a_wrong_map() -> None:
    """The same number of readings and beams a chunk, one range changed on the third read: the
    first fusion's safety radii and doorways are not those of the readings read again."""
    log = read_log(LAB, LogOptions(sensor_count=20)).readings(slice(0, 200))
    changed_range = log.range_m.copy()
    changed_range[np.flatnonzero(np.isfinite(changed_range))[5]] += 0.5
    changed = dataclasses.replace(log, range_m=changed_range)
    calls: list[int] = []

    def source() -> list[SonarLog]:
        calls.append(1)
        return pieces(log if len(calls) < 3 else changed, 50)

    with pytest.raises(InputError, match="the log changed while it was read"):
        fuse_sources([source], load_config())
    assert len(calls) == 3
    calls.clear()
    changed = log  # read alike each time: no error
    assert fuse_sources([source], load_config()).summary["passes"] == 2 and len(calls) == 3


@pytest.mark.parametrize("shrinks", [0, 1])
def test_the_log_that_changes_between_the_two_fusions_is_the_one_named(shrinks: int) -> None:
    """Of two logs, the one read with a chunk fewer the third time is named in the error, not
    the next one, whose first chunk would otherwise have been given the lost chunk's radii."""
    logs = [dataclasses.replace(read_log(LAB, LogOptions(sensor_count=20)).readings(slice(0, 200)),
                                source=name) for name in ("first.csv", "second.csv")]
    calls: list[int] = []

    def source(number: int) -> list[SonarLog]:
        calls.append(number)
        shrunk = number == shrinks and calls.count(number) == 3
        return pieces(logs[number].readings(slice(0, 150 if shrunk else 200)), 50)

    with pytest.raises(InputError, match=f"^{logs[shrinks].source}: the log changed while it was read"):
        fuse_sources([functools.partial(source, 0), functools.partial(source, 1)], load_config())

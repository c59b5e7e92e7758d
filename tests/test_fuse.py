"""The fusion pipeline as a library call."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sonarmap.config import load_config
from sonarmap.decision import Label
from sonarmap.errors import InputError
from sonarmap.fuse import fuse, fuse_logs
from sonarmap.readings import SonarLog

HEADER = "time,x,y,theta,sensor,range"


def log_file(tmp_path: Path, *rows: str) -> Path:
    path = tmp_path / "log.csv"
    path.write_text("\n".join([HEADER, *rows]) + "\n", encoding="utf-8")
    return path


def test_nothing_to_fuse_is_an_input_error() -> None:
    with pytest.raises(InputError, match="no logs"):
        fuse([], load_config())


def test_fusing_is_deterministic(tmp_path: Path) -> None:
    path = log_file(tmp_path, "0,0,0,0,0,2.0", "0,0,0,0,2,1.5", "0.1,0.1,0,0.1,1,3.0")
    first, second = fuse([path], load_config()), fuse([path], load_config())
    np.testing.assert_array_equal(first.state.dense(), second.state.dense())
    assert first.summary["cells_updated"] == second.summary["cells_updated"] > 0


def test_a_no_echo_reading_can_clear_its_beam(tmp_path: Path) -> None:
    """Transducer 0 of a robot at the origin facing +x, four times no echo."""
    path = log_file(tmp_path, *["0,0,0,0,0,inf"] * 4)
    ignored = fuse([path], load_config())
    assert ignored.summary["readings"]["skipped"] == {"no_echo": 4}
    assert np.all(ignored.labels() == Label.UNKNOWN)
    # the exponential model's own emptiness, which vanishes at R - ε (no safety circle)
    cleared = fuse([path], load_config(None, ["sensors.no_echo=clear", "safety_circle.enabled=false",
                                              "integrator.max_confidence=0.99"]))
    assert cleared.summary["readings"]["no_echo_cleared"] == 4
    j, i = cleared.grid.cell_of(0.7, 0.0)
    assert cleared.labels()[j, i] == Label.EMPTY  # near the transducer, e^-δ is strong
    assert not np.any(cleared.labels() == Label.OCCUPIED)
    far = cleared.grid.cell_of(0.2 + 7.0 - 0.2, 0.0)  # near R - ε, where E_r -> 0
    assert cleared.occupancy()[far] == pytest.approx(0.5, abs=0.01)


def test_a_fixed_grid_keeps_its_extent_and_clips_beams(tmp_path: Path) -> None:
    path = log_file(tmp_path, "0,0,0,0,0,5.0")
    config = load_config(None, ["grid.extent=fixed", "grid.origin_m=[1, -1]",
                                "grid.size_m=[2, 2]"])
    result = fuse([path], config)
    assert (result.grid.origin_x_m, result.grid.width, result.grid.height) == (1.0, 20, 20)
    assert result.summary["cells_updated"] > 0
    assert math.isfinite(float(result.state.dense().sum()))


def beam_log(width_rad: list[float] | None, limits: tuple[float, float] | None = None) -> SonarLog:
    """Transducer 0 of a robot at the origin facing +x, one echo at 3 m per entry of ``width_rad``."""
    n = 4 if width_rad is None else len(width_rad)
    zeros = np.zeros(n)
    return SonarLog("mem", np.arange(n, dtype=np.float64), zeros, zeros, zeros,
                    np.zeros(n, dtype=np.int64), np.full(n, 3.0),
                    beam_width_rad=None if width_rad is None else np.asarray(width_rad),
                    min_range_m=None if limits is None else np.full(n, limits[0]),
                    max_range_m=None if limits is None else np.full(n, limits[1]))


FIXED = ["grid.extent=fixed", "grid.origin_m=[-1, -4]", "grid.size_m=[6, 8]"]


def test_a_beam_width_stated_by_the_log_overrides_the_configured_one() -> None:
    narrow = math.radians(20.0)
    stated = fuse_logs([beam_log([narrow] * 4)], load_config(None, FIXED))
    configured = fuse_logs([beam_log(None)], load_config(None, [*FIXED, "sensors.beam_width_deg=20"]))
    np.testing.assert_array_equal(stated.state.dense(), configured.state.dense())
    default = fuse_logs([beam_log(None)], load_config(None, FIXED))
    assert stated.summary["cells_updated"] < default.summary["cells_updated"]


def test_readings_of_different_beam_widths_are_fused_in_order_each_with_its_own() -> None:
    narrow, wide = math.radians(20.0), math.radians(40.0)
    config = load_config(None, [*FIXED, "safety_circle.enabled=false", "doorway.exemption=false"])
    mixed = fuse_logs([beam_log([narrow, wide, narrow, wide])], config)
    parts = [fuse_logs([beam_log([w, w])], config) for w in (narrow, wide)]
    assert mixed.summary["cells_updated"] == sum(p.summary["cells_updated"] for p in parts)
    # Bayes without decay adds log-odds: the mixed log is the sum of its two halves, up to
    # the float32 state's rounding of sums taken in another order (an ulp of values near 1)
    assert mixed.state.dense().dtype == np.float32
    np.testing.assert_allclose(mixed.state.dense(), parts[0].state.dense() + parts[1].state.dense(),
                               rtol=0, atol=4e-7)


def test_range_limits_stated_by_the_log_decide_what_is_an_echo() -> None:
    """3 m is an echo for the configured 0.2-7 m sensor, and no echo for one that reaches 2.5 m."""
    config = load_config(None, FIXED)
    assert fuse_logs([beam_log(None)], config).summary["readings"]["skipped"] == {}
    short = fuse_logs([beam_log(None, (0.2, 2.5))], config)
    assert short.summary["readings"]["skipped"] == {"no_echo": 4}


def test_the_first_fusions_occupied_cells_are_its_labels_in_any_band_of_rows() -> None:
    """The second fusion reads the first's occupied cells in overlapping bands, each labelled once."""
    from sonarmap.fuse import _OccupiedRows
    from sonarmap.io import LogOptions, read_log

    log = read_log(Path(__file__).resolve().parents[1] / "samples" / "laboratory.csv",
                   LogOptions(sensor_count=20))
    result = fuse_logs([log], load_config(None, ["grid.resolution_m=0.05"]))
    occupied = _OccupiedRows(result)
    height = result.grid.height
    assert height > 130
    for lo, hi in ((0, height), (3, 70), (64, 128), (100, 101), (height - 5, height), (7, 7)):
        expected = result.labels(lo, hi) == Label.OCCUPIED
        np.testing.assert_array_equal(occupied(lo, hi), expected)
    assert expected.shape == (0, result.grid.width) and occupied(0, height).any()

"""The fusion pipeline as a library call."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sonarmap.config import load_config
from sonarmap.decision import Label
from sonarmap.errors import InputError
from sonarmap.fuse import fuse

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
    np.testing.assert_array_equal(first.state, second.state)
    assert first.summary["cells_updated"] == second.summary["cells_updated"] > 0


def test_a_no_echo_reading_can_clear_its_beam(tmp_path: Path) -> None:
    """Transducer 0 of a robot at the origin facing +x, four times no echo."""
    path = log_file(tmp_path, *["0,0,0,0,0,inf"] * 4)
    ignored = fuse([path], load_config())
    assert ignored.summary["readings"]["skipped"] == {"no_echo": 4}
    assert np.all(ignored.labels == Label.UNKNOWN)
    # the exponential model's own emptiness, which vanishes at R - ε (no safety circle)
    cleared = fuse([path], load_config(None, ["sensors.no_echo=clear", "safety_circle.enabled=false",
                                              "integrator.max_confidence=0.99"]))
    assert cleared.summary["readings"]["no_echo_cleared"] == 4
    j, i = cleared.grid.cell_of(0.7, 0.0)
    assert cleared.labels[j, i] == Label.EMPTY  # near the transducer, e^-δ is strong
    assert not np.any(cleared.labels == Label.OCCUPIED)
    far = cleared.grid.cell_of(0.2 + 7.0 - 0.2, 0.0)  # near R - ε, where E_r -> 0
    assert cleared.occupancy[far] == pytest.approx(0.5, abs=0.01)


def test_a_fixed_grid_keeps_its_extent_and_clips_beams(tmp_path: Path) -> None:
    path = log_file(tmp_path, "0,0,0,0,0,5.0")
    config = load_config(None, ["grid.extent=fixed", "grid.origin_m=[1, -1]",
                                "grid.size_m=[2, 2]"])
    result = fuse([path], config)
    assert (result.grid.origin_x_m, result.grid.width, result.grid.height) == (1.0, 20, 20)
    assert result.summary["cells_updated"] > 0
    assert math.isfinite(float(result.state.sum()))

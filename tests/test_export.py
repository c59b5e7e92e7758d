"""Outputs: map_server loads our PGM + YAML to our labels; images are north up; all or nothing."""

from __future__ import annotations

import functools
import json
import os
from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image

from sonarmap.config import config_to_yaml, load_config
from sonarmap.decision import Label
from sonarmap.errors import OutputError
from sonarmap.fuse import FuseResult, fuse
from sonarmap.io import iter_log
from sonarmap.io.export import LABEL_RGB, OUTPUT_FILES, PATH_RGB, StagedOutput

SAMPLE = Path(__file__).resolve().parents[1] / "samples" / "square_room.csv"


@pytest.fixture(scope="module")
def result() -> FuseResult:
    return fuse([SAMPLE], load_config(None, ["output.draw_path=false", "output.png_scale=3"]))


@pytest.fixture(scope="module")
def out_dir(result: FuseResult, tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("out") / "run"
    with StagedOutput(out) as staged:
        staged.write(result)
    return out


def load_like_map_server(yaml_path: Path) -> tuple[dict, np.ndarray]:
    """nav2 map_server's trinary loading rule (nav2_map_server/src/map_io.cpp)."""
    meta = yaml.safe_load(yaml_path.read_text())
    pixels = np.asarray(Image.open(yaml_path.parent / meta["image"]).convert("L"), dtype=float)
    occ = (255.0 - pixels) / 255.0 if meta["negate"] == 0 else pixels / 255.0
    data = np.full(pixels.shape, -1, dtype=np.int8)
    data[occ > meta["occupied_thresh"]] = 100
    data[occ < meta["free_thresh"]] = 0
    return meta, data[::-1]  # image row 0 is the top; OccupancyGrid row 0 is the bottom


def test_map_server_loads_exactly_our_labels(result: FuseResult, out_dir: Path) -> None:
    meta, data = load_like_map_server(out_dir / "map.yaml")
    assert meta["mode"] == "trinary" and meta["resolution"] == pytest.approx(0.1)
    assert meta["origin"] == pytest.approx([result.grid.origin_x_m, result.grid.origin_y_m, 0.0])
    np.testing.assert_array_equal(data, result.labels())
    assert set(np.unique(data)) == {-1, 0, 100}


def test_map_server_origin_puts_the_room_walls_where_they_are(out_dir: Path) -> None:
    meta, data = load_like_map_server(out_dir / "map.yaml")
    res, (x0, y0, _) = meta["resolution"], meta["origin"]
    # the sample's room has walls at x = 0 and 6 and its interior (3, 0.5) is free space
    assert data[int((0.5 - y0) / res), int((3.0 - x0) / res)] == 0
    assert data[int((2.0 - y0) / res), int((0.0 - x0) / res)] == 100
    assert data[int((2.0 - y0) / res), int((6.0 - x0) / res)] == 100


def test_map_png_is_north_up_in_the_papers_colours(result: FuseResult, out_dir: Path) -> None:
    image = np.asarray(Image.open(out_dir / "map.png").convert("RGB"))
    scale = 3
    assert image.shape[:2] == (result.grid.height * scale, result.grid.width * scale)
    for label, colour in LABEL_RGB.items():
        rows, cols = np.nonzero(result.labels() == label)
        j, i = rows[0], cols[0]
        pixel = image[(result.grid.height - 1 - j) * scale + 1, i * scale + 1]
        assert tuple(pixel) == colour


def test_map_png_draws_the_robots_path_north_up(tmp_path: Path) -> None:
    log = tmp_path / "path.csv"
    log.write_text("time,x,y,theta,sensor,range\n0,1.0,1.0,0,0,1.0\n1,2.0,1.0,0,0,1.0\n")
    config = load_config(None, ["output.png_scale=4", "grid.extent=fixed",
                                "grid.origin_m=[0, 0]", "grid.size_m=[4, 4]"])
    result = fuse([log], config)
    with StagedOutput(tmp_path / "run") as staged:
        staged.write(result)
    image = np.asarray(Image.open(tmp_path / "run" / "map.png").convert("RGB"))
    # 4 m at 0.1 m and 4 px per cell: 160 px; y = 1 m is 40 px above the bottom edge
    assert image.shape[:2] == (160, 160)
    for x in (1.0, 1.5, 2.0):
        assert tuple(image[160 - 40, int(x * 40)]) == PATH_RGB
        assert tuple(image[40, int(x * 40)]) != PATH_RGB  # where south-up would draw it


def test_probability_png_is_darker_where_more_likely_occupied(result: FuseResult,
                                                              out_dir: Path) -> None:
    grey = np.asarray(Image.open(out_dir / "probability.png"))[::3, ::3][::-1]
    occupied = grey[result.labels() == Label.OCCUPIED].astype(int)
    empty = grey[result.labels() == Label.EMPTY].astype(int)
    assert occupied.max() < empty.min()


def test_grid_npz_holds_raw_grids_labels_geometry_and_config(result: FuseResult,
                                                             out_dir: Path) -> None:
    with np.load(out_dir / "grid.npz", allow_pickle=False) as npz:
        assert npz["log_odds"].dtype == np.float32
        np.testing.assert_array_equal(npz["log_odds"], result.state.dense()[0])
        assert npz["labels"].dtype == np.int8
        np.testing.assert_array_equal(npz["labels"], result.labels())
        assert npz["occupancy"].dtype == np.float32
        assert float(npz["resolution_m"]) == 0.1
        assert npz["origin_m"].tolist() == [result.grid.origin_x_m, result.grid.origin_y_m]
        assert str(npz["config_yaml"]) == config_to_yaml(result.config)


def test_summary_accounts_for_every_reading(out_dir: Path) -> None:
    summary = json.loads((out_dir / "summary.json").read_text())
    readings = summary["readings"]
    assert readings["read"] == 2400
    assert summary["scans"] == 240  # interlaced: one round of 10 transducers per position
    assert readings["used"] + sum(readings["skipped"].values()) == readings["read"]
    assert summary["cells_updated"] > readings["used"] * 10
    assert summary["kernel_seconds"] > 0
    assert summary["sonarmap_version"]
    grid = summary["grid"]
    assert sum(summary["labels"].values()) == grid["width"] * grid["height"]


def test_a_failed_run_leaves_the_previous_outputs_untouched(result: FuseResult,
                                                            out_dir: Path) -> None:
    before = {name: (out_dir / name).read_bytes() for name in OUTPUT_FILES}
    with pytest.raises(RuntimeError), StagedOutput(out_dir, overwrite=True) as staged:
        staged.write(result)
        raise RuntimeError("the run fails after writing into staging")
    assert {name: (out_dir / name).read_bytes() for name in OUTPUT_FILES} == before
    assert sorted(p.name for p in out_dir.iterdir()) == sorted(OUTPUT_FILES)
    assert "map.mcap" in OUTPUT_FILES


def open_files_under(directory: Path) -> list[str]:
    """The files under ``directory`` this process holds open."""
    fds = Path("/proc/self/fd")
    if not fds.is_dir():
        pytest.skip("needs /proc/self/fd to list open files")
    held = []
    for fd in fds.iterdir():
        try:
            target = os.readlink(fd)
        except OSError:  # closed since listed (e.g. the directory listing's own)
            continue
        if target.startswith(f"{directory}{os.sep}"):
            held.append(target)
    return held


def test_a_run_failing_mid_fusion_leaves_the_outputs_and_no_open_map_mcap(
        out_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """map.mcap is written while fusing; a failure then closes it and removes it with the rest."""
    monkeypatch.setattr("sonarmap.fuse.iter_log", functools.partial(iter_log, chunk_readings=256))
    before = {name: (out_dir / name).read_bytes() for name in OUTPUT_FILES}

    def progress(done: int, total: int) -> None:
        if done >= 1024:  # four chunks' beams have gone to map.mcap
            raise RuntimeError("the run fails mid-fusion")

    failing = pytest.raises(RuntimeError, match="mid-fusion")
    with failing, StagedOutput(out_dir, overwrite=True) as staged:
        sink = staged.beam_sink()
        assert open_files_under(out_dir) == [str(sink.path)]
        fuse([SAMPLE], load_config(), beam_sink=sink, progress=progress)
    assert open_files_under(out_dir) == []
    assert not sink.path.parent.exists()  # the staging directory
    assert {name: (out_dir / name).read_bytes() for name in OUTPUT_FILES} == before
    assert sorted(p.name for p in out_dir.iterdir()) == sorted(OUTPUT_FILES)


def test_a_failed_run_into_a_new_directory_leaves_nothing(tmp_path: Path) -> None:
    out = tmp_path / "new" / "run"
    with pytest.raises(RuntimeError), StagedOutput(out):
        raise RuntimeError("fails before writing")
    assert not out.exists()


def test_earlier_outputs_are_not_overwritten_without_asking(out_dir: Path) -> None:
    with pytest.raises(OutputError, match="--overwrite"), StagedOutput(out_dir):
        pass


def test_a_failed_run_removes_every_directory_it_made(tmp_path: Path) -> None:
    out = tmp_path / "a" / "b" / "c"
    with pytest.raises(RuntimeError), StagedOutput(out):
        raise RuntimeError("fails")
    assert not (tmp_path / "a").exists()


def test_an_empty_out_is_refused_not_taken_as_the_current_directory() -> None:
    with pytest.raises(OutputError, match="--out is empty"):
        StagedOutput("")


def test_an_output_path_that_is_a_file_is_refused(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("x")
    with pytest.raises(OutputError, match="not a directory"), StagedOutput(tmp_path / "file"):
        pass


@pytest.mark.parametrize("width", [1, 2, 3, 5])
def test_a_polyline_is_drawn_as_its_segments_drawn_one_by_one(width: int) -> None:
    # _draw_path draws a run of path segments in one call: Pillow must draw it as the segments
    from PIL import ImageDraw

    rng = np.random.default_rng(width)
    points = [tuple(p) for p in rng.uniform(-10.0, 90.0, (300, 2)).tolist()]
    points += [points[-1], (points[-1][0] + 0.3, points[-1][1])]  # a repeated and a short step
    one, each = Image.new("RGB", (80, 60)), Image.new("RGB", (80, 60))
    ImageDraw.Draw(one).line(points, fill=PATH_RGB, width=width)
    for a, b in zip(points[:-1], points[1:], strict=True):
        ImageDraw.Draw(each).line([a, b], fill=PATH_RGB, width=width)
    assert np.array_equal(np.asarray(one), np.asarray(each)) and np.asarray(one).any()

"""Writing a fused map: pictures, ROS map_server files, raw grids, map.mcap and a summary.

All files of a run are first written into a staging directory inside ``--out``
and moved into place only once every one of them is complete, so a failed run
leaves no partial output (and the previous run's files, if any, intact).  The
move is journalled (:mod:`sonarmap.io.output_set`): a run killed during it is
completed by the next one, which first also removes what killed runs left.
map.mcap is the one written while fusing (:meth:`StagedOutput.beam_sink`): it
draws every reading, which the fused result does not keep.

Orientation: grid arrays have row 0 at the lowest y (as ``nav_msgs/OccupancyGrid``);
images have row 0 at the top, i.e. north (+y) up, as map_server expects.
"""

from __future__ import annotations

import contextlib
import itertools
import json
import math
import shutil
import tempfile
from collections.abc import Callable, Iterable, Iterator, Mapping
from pathlib import Path
from types import TracebackType
from typing import IO, TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import png
import yaml
from PIL import Image, ImageDraw

from sonarmap.config import config_to_yaml
from sonarmap.decision import Label, label_cells
from sonarmap.errors import OutputError
from sonarmap.io.map_mcap import MapMcapWriter, write_map_mcap
from sonarmap.io.output_set import STAGING_PREFIX, Recovery, commit, journalled, owned
from sonarmap.tiles import STRIP_CELLS

if TYPE_CHECKING:
    from sonarmap.fuse import FuseResult

OUTPUT_FILES = (
    "map.png", "probability.png", "preview.png", "map.pgm", "map.yaml", "grid.npz", "map.mcap",
    "summary.json",
)

# The paper's figures: white empty, grey unknown, black occupied (§6).
LABEL_RGB = {Label.EMPTY: (255, 255, 255), Label.UNKNOWN: (160, 160, 160), Label.OCCUPIED: (0, 0, 0)}
PATH_RGB = (214, 39, 40)
# map_server trinary values as nav2's map_saver writes them.
LABEL_PGM = {Label.EMPTY: 254, Label.UNKNOWN: 205, Label.OCCUPIED: 0}
# map_server reads occ = (255 - v)/255 and labels occupied if occ > occupied_thresh,
# free if occ < free_thresh: 0 -> 1.0, 205 -> 0.196078..., 254 -> 0.0039.  These
# thresholds (ROS 1 map_saver's) load our three values back exactly.
MAP_YAML_OCCUPIED_THRESH = 0.65
MAP_YAML_FREE_THRESH = 0.196


class StagedOutput:
    """Context manager owning ``--out`` for one run; see the module docstring.

    Entering checks that the directory can be created and written, takes its
    lock (another run writing there is an error), completes or removes what
    earlier killed runs left (:attr:`recovery` says what) and checks that no
    earlier output would be overwritten (unless ``overwrite``).  Leaving without
    an exception moves the written files into place; leaving with one closes and
    deletes them.

    >>> with StagedOutput(out_dir) as staged:                     # doctest: +SKIP
    ...     result = fuse(logs, config, beam_sink=staged.beam_sink())
    ...     staged.write(result)
    """

    def __init__(self, out_dir: str | Path, *, overwrite: bool = False,
                 names: tuple[str, ...] = OUTPUT_FILES) -> None:
        if not str(out_dir).strip():  # Path("") would silently mean "."
            raise OutputError("--out is empty: name a directory for the outputs")
        self.out_dir = Path(out_dir)
        self.overwrite = overwrite
        self.names = names
        self.staging: Path | None = None
        self.created: list[Path] = []  # directories this run made, deepest first
        self.written: list[str] = []
        self.recovery = Recovery()
        self.map_mcap: MapMcapWriter | None = None
        self._open = contextlib.ExitStack()  # files written while fusing
        self._lock = contextlib.ExitStack()  # --out's lock, held until the outputs are in place

    def __enter__(self) -> StagedOutput:
        out = self.out_dir
        try:
            if out.exists() and not out.is_dir():
                raise OutputError(f"--out {out}: exists and is not a directory")
            self.created = [d for d in (out, *out.parents) if not d.exists()]
            out.mkdir(parents=True, exist_ok=True)
            self.recovery = self._lock.enter_context(owned(out))
            existing = [name for name in self.names if (out / name).exists()]
            if existing and not self.overwrite:
                raise OutputError(f"--out {out}: would overwrite {', '.join(existing)}; "
                                  f"pass --overwrite to replace them")
            self.staging = Path(tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=out))
        except OSError as err:
            self._lock.close()
            self._remove_created()
            raise OutputError(f"--out {out}: cannot write there: {err.strerror}") from err
        except OutputError:
            self._lock.close()
            self._remove_created()
            raise
        return self

    def _remove_created(self) -> None:
        for directory in self.created:
            try:
                directory.rmdir()  # only if still empty
            except OSError:
                return

    def beam_sink(self) -> MapMcapWriter:
        """map.mcap, opened in the staging directory, as ``fuse``'s ``beam_sink``.

        Pass it to the one ``fuse`` whose result goes to :meth:`write`, which finishes it.
        """
        assert self.staging is not None, "use StagedOutput as a context manager"
        if self.map_mcap is None:
            self.map_mcap = self._open.enter_context(MapMcapWriter(self.staging / "map.mcap"))
        return self.map_mcap

    def write(self, result: FuseResult) -> None:
        """Write every output of ``fuse`` for ``result`` into the staging directory.

        map.mcap is finished if :meth:`beam_sink` opened it; otherwise it is written
        without ``/beams`` (``result`` does not hold the beams).
        """

        def outputs(stage: Path) -> None:
            write_map_png(stage / "map.png", result)
            write_probability_png(stage / "probability.png", result)
            write_preview_png(stage / "preview.png", result)
            write_map_server(stage / "map.pgm", stage / "map.yaml", result)
            write_grid_npz(stage / "grid.npz", result)
            if self.map_mcap is None:
                write_map_mcap(stage / "map.mcap", result)
            else:
                self.map_mcap.finish(result)
            write_summary(stage / "summary.json", result)

        self.write_with(outputs)

    def write_with(self, writer: Callable[[Path], None]) -> None:
        """Let ``writer`` write this run's files (``names``) into the staging directory."""
        assert self.staging is not None, "use StagedOutput as a context manager"
        try:
            writer(self.staging)
        except (OSError, MemoryError) as err:
            raise OutputError(f"--out {self.out_dir}: writing failed: {err!r}") from err
        self.written = list(self.names)

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 trace: TracebackType | None) -> None:
        assert self.staging is not None
        with self._lock:
            try:
                self._open.close()
                if kind is None and self.written:
                    commit(self.out_dir, self.staging, self.written)
            finally:
                if not journalled(self.out_dir):  # a journalled commit is the next run's to finish
                    shutil.rmtree(self.staging, ignore_errors=True)
                if kind is not None:
                    self._remove_created()

    def path_of(self, name: str) -> Path:
        """Where output ``name`` will be once the run completes."""
        return self.out_dir / name


MAX_PNG_PIXELS = 64_000_000
"""Pictures stay below this (about 200 MB of RGB in a file) where a smaller scale can do it: a
large grid gets a smaller scale, down to one pixel a cell (a grid of more cells is drawn at that)."""

PREVIEW_PX = 2048
"""preview.png's longest side is at most this many pixels."""


def png_scale(result: FuseResult) -> int:
    """``output.png_scale``, reduced where the picture would exceed :data:`MAX_PNG_PIXELS`."""
    cells = result.grid.width * result.grid.height
    return max(1, min(result.config.output.png_scale, math.isqrt(MAX_PNG_PIXELS // cells)))


def _lookup(values: Mapping[Label, int | tuple[int, int, int]]) -> npt.NDArray[np.uint8]:
    """A table from label + 1 (0, 1 or 101) to its pixel value."""
    table = np.zeros((int(Label.OCCUPIED) + 2, *np.shape(next(iter(values.values())))), dtype=np.uint8)
    for label, value in values.items():
        table[int(label) + 1] = value
    return table


LABEL_RGB_TABLE = _lookup(LABEL_RGB)
LABEL_PGM_TABLE = _lookup(LABEL_PGM)


def _pixels(cells: npt.NDArray[np.uint8], scale: int) -> npt.NDArray[np.uint8]:
    """Grid rows (row 0 = lowest y) to image rows (row 0 = top), each cell ``scale`` px a side."""
    # widened first, then each widened row copied whole (the other order copies cell by cell twice)
    return cells[::-1].repeat(scale, axis=1).repeat(scale, axis=0)


def _label_pixels(result: FuseResult, lo: int, hi: int, table: npt.NDArray[np.uint8],
                  scale: int = 1) -> npt.NDArray[np.uint8]:
    labels = result.labels(lo, hi).astype(np.intp) + 1
    return _pixels(table[labels], scale)


def map_strips(result: FuseResult, rows: int | None = None) -> Iterator[Image.Image]:
    """The labelled map as in the paper's figures, with the robot's path: strips of
    :meth:`FuseResult.strips` (``rows`` grid rows each), from the top of the picture down."""
    scale, top = png_scale(result), 0
    # Pillow draws a figure cut by the picture's edge a little differently from a whole one, so
    # the path is drawn on the strip grown by more than a figure's reach, then cut to it
    margin = 2 * max(1, scale // 2) + 2
    for lo, hi in result.strips(rows):
        image = Image.fromarray(_label_pixels(result, lo, hi, LABEL_RGB_TABLE, scale), mode="RGB")
        if result.config.output.draw_path:
            canvas = Image.new("RGB", (image.width, image.height + 2 * margin))
            canvas.paste(image, (0, margin))
            _draw_path(canvas, result, scale, top - margin)
            image = canvas.crop((0, margin, image.width, margin + image.height))
        top += image.height
        yield image


def map_image(result: FuseResult) -> Image.Image:
    """The whole labelled map in one picture (:func:`map_strips`), for sheets and doors.png."""
    scale = png_scale(result)
    image = Image.new("RGB", (result.grid.width * scale, result.grid.height * scale))
    top = 0
    for strip in map_strips(result):
        image.paste(strip, (0, top))
        top += strip.height
    return image


def write_png_rows(path: Path, width: int, height: int, strips: Iterable[npt.NDArray[np.uint8]]) -> None:
    """A PNG of 8-bit grey (strips of shape (rows, width)) or RGB ((rows, width, 3)) pixels,
    written as the strips come (pypng streams rows into zlib): no whole picture in memory."""
    strips = iter(strips)
    first = next(strips)
    writer = png.Writer(width, height, greyscale=first.ndim == 2, bitdepth=8)
    with open(path, "wb") as handle:
        writer.write(handle, (row.tobytes() for strip in itertools.chain([first], strips)
                              for row in strip))


def write_map_png(path: Path, result: FuseResult) -> None:
    """map.png: :func:`map_strips`, streamed."""
    scale = png_scale(result)
    write_png_rows(path, result.grid.width * scale, result.grid.height * scale,
                   (np.asarray(strip) for strip in map_strips(result)))


def write_panels_png(path: Path | IO[bytes], panels: list[tuple[str, Image.Image]]) -> None:
    """Pictures side by side, each with its caption above it, like the paper's Figs. 7-8."""
    caption_px, gap_px = 16, 8
    width = sum(image.width for _, image in panels) + gap_px * (len(panels) + 1)
    height = max(image.height for _, image in panels) + caption_px + 2 * gap_px
    sheet = Image.new("RGB", (width, height), (255, 255, 255))
    draw = ImageDraw.Draw(sheet)
    x = gap_px
    for caption, image in panels:
        draw.text((x, gap_px // 2), caption, fill=(0, 0, 0))
        sheet.paste(image, (x, gap_px + caption_px))
        x += image.width + gap_px
    sheet.save(path, format="PNG")


def _draw_path(image: Image.Image, result: FuseResult, scale: int, top_px: int = 0) -> None:
    """The robot's path on ``image``, a strip of the picture whose top row is row ``top_px``:
    the segments and points that reach the strip, drawn exactly as on the whole picture."""
    grid = result.grid
    draw = ImageDraw.Draw(image)
    radius, width = max(1, scale // 2), max(1, scale // 2)
    low, high = -radius - width, image.height + radius + width  # what can reach the strip
    for path in result.path_m:
        px = (path[:, 0] - grid.origin_x_m) / grid.resolution_m * scale
        py = (grid.height - (path[:, 1] - grid.origin_y_m) / grid.resolution_m) * scale - top_px
        if len(px) > 1:
            near = np.flatnonzero((np.minimum(py[:-1], py[1:]) <= high)
                                  & (np.maximum(py[:-1], py[1:]) >= low))
            # a run of segments as one polyline: Pillow draws it segment by segment, each as a line
            # of its own (tests/test_export.py checks), in one call rather than one a segment
            for run in np.split(near, np.flatnonzero(np.diff(near) != 1) + 1):
                if run.size:
                    ends = slice(int(run[0]), int(run[-1]) + 2)
                    draw.line(list(zip(px[ends].tolist(), py[ends].tolist(), strict=True)), fill=PATH_RGB,
                              width=width)
        inside = (low <= py) & (py <= high)
        for x, y in zip(px[inside].tolist(), py[inside].tolist(), strict=True):
            draw.ellipse((x - radius, y - radius, x + radius, y + radius), fill=PATH_RGB)


def write_probability_png(path: Path, result: FuseResult) -> None:
    """The occupancy values as grey: black = surely occupied, white = surely empty; streamed."""
    scale = png_scale(result)
    strips = (_pixels(np.rint(255.0 * (1.0 - result.occupancy(lo, hi))).astype(np.uint8), scale)
              for lo, hi in result.strips())
    write_png_rows(path, result.grid.width * scale, result.grid.height * scale, strips)


def preview_factor(result: FuseResult) -> int:
    """Cells on a side of the block that one preview.png pixel stands for."""
    return max(1, -(-max(result.grid.width, result.grid.height) // PREVIEW_PX))


def preview_labels(labels: npt.NDArray[np.int8], factor: int) -> npt.NDArray[np.int8]:
    """One label per ``factor`` x ``factor`` block (partial blocks at the edges count the cells
    they have): occupied if any cell is, so that a wall one cell thick stays a wall; else
    empty where empty cells outnumber unknown ones, else unknown."""
    rows, cols = -(-labels.shape[0] // factor), -(-labels.shape[1] // factor)
    padded = np.full((rows * factor, cols * factor), 1, dtype=np.int8)  # 1: no cell
    padded[:labels.shape[0], :labels.shape[1]] = labels
    blocks = padded.reshape(rows, factor, cols, factor)
    occupied = np.any(blocks == Label.OCCUPIED, axis=(1, 3))
    empty = np.count_nonzero(blocks == Label.EMPTY, axis=(1, 3))
    unknown = np.count_nonzero(blocks == Label.UNKNOWN, axis=(1, 3))
    return np.where(occupied, Label.OCCUPIED,
                    np.where(empty > unknown, Label.EMPTY, Label.UNKNOWN)).astype(np.int8)


def write_preview_png(path: Path, result: FuseResult) -> None:
    """preview.png: the labels (:data:`LABEL_RGB`, no path), a pixel per block of
    :func:`preview_factor` cells (:func:`preview_labels`), at most :data:`PREVIEW_PX` a side."""
    factor = preview_factor(result)
    rows = factor * max(1, (STRIP_CELLS // result.grid.width) // factor)
    strips = (LABEL_RGB_TABLE[preview_labels(result.labels(lo, hi)[::-1], factor).astype(np.intp) + 1]
              for lo, hi in result.strips(rows))
    write_png_rows(path, -(-result.grid.width // factor), -(-result.grid.height // factor), strips)


def write_map_server(pgm_path: Path, yaml_path: Path, result: FuseResult) -> None:
    """map.pgm + map.yaml in ROS map_server's trinary format (loads as is in nav2).

    The PGM (binary, "P5") is written strip by strip from the top row down."""
    with open(pgm_path, "wb") as handle:
        handle.write(b"P5\n%d %d\n255\n" % (result.grid.width, result.grid.height))
        for lo, hi in result.strips():
            handle.write(_label_pixels(result, lo, hi, LABEL_PGM_TABLE).tobytes())
    meta = {
        "image": pgm_path.name,
        "mode": "trinary",
        "resolution": result.grid.resolution_m,
        "origin": [result.grid.origin_x_m, result.grid.origin_y_m, 0.0],
        "negate": 0,
        "occupied_thresh": MAP_YAML_OCCUPIED_THRESH,
        "free_thresh": MAP_YAML_FREE_THRESH,
    }
    yaml_path.write_text(yaml.safe_dump(meta, sort_keys=False), encoding="utf-8")


def write_grid_npz(path: Path, result: FuseResult) -> None:
    """Raw grids (float32), labels (int8: -1/0/100), geometry and the effective config.

    The file holds whole arrays, so they are built here (the layers from the tiles, the
    occupancy and labels strip by strip, with no float64 copy of the grid)."""
    occupancy = np.empty(result.grid.shape, dtype=np.float32)
    labels = np.empty(result.grid.shape, dtype=np.int8)
    for lo, hi in result.strips():
        strip = result.occupancy(lo, hi)
        occupancy[lo:hi], labels[lo:hi] = strip, label_cells(strip, result.config.decision)
    dense = result.state.dense()
    layers = {name: dense[k] for k, name in enumerate(result.layers)}
    with open(path, "wb") as handle:
        np.savez_compressed(
            handle,
            occupancy=occupancy,
            labels=labels,
            resolution_m=np.float64(result.grid.resolution_m),
            origin_m=np.array([result.grid.origin_x_m, result.grid.origin_y_m]),
            config_yaml=np.array(config_to_yaml(result.config)),
            **layers,
        )


def write_summary(path: Path, result: FuseResult) -> None:
    """Counts, grid size and timings of the run, as JSON."""
    path.write_text(json.dumps(result.summary, indent=2) + "\n", encoding="utf-8")

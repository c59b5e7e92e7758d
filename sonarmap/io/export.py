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
import json
import math
import shutil
import tempfile
from collections.abc import Callable
from pathlib import Path
from types import TracebackType
from typing import IO, TYPE_CHECKING

import numpy as np
import numpy.typing as npt
import yaml
from PIL import Image, ImageDraw

from sonarmap.config import config_to_yaml
from sonarmap.decision import Label
from sonarmap.errors import OutputError
from sonarmap.io.map_mcap import MapMcapWriter, write_map_mcap
from sonarmap.io.output_set import STAGING_PREFIX, Recovery, commit, journalled, owned

if TYPE_CHECKING:
    from sonarmap.fuse import FuseResult

OUTPUT_FILES = (
    "map.png", "probability.png", "map.pgm", "map.yaml", "grid.npz", "map.mcap", "summary.json"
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


def _north_up(cells: npt.NDArray[np.generic]) -> npt.NDArray[np.generic]:
    """Grid rows (row 0 = lowest y) to image rows (row 0 = top)."""
    return np.ascontiguousarray(cells[::-1])


MAX_PNG_PIXELS = 64_000_000
"""Pictures stay below this (about 200 MB of RGB in memory): a large grid gets a smaller scale."""


def png_scale(result: FuseResult) -> int:
    """``output.png_scale``, reduced where the picture would exceed :data:`MAX_PNG_PIXELS`."""
    cells = result.grid.width * result.grid.height
    return max(1, min(result.config.output.png_scale, math.isqrt(MAX_PNG_PIXELS // cells)))


def _scaled(image: Image.Image, scale: int) -> Image.Image:
    if scale == 1:
        return image
    return image.resize((image.width * scale, image.height * scale), Image.Resampling.NEAREST)


def map_image(result: FuseResult) -> Image.Image:
    """The labelled map, as in the paper's figures, with the robot's path."""
    rgb = np.zeros((*result.labels.shape, 3), dtype=np.uint8)
    for label, colour in LABEL_RGB.items():
        rgb[result.labels == label] = colour
    scale = png_scale(result)
    image = _scaled(Image.fromarray(_north_up(rgb), mode="RGB"), scale)
    if result.config.output.draw_path:
        _draw_path(image, result, scale)
    return image


def write_map_png(path: Path, result: FuseResult) -> None:
    """map.png: :func:`map_image`."""
    map_image(result).save(path, format="PNG")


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


def _draw_path(image: Image.Image, result: FuseResult, scale: int) -> None:
    grid = result.grid
    draw = ImageDraw.Draw(image)
    radius = max(1, scale // 2)
    for path in result.path_m:
        px = (path[:, 0] - grid.origin_x_m) / grid.resolution_m * scale
        py = (grid.height - (path[:, 1] - grid.origin_y_m) / grid.resolution_m) * scale
        points = list(zip(px.tolist(), py.tolist(), strict=True))
        if len(points) > 1:
            draw.line(points, fill=PATH_RGB, width=max(1, scale // 2))
        for x, y in points:
            draw.ellipse((x - radius, y - radius, x + radius, y + radius), fill=PATH_RGB)


def write_probability_png(path: Path, result: FuseResult) -> None:
    """The occupancy values as grey: black = surely occupied, white = surely empty."""
    grey = np.rint(255.0 * (1.0 - result.occupancy)).astype(np.uint8)
    image = Image.fromarray(_north_up(grey), mode="L")
    _scaled(image, png_scale(result)).save(path, format="PNG")


def write_map_server(pgm_path: Path, yaml_path: Path, result: FuseResult) -> None:
    """map.pgm + map.yaml in ROS map_server's trinary format (loads as is in nav2)."""
    pixels = np.zeros(result.labels.shape, dtype=np.uint8)
    for label, value in LABEL_PGM.items():
        pixels[result.labels == label] = value
    Image.fromarray(_north_up(pixels), mode="L").save(pgm_path, format="PPM")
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
    """Raw grids (float32), labels (int8: -1/0/100), geometry and the effective config."""
    layers = {name: result.state[k] for k, name in enumerate(result.layers)}
    with open(path, "wb") as handle:
        np.savez_compressed(
            handle,
            occupancy=result.occupancy.astype(np.float32),
            labels=result.labels,
            resolution_m=np.float64(result.grid.resolution_m),
            origin_m=np.array([result.grid.origin_x_m, result.grid.origin_y_m]),
            config_yaml=np.array(config_to_yaml(result.config)),
            **layers,
        )


def write_summary(path: Path, result: FuseResult) -> None:
    """Counts, grid size and timings of the run, as JSON."""
    path.write_text(json.dumps(result.summary, indent=2) + "\n", encoding="utf-8")

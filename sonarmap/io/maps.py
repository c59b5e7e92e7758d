"""Reading back what sonarmap wrote: a fused map's grid.npz and a simulation's truth.npz."""

from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import numpy.typing as npt

from sonarmap.errors import InputError
from sonarmap.score import Raster


def _load(path: Path, keys: tuple[str, ...]) -> dict[str, npt.NDArray[np.generic]]:
    try:
        with np.load(path, allow_pickle=False) as npz:
            missing = [key for key in keys if key not in npz.files]
            if missing:
                raise InputError(f"{path}: lacks {', '.join(missing)}; is it a sonarmap file?")
            return {key: npz[key] for key in keys}
    except FileNotFoundError as err:
        raise InputError(f"{path}: no such file") from err
    except (OSError, ValueError, zipfile.BadZipFile) as err:
        raise InputError(f"{path}: not a readable .npz file: {err}") from err


def read_fused_map(map_dir: str | Path) -> tuple[Raster, npt.NDArray[np.float64]]:
    """The labels and the occupancy of ``map_dir/grid.npz`` (written by ``sonarmap fuse``)."""
    data = _load(Path(map_dir) / "grid.npz", ("labels", "occupancy", "resolution_m", "origin_m"))
    x0, y0 = (float(v) for v in data["origin_m"])
    labels = Raster(data["labels"], float(data["resolution_m"]), x0, y0)
    return labels, data["occupancy"].astype(np.float64)


def read_truth(path: str | Path) -> Raster:
    """The labels of a truth.npz (``sonarmap simulate --truth``): a file, or the directory holding it."""
    path = Path(path)
    if path.is_dir():
        path = path / "truth.npz"
    data = _load(path, ("labels", "resolution_m", "origin_m"))
    x0, y0 = (float(v) for v in data["origin_m"])
    return Raster(data["labels"], float(data["resolution_m"]), x0, y0)

"""Reading back what sonarmap wrote: a fused map's grid.npz and a simulation's truth.npz."""

from __future__ import annotations

import math
import zipfile
import zlib
from pathlib import Path

import numpy as np
import numpy.typing as npt

from sonarmap.errors import InputError
from sonarmap.io.output_set import recover_for_reading
from sonarmap.score import Raster


def _load(path: Path, keys: tuple[str, ...], optional: tuple[str, ...] = ()
          ) -> dict[str, npt.NDArray[np.generic]]:
    """The arrays ``keys`` (all required) and those of ``optional`` that the file has."""
    try:
        _check_declared_sizes(path)
        with np.load(path, allow_pickle=False) as npz:
            missing = [key for key in keys if key not in npz.files]
            if missing:
                raise InputError(f"{path}: lacks {', '.join(missing)}; is it a sonarmap file?")
            return {key: npz[key] for key in (*keys, *optional) if key in npz.files}
    except FileNotFoundError as err:
        raise InputError(f"{path}: no such file") from err
    except (OSError, ValueError, EOFError, RuntimeError, zipfile.BadZipFile, zlib.error,
            NotImplementedError) as err:  # RuntimeError: zipfile's "encrypted" member
        raise InputError(f"{path}: not a readable .npz file: {err or type(err).__name__}") from err


def _check_declared_sizes(path: Path) -> None:
    """Refuse an array whose .npy header declares more bytes than its member holds.

    ``numpy.load`` allocates the declared shape before reading the data, so a
    damaged header declaring 2**40 cells would ask for a terabyte.
    """
    with zipfile.ZipFile(path) as archive:
        for member in archive.infolist():
            if not member.filename.endswith(".npy"):
                continue
            with archive.open(member) as handle:
                version = np.lib.format.read_magic(handle)
                read_header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                               else np.lib.format.read_array_header_2_0)
                shape, _, dtype = read_header(handle)
            declared = math.prod(shape) * dtype.itemsize
            if declared > member.file_size:
                raise InputError(f"{path}: {member.filename} declares shape {shape} of {dtype} "
                                 f"({declared:,} bytes) but holds {member.file_size:,} bytes")


def _raster(path: Path, data: dict[str, npt.NDArray[np.generic]], values: set[int]) -> Raster:
    """The labels of ``data`` as a :class:`Raster`, checked: 2-D, known values, sane geometry."""
    labels, origin, resolution = data["labels"], data["origin_m"], data["resolution_m"]
    if labels.ndim != 2 or labels.size == 0 or not np.issubdtype(labels.dtype, np.integer):
        raise InputError(f"{path}: labels must be a non-empty 2-D integer grid; got shape "
                         f"{labels.shape}, {labels.dtype}")
    unknown = sorted(set(np.unique(labels).tolist()) - values)
    if unknown:
        raise InputError(f"{path}: labels hold {unknown[:5]}, not among {sorted(values)}; "
                         f"is it the right kind of file?")
    if origin.shape != (2,) or not np.all(np.isfinite(origin)) or np.max(np.abs(origin)) > 1e9:
        raise InputError(f"{path}: origin_m must be two finite coordinates; got {origin.tolist()}")
    if resolution.shape != () or not (0 < float(resolution) < 1e6):
        raise InputError(f"{path}: resolution_m must be one positive number; got "
                         f"{resolution.tolist()}")
    return Raster(labels, float(resolution), float(origin[0]), float(origin[1]))


def read_fused_map(map_dir: str | Path) -> tuple[Raster, npt.NDArray[np.float64]]:
    """The labels and the occupancy of ``map_dir/grid.npz`` (written by ``sonarmap fuse``).

    A replacement of ``map_dir``'s outputs that a killed run left half done is
    completed first (:func:`~sonarmap.io.output_set.recover_for_reading`), so the
    map read is always one run's.
    """
    recover_for_reading(map_dir)
    path = Path(map_dir) / "grid.npz"
    data = _load(path, ("labels", "occupancy", "resolution_m", "origin_m"))
    labels = _raster(path, data, {-1, 0, 100})
    occupancy = data["occupancy"]
    if occupancy.shape != labels.cells.shape or not np.issubdtype(occupancy.dtype, np.floating):
        raise InputError(f"{path}: occupancy must be a float grid the shape of labels "
                         f"{labels.cells.shape}; got {occupancy.shape}")
    return labels, occupancy.astype(np.float64)


def read_truth(path: str | Path) -> tuple[Raster, Raster | None]:
    """The labels of a truth.npz (``sonarmap simulate --truth``), and its visibility mask if any.

    ``path`` is the file or the directory holding it.
    """
    path = Path(path)
    if path.is_dir():
        path = path / "truth.npz"
    data = _load(path, ("labels", "labels_meaning", "resolution_m", "origin_m"), ("visible",))
    labels = _raster(path, data, {0, 1, 2})
    visible = data.get("visible")
    if visible is None:
        return labels, None
    if visible.shape != labels.cells.shape or visible.dtype != np.bool_:
        raise InputError(f"{path}: visible must be a boolean grid the shape of labels")
    return labels, Raster(visible, labels.resolution_m, labels.origin_x_m, labels.origin_y_m)

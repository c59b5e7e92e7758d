"""A grid's cell state in square tiles, allocated when a beam first reaches them.

The grid of :mod:`sonarmap.grid` is a bounding box; a robot observes only part of
it (a corridor, a few rooms, two sites far apart).  :class:`TiledState` holds the
state of :mod:`sonarmap.integrators` for the tiles the beams reached and nothing
for the others, which are at the integrator's initial value, so its memory grows
with the area observed, not with the box.

Tiles are :data:`TILE` = 64 cells a side (a power of two, so the kernel finds a
cell's tile with a shift).  Why 64: a tile of one layer is 16 KiB, so copying one
in or out stays in the processor's L1/L2 cache, and a map's allocated area
exceeds the observed one by less than one tile around its edge, 3.2 m at 0.05 m
cells, less than one sonar's reach; at 0.02 m cells a 7 m beam covers a few dozen
tiles, so the per-tile bookkeeping (a dict entry, a copy) stays small against the
kernel's per-cell work.  128 would quadruple that edge waste for a negligible gain.

The kernel works on a dense *window* (:meth:`TiledState.window`) and the tiles it
touched go back with :meth:`TiledState.store`; :meth:`TiledState.rows` gives any
band of rows dense, for outputs written strip by strip.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import numpy.typing as npt

from sonarmap.config import IntegratorName
from sonarmap.integrators import INTEGRATORS, State

TILE_SHIFT = 6
TILE = 1 << TILE_SHIFT
"""Cells on a tile's side."""

STRIP_CELLS = 1 << 18
"""About how many cells a strip of rows that outputs take at a time holds (2 MiB of float64)."""

TileBox = tuple[int, int, int, int]
"""Tiles (first row, last row + 1, first column, last column + 1): a window's extent."""


class TiledState:
    """The state of a ``height`` x ``width`` grid with ``len(initial)`` layers, in tiles."""

    def __init__(self, initial: tuple[float, ...], height: int, width: int,
                 tile_shift: int = TILE_SHIFT) -> None:
        self.initial = np.array(initial, dtype=np.float32)
        self.height, self.width = height, width
        self.tile_shift = tile_shift
        self.tile = 1 << tile_shift
        self.tile_rows = -(-height // self.tile)
        self.tile_cols = -(-width // self.tile)
        # tile row -> tile column -> (layers, tile, tile): by row, so that a band of rows
        # finds its tiles without looking at the others
        self._tiles: dict[int, dict[int, State]] = {}

    @property
    def shape(self) -> tuple[int, int, int]:
        """(layers, height, width) of the whole state, as the dense array it stands for."""
        return len(self.initial), self.height, self.width

    def __len__(self) -> int:
        """The number of tiles allocated."""
        return sum(len(row) for row in self._tiles.values())

    @property
    def allocated_cells(self) -> int:
        """Cells held in memory (a multiple of a tile's)."""
        return len(self) * self.tile * self.tile

    def tiles(self) -> Iterator[tuple[int, int, State]]:
        """(tile row, tile column, its state) of every allocated tile, by row then column."""
        for tj in sorted(self._tiles):
            row = self._tiles[tj]
            for ti in sorted(row):
                yield tj, ti, row[ti]

    def _fresh(self, rows: int, cols: int) -> State:
        cells = np.empty((self.initial.size, rows, cols), dtype=np.float32)
        cells[...] = self.initial[:, np.newaxis, np.newaxis]
        return cells

    def window(self, box: TileBox) -> State:
        """The cells of tiles ``box`` as one dense (layers, rows, columns) array, a copy."""
        tj0, tj1, ti0, ti1 = box
        t = self.tile
        cells = self._fresh((tj1 - tj0) * t, (ti1 - ti0) * t)
        for tj in range(tj0, tj1):
            row = self._tiles.get(tj, {})
            for ti in range(ti0, ti1):
                if ti in row:
                    cells[:, (tj - tj0) * t:(tj - tj0 + 1) * t, (ti - ti0) * t:(ti - ti0 + 1) * t] = row[ti]
        return cells

    def store(self, cells: State, box: TileBox, touched: npt.NDArray[np.uint8]) -> None:
        """Keep the tiles of window ``cells`` (from :meth:`window` of ``box``) that ``touched``
        (one flag per tile of the whole grid, all inside ``box``) marks; allocates new ones."""
        tj0, _, ti0, _ = box
        t = self.tile
        for tj, ti in zip(*np.nonzero(touched), strict=True):
            tj, ti = int(tj), int(ti)
            self._tiles.setdefault(tj, {})[ti] = cells[
                :, (tj - tj0) * t:(tj - tj0 + 1) * t, (ti - ti0) * t:(ti - ti0 + 1) * t].copy()

    def rows(self, lo: int, hi: int) -> State:
        """Rows lo <= j < hi of the state, dense: (layers, hi - lo, width)."""
        t = self.tile
        cells = self._fresh(hi - lo, self.width)
        for tj in range(lo >> self.tile_shift, -(-hi // t)):
            top, bottom = max(lo, tj * t), min(hi, (tj + 1) * t)
            for ti, tile in self._tiles.get(tj, {}).items():
                right = min(self.width, (ti + 1) * t)
                cells[:, top - lo:bottom - lo, ti * t:right] = tile[:, top - tj * t:bottom - tj * t,
                                                                    :right - ti * t]
        return cells

    def _like(self) -> TiledState:
        """A state of the same grid and layers, with no tiles."""
        return TiledState(tuple(self.initial.tolist()), self.height, self.width, self.tile_shift)

    def copy(self) -> TiledState:
        """An independent copy (its tiles copied too)."""
        twin = self._like()
        twin._tiles = {tj: {ti: tile.copy() for ti, tile in row.items()}
                       for tj, row in self._tiles.items()}
        return twin

    def band(self, lo: int, hi: int) -> TiledState:
        """A state holding rows lo <= j < hi of this one only (see :meth:`adopt_rows`)."""
        own = self._like()
        own.adopt_rows(self, lo, hi)
        return own

    def adopt_rows(self, other: TiledState, lo: int, hi: int) -> None:
        """Take rows lo <= j < hi from ``other`` (same grid) wherever ``other`` has a tile.

        How the bands of rows fused apart (:mod:`sonarmap.cluster`) are put together:
        a tile a band boundary crosses is taken from each band for its own rows.
        """
        t = self.tile
        for tj in range(lo >> self.tile_shift, -(-hi // t)):
            top, bottom = max(lo, tj * t) - tj * t, min(hi, (tj + 1) * t) - tj * t
            for ti, tile in other._tiles.get(tj, {}).items():
                row = self._tiles.setdefault(tj, {})
                if ti not in row:
                    row[ti] = self._fresh(t, t)
                row[ti][:, top:bottom] = tile[:, top:bottom]

    def dense(self) -> State:
        """The whole state as one (layers, height, width) array: for consumers that need it."""
        return self.rows(0, self.height)


def unknown_state(method: IntegratorName, height: int, width: int) -> TiledState:
    """A ``height`` x ``width`` grid's state under integration ``method``, every cell unknown."""
    return TiledState(INTEGRATORS[method].initial, height, width)


__all__ = ["STRIP_CELLS", "TILE", "TILE_SHIFT", "TileBox", "TiledState", "unknown_state"]

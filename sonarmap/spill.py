"""Arrays kept from one fusion of the logs for the next, off the heap.

A :class:`Spill` writes float64 arrays one after another to an unnamed temporary file
(``TMPDIR``, removed when closed) and gives them back in the same order, so that what a
fusion keeps of every chunk for the next (:func:`sonarmap.fuse.fuse_sources`) costs disk,
8 bytes a value, not memory that grows with the logs.
"""

from __future__ import annotations

import tempfile
from collections.abc import Iterator
from types import TracebackType
from typing import IO

import numpy as np
import numpy.typing as npt

from sonarmap.errors import OutputError

FloatArray = npt.NDArray[np.float64]


class Spill:
    """float64 arrays written in turn and read back in the same order (a context manager)."""

    def __init__(self) -> None:
        self._file: IO[bytes] = tempfile.TemporaryFile()  # noqa: SIM115 (closed by close)
        self._sizes: list[int] = []

    def __len__(self) -> int:
        return len(self._sizes)

    def append(self, values: FloatArray) -> None:
        """Keep ``values`` (a copy, on disk)."""
        data = np.ascontiguousarray(values, dtype=np.float64)
        try:
            self._file.write(data.tobytes())
        except OSError as err:
            raise OutputError(f"{tempfile.gettempdir()}: cannot keep a fusion's safety radii for "
                              f"the next one in a temporary file there: {err.strerror or err}; "
                              f"set TMPDIR to a directory with room") from err
        self._sizes.append(data.size)

    def __iter__(self) -> Iterator[FloatArray]:
        """The arrays appended, in order (each read when it is reached)."""
        self._file.seek(0)
        for size in self._sizes:
            buffer = bytearray(8 * size)
            if self._file.readinto(buffer) != len(buffer):  # type: ignore[attr-defined]
                raise OutputError(f"{tempfile.gettempdir()}: a temporary file was cut short "
                                  f"while sonarmap read it back")
            yield np.frombuffer(buffer, dtype=np.float64)

    def close(self) -> None:
        self._file.close()

    def __enter__(self) -> Spill:
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 trace: TracebackType | None) -> None:
        self.close()

"""Arrays kept between fusions in a temporary file come back as they went in, in order."""

from __future__ import annotations

import numpy as np
import pytest

from sonarmap.errors import OutputError
from sonarmap.spill import Spill


def test_arrays_come_back_in_order_bit_for_bit_and_can_be_read_again() -> None:
    rng = np.random.default_rng(1)
    parts = [rng.normal(size=n) for n in (5, 0, 1000, 3)] + [np.array([np.inf, -0.0, np.nan])]
    with Spill() as spill:
        for part in parts:
            spill.append(part)
        assert len(spill) == len(parts)
        for _ in range(2):
            got = list(spill)
            assert [g.tobytes() for g in got] == [p.tobytes() for p in parts]
        got[2][0] = 1.0  # each a writable array of its own


def test_a_full_disk_is_an_output_error_that_names_tmpdir(monkeypatch: pytest.MonkeyPatch) -> None:
    with Spill() as spill:
        def full(data: bytes) -> int:
            raise OSError(28, "No space left on device")

        monkeypatch.setattr(spill._file, "write", full)
        with pytest.raises(OutputError, match="TMPDIR"):
            spill.append(np.zeros(3))

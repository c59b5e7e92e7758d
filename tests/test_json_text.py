"""JSON text built with numpy: the very bytes ``json`` writes, number by number."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sonarmap.io import json_text


def texts(field: np.ndarray) -> list[str]:
    return [bytes(row[row != json_text.PAD]).decode() for row in field.reshape(-1, field.shape[-1])]


@pytest.mark.parametrize("scale", [1e-3, 1.0, 30.0, 1e4, 9e8])
def test_decimals_are_written_as_repr_writes_them(scale: float) -> None:
    rng = np.random.default_rng(3)
    values = np.round(np.r_[rng.uniform(-scale, scale, 20_000), -0.0, 0.0, -0.0004, 0.001, 2.5],
                      3)
    assert texts(json_text.decimal_field(values, 3)) == [repr(v) for v in values.tolist()]
    grid = values[:20_000].reshape(100, 200)  # any shape
    assert texts(json_text.decimal_field(grid, 3)) == [repr(v) for v in grid.ravel().tolist()]


def test_integers_are_written_as_json_writes_them() -> None:
    values = np.array([0, 1, 9, 10, 999, 1000, 1001, 100_000, 123_456_789, 9_999_999_999])
    assert texts(json_text.integer_field(values)) == [json.dumps(v) for v in values.tolist()]


def test_rows_join_fields_and_drop_the_padding() -> None:
    rows = json_text.Rows(3, 4)  # grows past its first width
    rows.add(json_text.constant_field('{"a":'))
    rows.add(json_text.integer_field(np.array([5, 50, 500])))
    rows.add(json_text.constant_field(',"c":'))
    rows.add(json_text.choice_field(("true", "false"), np.array([0, 1, 0])))
    rows.add(json_text.constant_field("}"))
    text, ends = rows.texts()
    parts = [text[a:b].decode() for a, b in zip([0, *ends[:-1]], ends, strict=True)]
    assert [json.loads(p) for p in parts] == [{"a": 5, "c": True}, {"a": 50, "c": False},
                                             {"a": 500, "c": True}]


def test_fits_refuses_non_finite_and_huge_values() -> None:
    assert json_text.fits(np.array([1.0, -2.0]), 10.0)
    assert not json_text.fits(np.array([1.0, np.nan]), 10.0)
    assert not json_text.fits(np.array([np.inf]), 10.0)
    assert not json_text.fits(np.array([11.0]), 10.0)

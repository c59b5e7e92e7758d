"""JSON text of records built in one compiled loop: the very bytes ``json`` writes, number by number."""

from __future__ import annotations

import json

import numpy as np
import pytest

from sonarmap.io import json_text


def split(text: memoryview, ends: np.ndarray) -> list[str]:
    return [bytes(text[a:b]).decode() for a, b in zip([0, *ends[:-1].tolist()], ends.tolist(), strict=True)]


@pytest.mark.parametrize("scale", [1e-3, 1.0, 30.0, 1e4, 9e8])
def test_decimals_are_written_as_repr_writes_them(scale: float) -> None:
    rng = np.random.default_rng(3)
    values = np.round(np.r_[rng.uniform(-scale, scale, 20_000), -0.0, 0.0, -0.0004, 0.001, 2.5],
                      3)
    text, ends = json_text.records(["", ""], ["v"], integers={}, decimals={"v": values}, choices={},
                                   places=3)
    assert split(text, ends) == [repr(v) for v in values.tolist()]


def test_integers_are_written_as_json_writes_them() -> None:
    values = np.array([0, 1, 9, 10, 999, 1000, 1001, 100_000, 123_456_789, 9_999_999_999])
    text, ends = json_text.records(["", ""], ["n"], integers={"n": values}, decimals={}, choices={},
                                   places=3)
    assert split(text, ends) == [json.dumps(v) for v in values.tolist()]


def test_records_fill_the_holes_of_their_template_in_order() -> None:
    text, ends = json_text.records(
        ['{"a":', ',"b":', ',"c":', ',"a2":', "}"], ["a", "b", "c", "a"],
        integers={"a": np.array([5, 50, 500])}, decimals={"b": np.array([0.5, -1.25, 3.0])},
        choices={"c": (("true", "false"), np.array([0, 1, 0]))}, places=2)
    assert [json.loads(p) for p in split(text, ends)] == [
        {"a": 5, "b": 0.5, "c": True, "a2": 5}, {"a": 50, "b": -1.25, "c": False, "a2": 50},
        {"a": 500, "b": 3.0, "c": True, "a2": 500}]
    assert bytes(text).decode() == ('{"a":5,"b":0.5,"c":true,"a2":5}{"a":50,"b":-1.25,"c":false,"a2":50}'
                             '{"a":500,"b":3.0,"c":true,"a2":500}')


def test_fits_refuses_non_finite_and_huge_values() -> None:
    assert json_text.fits(np.array([1.0, -2.0]), 10.0)
    assert not json_text.fits(np.array([1.0, np.nan]), 10.0)
    assert not json_text.fits(np.array([np.inf]), 10.0)
    assert not json_text.fits(np.array([11.0]), 10.0)


def test_groups_of_records_are_written_between_a_head_and_a_tail() -> None:
    values = np.array([1, 2, 3, 4, 5, 6])
    text, ends = json_text.records(["{\"n\":", "}"], ["n"], integers={"n": values}, decimals={},
                                   choices={}, places=3, groups=np.array([1, 4, 6]), head="[",
                                   separator=",", tail="]")
    assert split(text, ends) == [json.dumps(group, separators=(",", ":")) for group in
                                 ([{"n": 1}], [{"n": 2}, {"n": 3}, {"n": 4}], [{"n": 5}, {"n": 6}])]


@pytest.mark.parametrize("groups", [[0], [0, 2], [1, 1, 3], [3, 3], [0, 0, 3, 3]])
def test_an_empty_group_is_its_head_and_tail(groups: list[int]) -> None:
    # groups are only ascending: an empty one (no records at all, or two equal ends) is written as
    # head + tail like any other, and every group's end is given
    values = np.arange(groups[-1], dtype=np.int64)
    text, ends = json_text.records(["{\"n\":", "}"], ["n"], integers={"n": values}, decimals={},
                                   choices={}, places=3, groups=np.array(groups), head="[",
                                   separator=",", tail="]")
    starts = [0, *groups[:-1]]
    assert split(text, ends) == [json.dumps([{"n": n} for n in range(a, b)], separators=(",", ":"))
                                 for a, b in zip(starts, groups, strict=True)]

"""JSON text of many records of one shape at once, compiled: the bytes ``json`` writes.

A record is a template, constant texts with holes between them, and each hole's column of
values: an integer, a decimal, or one of a few texts.  :func:`records` writes every record's
text, one after another, in one compiled loop (``json.dumps`` costs microseconds a number
through Python objects; this costs a few nanoseconds a byte).

The texts are ``json``'s own (``separators=(",", ":")``): an integer in decimal, and a float
that is a multiple of 10**-decimals (``np.round(x, decimals)``) in its shortest round-trip
form, ``float.__repr__``'s, e.g. ``1.25``, ``-0.0``, ``3.0``.  That form is the rounded
decimal with its trailing zeros dropped as long as a unit in the last place is far below
10**-decimals; :data:`MAX_DECIMAL` keeps values where it is, and a caller checks
:func:`fits` before writing decimals.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt

from sonarmap.text_kernels import CHOICE_HOLE, DECIMAL_HOLE, INTEGER_HOLE, write_records

INTEGER_DIGITS = 10
MAX_INTEGER = 10**INTEGER_DIGITS  # e.g. seconds since 1970 until the year 2286
MAX_DECIMAL = 1e9  # a double's unit in the last place is < 2.4e-7 below it, far below 1e-3

Ints = npt.NDArray[np.int64]


def fits(values: npt.NDArray[np.float64], bound: float) -> bool:
    """Whether every value is finite and its magnitude below ``bound``."""
    return bool(np.all(np.abs(values) < bound))  # False for NaN and ±inf


def records(constants: Sequence[str], holes: Sequence[str], *,
            integers: Mapping[str, npt.NDArray[np.int64]],
            decimals: Mapping[str, npt.NDArray[np.float64]],
            choices: Mapping[str, tuple[Sequence[str], npt.NDArray[np.intp]]],
            places: int, groups: Ints | None = None, head: str = "", separator: str = "",
            tail: str = "") -> tuple[memoryview, Ints]:
    """Every record's text (``constants[0]``, hole 0's value, ``constants[1]``, ...), one after
    another (a view of the bytes, not a copy), and where each ends in them.

    Each of ``holes`` names a column of ``integers`` (non-negative, below :data:`MAX_INTEGER`,
    as ``json`` writes them), ``decimals`` (multiples of 10**-``places``, finite and below
    :data:`MAX_DECIMAL`, as ``repr`` writes them) or ``choices`` (the texts, and which of them
    each record takes); every column has one value a record.

    With ``groups`` (where each group of consecutive records ends, ascending, the last one the
    number of records), each group is written as ``head``, its records with ``separator``
    between them, and ``tail`` (a JSON array's members, say; an empty group is its head and
    tail), and the ends are the groups'.
    """
    assert len(constants) == len(holes) + 1, "a constant before, between and after the holes"
    names = {kind: list(columns) for kind, columns in
             ((INTEGER_HOLE, integers), (DECIMAL_HOLE, decimals), (CHOICE_HOLE, choices))}
    kinds = np.array([next(kind for kind, known in names.items() if hole in known)
                      for hole in holes], dtype=np.int64)
    which = np.array([names[int(kind)].index(hole) for kind, hole in zip(kinds, holes, strict=True)],
                     dtype=np.int64)
    count = len(next(iter(integers.values())) if integers else next(iter(decimals.values())))
    texts = [[text.encode() for text in options] for options, _ in choices.values()]
    choice_bounds = np.cumsum([0, *(len(text) for options in texts for text in options)])
    first_choice = np.cumsum([0, *(len(options) for options in texts)])
    encoded = [text.encode() for text in constants]
    bounds = np.arange(1, count + 1, dtype=np.int64) if groups is None else np.asarray(groups, dtype=np.int64)
    # the compiled loop reads record groups[-1] - 1 last: none past the columns
    assert (np.diff(bounds, prepend=0) >= 0).all() and (bounds[-1] if bounds.size else 0) == count, \
        "groups ascending, the last one the number of records"
    joints = [text.encode() for text in (head, separator, tail)]
    values = _columns(decimals.values(), count, np.float64)
    # each decimal as its sign, whole units and fraction (units of 10**-places), with numpy
    whole, fraction = np.divmod(np.rint(np.abs(values) * float(10**places)).astype(np.uint64),
                                np.uint64(10**places))
    out, ends = write_records(
        np.frombuffer(b"".join(encoded), dtype=np.uint8), np.cumsum([0, *map(len, encoded)]),
        kinds, which, _columns(integers.values(), count, np.int64), np.signbit(values), whole, fraction,
        _columns([which_text for _, which_text in choices.values()], count, np.int64),
        np.frombuffer(b"".join(text for options in texts for text in options) or b" ", np.uint8),
        choice_bounds, first_choice, places,
        bounds,
        np.frombuffer(b"".join(joints) or b" ", np.uint8), np.cumsum([0, *map(len, joints)]))
    return memoryview(out), ends


def _columns(columns: Iterable[npt.NDArray[Any]], count: int, dtype: type) -> npt.NDArray[Any]:
    """The columns side by side, (count, columns)."""
    stacked = list(columns)
    return (np.column_stack(stacked).astype(dtype) if stacked
            else np.zeros((count, 0), dtype=dtype))


__all__ = ["MAX_DECIMAL", "MAX_INTEGER", "fits", "records"]

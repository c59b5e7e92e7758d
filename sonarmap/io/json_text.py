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

import math
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numba
import numpy as np
import numpy.typing as npt

INTEGER_DIGITS = 10
MAX_INTEGER = 10**INTEGER_DIGITS  # e.g. seconds since 1970 until the year 2286
MAX_DECIMAL = 1e9  # a double's unit in the last place is < 2.4e-7 below it, far below 1e-3
_INTEGER, _DECIMAL, _CHOICE = 0, 1, 2
_WIDEST_NUMBER = 2 + 19  # a sign and an int64's digits

Ints = npt.NDArray[np.int64]


def fits(values: npt.NDArray[np.float64], bound: float) -> bool:
    """Whether every value is finite and its magnitude below ``bound``."""
    return bool(np.all(np.abs(values) < bound))  # False for NaN and ±inf


def records(constants: Sequence[str], holes: Sequence[str], *,
            integers: Mapping[str, npt.NDArray[np.int64]],
            decimals: Mapping[str, npt.NDArray[np.float64]],
            choices: Mapping[str, tuple[Sequence[str], npt.NDArray[np.intp]]],
            places: int) -> tuple[bytes, Ints]:
    """Every record's text (``constants[0]``, hole 0's value, ``constants[1]``, ...), one after
    another, and where each ends in them.

    Each of ``holes`` names a column of ``integers`` (non-negative, below :data:`MAX_INTEGER`,
    as ``json`` writes them), ``decimals`` (multiples of 10**-``places``, finite and below
    :data:`MAX_DECIMAL`, as ``repr`` writes them) or ``choices`` (the texts, and which of them
    each record takes); every column has one value a record.
    """
    assert len(constants) == len(holes) + 1, "a constant before, between and after the holes"
    names = {kind: list(columns) for kind, columns in
             ((_INTEGER, integers), (_DECIMAL, decimals), (_CHOICE, choices))}
    kinds = np.array([next(kind for kind, known in names.items() if hole in known)
                      for hole in holes], dtype=np.int64)
    which = np.array([names[int(kind)].index(hole) for kind, hole in zip(kinds, holes, strict=True)],
                     dtype=np.int64)
    count = len(next(iter(integers.values())) if integers else next(iter(decimals.values())))
    texts = [[text.encode() for text in options] for options, _ in choices.values()]
    choice_bounds = np.cumsum([0, *(len(text) for options in texts for text in options)])
    first_choice = np.cumsum([0, *(len(options) for options in texts)])
    encoded = [text.encode() for text in constants]
    out, ends = _fill(
        np.frombuffer(b"".join(encoded), dtype=np.uint8), np.cumsum([0, *map(len, encoded)]),
        kinds, which, _columns(integers.values(), count, np.int64),
        _columns(decimals.values(), count, np.float64),
        _columns([which_text for _, which_text in choices.values()], count, np.int64),
        np.frombuffer(b"".join(text for options in texts for text in options) or b" ", np.uint8),
        choice_bounds, first_choice, places)
    return out.tobytes(), ends


def _columns(columns: Iterable[npt.NDArray[Any]], count: int, dtype: type) -> npt.NDArray[Any]:
    """The columns side by side, (count, columns)."""
    stacked = list(columns)
    return (np.column_stack(stacked).astype(dtype) if stacked
            else np.zeros((count, 0), dtype=dtype))


@numba.njit(cache=True, nogil=True)
def _write_integer(out, at, value, scratch):  # type: ignore[no-untyped-def]
    """``value`` >= 0 in decimal into out[at:]; the end."""
    digits = 0
    while True:
        scratch[digits] = 48 + value % 10
        value //= 10
        digits += 1
        if value == 0:
            break
    for k in range(digits):
        out[at + k] = scratch[digits - 1 - k]
    return at + digits


@numba.njit(cache=True, nogil=True)
def _fill(constants, constant_bounds, kinds, which, integers, decimals, choices,  # type: ignore[no-untyped-def]
          choice_text, choice_bounds, first_choice, places):
    """:func:`records`' loop: (the texts as bytes, each record's end)."""
    rows, holes = integers.shape[0], kinds.size
    widest = 0
    for k in range(choice_bounds.size - 1):
        widest = max(widest, choice_bounds[k + 1] - choice_bounds[k])
    width = constants.size + holes * max(_WIDEST_NUMBER + places + 1, widest)
    out = np.empty(rows * width, dtype=np.uint8)
    ends = np.empty(rows, dtype=np.int64)
    scratch = np.empty(_WIDEST_NUMBER + places, dtype=np.uint8)
    scale = 10**places
    scale_f = float(scale)
    at = 0
    for r in range(rows):
        for h in range(holes + 1):
            lo, hi = constant_bounds[h], constant_bounds[h + 1]
            out[at:at + hi - lo] = constants[lo:hi]
            at += hi - lo
            if h == holes:
                break
            kind, column = kinds[h], which[h]
            if kind == _INTEGER:
                at = _write_integer(out, at, integers[r, column], scratch)
            elif kind == _DECIMAL:
                value = decimals[r, column]
                if math.copysign(1.0, value) < 0.0:  # -0.0 too, as repr writes it
                    out[at] = 45  # "-"
                    at += 1
                units = np.int64(np.rint(abs(value) * scale_f))
                at = _write_integer(out, at, units // scale, scratch)
                out[at] = 46  # "."
                at += 1
                fraction, kept = units % scale, places
                for p in range(places - 1, -1, -1):
                    scratch[p] = 48 + fraction % 10
                    fraction //= 10
                while kept > 1 and scratch[kept - 1] == 48:  # trailing zeros, keeping one digit
                    kept -= 1
                for p in range(kept):
                    out[at + p] = scratch[p]
                at += kept
            else:
                text = first_choice[column] + choices[r, column]
                lo, hi = choice_bounds[text], choice_bounds[text + 1]
                out[at:at + hi - lo] = choice_text[lo:hi]
                at += hi - lo
        ends[r] = at
    return out[:at], ends


__all__ = ["MAX_DECIMAL", "MAX_INTEGER", "fits", "records"]

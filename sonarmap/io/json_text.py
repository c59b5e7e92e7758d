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
    between them, and ``tail`` (a JSON array's members, say), and the ends are the groups'.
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
    joints = [text.encode() for text in (head, separator, tail)]
    values = _columns(decimals.values(), count, np.float64)
    # each decimal as its sign, whole units and fraction (units of 10**-places), with numpy
    whole, fraction = np.divmod(np.rint(np.abs(values) * float(10**places)).astype(np.uint64),
                                np.uint64(10**places))
    out, ends = _fill(
        np.frombuffer(b"".join(encoded), dtype=np.uint8), np.cumsum([0, *map(len, encoded)]),
        kinds, which, _columns(integers.values(), count, np.int64), np.signbit(values), whole, fraction,
        _columns([which_text for _, which_text in choices.values()], count, np.int64),
        np.frombuffer(b"".join(text for options in texts for text in options) or b" ", np.uint8),
        choice_bounds, first_choice, places,
        np.arange(1, count + 1, dtype=np.int64) if groups is None else np.asarray(groups, dtype=np.int64),
        np.frombuffer(b"".join(joints) or b" ", np.uint8), np.cumsum([0, *map(len, joints)]))
    return memoryview(out), ends


def _columns(columns: Iterable[npt.NDArray[Any]], count: int, dtype: type) -> npt.NDArray[Any]:
    """The columns side by side, (count, columns)."""
    stacked = list(columns)
    return (np.column_stack(stacked).astype(dtype) if stacked
            else np.zeros((count, 0), dtype=dtype))


@numba.njit(cache=True, nogil=True)
def _write_digits(out, at, value, digits):  # type: ignore[no-untyped-def]
    """The last ``digits`` decimal digits of ``value`` >= 0 (leading zeros too) into out[at:];
    the end.  Unsigned: no wraparound on the indices, and % 10 and // 10 as multiplications."""
    number, end = np.uint64(value), np.uint64(at + digits)
    for k in range(np.uint64(digits)):
        out[end - np.uint64(1) - np.uint64(k)] = np.uint64(48) + number % np.uint64(10)
        number //= np.uint64(10)
    return at + digits


@numba.njit(cache=True, nogil=True)
def _write_integer(out, at, value):  # type: ignore[no-untyped-def]
    """``value`` >= 0 in decimal into out[at:]; the end."""
    digits, rest = 1, np.uint64(value) // np.uint64(10)
    while rest:
        digits += 1
        rest //= np.uint64(10)
    return _write_digits(out, at, value, digits)


@numba.njit(cache=True, nogil=True)
def _copy(out, at, text, lo, hi):  # type: ignore[no-untyped-def]
    """text[lo:hi] into out[at:]; the end.  Unsigned indices: numba adds no wraparound to them,
    and the loop compiles to a block copy (10x faster than with signed ones)."""
    start, first, count = np.uint64(at), np.uint64(lo), np.uint64(hi - lo)
    for k in range(count):
        out[start + np.uint64(k)] = text[first + np.uint64(k)]
    return at + (hi - lo)


@numba.njit(cache=True, nogil=True)
def _fill(constants, constant_bounds, kinds, which, integers, negative, whole, fraction,  # type: ignore[no-untyped-def]
          choices, choice_text, choice_bounds, first_choice, places, groups, joints, joint_bounds):
    """:func:`records`' loop: (the texts as bytes, each group's end); a decimal is given as its
    sign, its whole part and its fraction in units of 10**-``places``; ``joints`` holds the
    head, the separator and the tail, ``joint_bounds`` where each begins and ends."""
    rows, holes = integers.shape[0], kinds.size
    widest = 0
    for k in range(choice_bounds.size - 1):
        widest = max(widest, choice_bounds[k + 1] - choice_bounds[k])
    width = constants.size + holes * max(_WIDEST_NUMBER + places + 1, widest) + joint_bounds[2]
    out = np.empty(rows * width + groups.size * joint_bounds[3], dtype=np.uint8)
    ends = np.empty(groups.size, dtype=np.int64)
    at, group, first = 0, 0, True
    for r in range(rows):
        at = _copy(out, at, joints, joint_bounds[0 if first else 1], joint_bounds[1 if first else 2])
        for h in range(holes + 1):
            at = _copy(out, at, constants, constant_bounds[h], constant_bounds[h + 1])
            if h == holes:
                break
            kind, column = kinds[h], which[h]
            if kind == _INTEGER:
                at = _write_integer(out, at, integers[r, column])
            elif kind == _DECIMAL:
                at = _write_decimal(out, at, negative[r, column], whole[r, column], fraction[r, column],
                                    places)
            else:
                text = first_choice[column] + choices[r, column]
                at = _copy(out, at, choice_text, choice_bounds[text], choice_bounds[text + 1])
        first = r + 1 == groups[group]
        if first:
            at = _copy(out, at, joints, joint_bounds[2], joint_bounds[3])
            ends[group] = at
            group += 1
    return out[:at], ends


@numba.njit(cache=True, nogil=True)
def _write_decimal(out, at, negative, whole, fraction, places):  # type: ignore[no-untyped-def]
    """A decimal, its sign, whole part and fraction (in units of 10**-``places``), as ``repr``
    writes it, into out[at:]; the end."""
    if negative:  # -0.0 too, as repr writes it
        out[np.uint64(at)] = 45  # "-"
        at += 1
    at = _write_integer(out, at, whole)
    out[np.uint64(at)] = 46  # "."
    kept = places
    while kept > 1 and fraction % np.uint64(10) == 0:  # trailing zeros, keeping one digit
        fraction //= np.uint64(10)
        kept -= 1
    return _write_digits(out, at + 1, fraction, kept)


__all__ = ["MAX_DECIMAL", "MAX_INTEGER", "fits", "records"]

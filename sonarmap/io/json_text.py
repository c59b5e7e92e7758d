"""JSON text of many records of one shape at once, built with numpy: the bytes ``json`` writes.

A record is a template, constant text with holes, and each hole's column of values.  Every
hole becomes a fixed-width field of bytes, the value's text padded with NUL bytes (which
JSON text never holds: ``json`` escapes control characters in strings), the fields are laid
side by side into one row of bytes per record, and dropping the NULs row by row leaves the
records' texts one after another.  ``json.dumps`` costs microseconds a number through
Python objects; this costs a few array operations a column.

The texts are ``json``'s own (``separators=(",", ":")``): an integer in decimal, and a float
that is a multiple of 10**-decimals (``np.round(x, decimals)``) in its shortest round-trip
form, ``float.__repr__``'s, e.g. ``1.25``, ``-0.0``, ``3.0``.  That form is the rounded
decimal with its trailing zeros dropped as long as a unit in the last place is far below
10**-decimals; :data:`MAX_DECIMAL` keeps values where it is, and a caller checks
:func:`fits` before using :func:`decimal_field`.
"""

from __future__ import annotations

import functools

import numpy as np
import numpy.typing as npt

PAD = 0  # NUL: never part of JSON text
INTEGER_DIGITS = 10
MAX_INTEGER = 10**INTEGER_DIGITS  # e.g. seconds since 1970 until the year 2286
MAX_DECIMAL = 1e9  # a double's unit in the last place is < 2.4e-7 below it, far below 1e-3

Bytes = npt.NDArray[np.uint8]


def fits(values: npt.NDArray[np.float64], bound: float) -> bool:
    """Whether every value is finite and its magnitude below ``bound``."""
    return bool(np.all(np.abs(values) < bound))  # False for NaN and ±inf


def constant_field(text: str) -> Bytes:
    """``text`` in every row."""
    return np.frombuffer(text.encode(), dtype=np.uint8)[None, :]


def choice_field(texts: tuple[str, ...], which: npt.NDArray[np.intp]) -> Bytes:
    """``texts[which[i]]`` in row i."""
    encoded = [text.encode() for text in texts]
    table = np.full((len(encoded), max(len(text) for text in encoded)), PAD, dtype=np.uint8)
    for k, text in enumerate(encoded):
        table[k, :len(text)] = np.frombuffer(text, dtype=np.uint8)
    return table[which]


def integer_field(values: npt.NDArray[np.int64] | npt.NDArray[np.float64]) -> Bytes:
    """Non-negative integers below :data:`MAX_INTEGER` in decimal, as ``json`` writes them.

    Any shape; the text runs along a new last axis.  Three digits at a time, by table.
    """
    number = values.astype(np.int64)
    groups = max(1, -(-len(str(int(number.max(initial=0)))) // 3))
    text = np.empty((*number.shape, 3 * groups), dtype=np.uint8)
    higher = np.zeros(number.shape, dtype=bool)  # a higher group is not zero
    for k in range(groups):
        group = number // 10 ** (3 * (groups - 1 - k)) % 1000 if k else number // 10 ** (3 * groups - 3)
        table = _LEADING if k == groups - 1 else _LEADING_OR_NONE
        text[..., 3 * k:3 * k + 3] = (np.where(higher[..., None], _DIGITS[group], table[group]) if k
                                      else table[group])
        higher |= group != 0
    return text


def decimal_field(values: npt.NDArray[np.float64], decimals: int) -> Bytes:
    """Multiples of 10**-decimals, finite and below :data:`MAX_DECIMAL`, as ``repr`` writes them.

    Any shape; the text runs along a new last axis.
    """
    scale = 10**decimals
    units = np.rint(np.abs(values) * scale).astype(np.int64)
    whole = integer_field(units // scale)
    text = np.empty((*values.shape, 2 + whole.shape[-1] + decimals), dtype=np.uint8)
    text[..., 0] = np.where(np.signbit(values), ord("-"), PAD)
    text[..., 1:1 + whole.shape[-1]] = whole
    text[..., -1 - decimals] = ord(".")
    text[..., -decimals:] = _fraction_table(decimals)[units % scale]
    return text


def _digit_table(width: int, strip: str, keep_last: bool) -> Bytes:
    """Every number below 10**width in ``width`` digits, with zeros at the ``strip`` end
    ("left", "right" or "") as padding, keeping the last digit (left) or first (right)."""
    table = np.frombuffer("".join(f"{n:0{width}d}" for n in range(10**width)).encode(),
                          dtype=np.uint8).reshape(-1, width).copy()
    for n, row in enumerate(table):
        text = f"{n:0{width}d}"
        if strip == "left":
            kept = text.lstrip("0") or ("0" if keep_last else "")
            row[:width - len(kept)] = PAD
        elif strip == "right":
            kept = text.rstrip("0") or ("0" if keep_last else "")
            row[len(kept):] = PAD
    return table


_DIGITS = _digit_table(3, "", True)  # "007": a group after a non-zero one
_LEADING = _digit_table(3, "left", True)  # "  7", "  0": the last group
_LEADING_OR_NONE = _digit_table(3, "left", False)  # "  7", "   ": a group before the last


@functools.cache
def _fraction_table(decimals: int) -> Bytes:
    return _digit_table(decimals, "right", True)  # "5  " for .500, "0  " for .000


class Rows:
    """Rows of text built field after field: :meth:`add` each, then :meth:`texts`."""

    def __init__(self, rows: int, width: int) -> None:
        self.table = np.empty((rows, width), dtype=np.uint8)
        self.width = 0
        self.lengths = np.zeros(rows, dtype=np.int64)  # each row's text so far, less its padding

    def add(self, field: Bytes) -> None:
        """Append ``field`` (rows × its width, or one row for all) to every row."""
        end = self.width + field.shape[1]
        if end > self.table.shape[1]:
            grown = np.empty((self.table.shape[0], 2 * end), dtype=np.uint8)
            grown[:, :self.width] = self.table[:, :self.width]
            self.table = grown
        self.table[:, self.width:end] = field
        self.width = end
        self.lengths += (field != PAD).sum(axis=1)

    def texts(self) -> tuple[bytes, npt.NDArray[np.int64]]:
        """The rows' texts one after another, and where each row's text ends in them."""
        # bytes.replace deletes one byte value at memchr speed, faster than a boolean mask
        return self.table[:, :self.width].tobytes().replace(bytes([PAD]), b""), np.cumsum(self.lengths)


__all__ = ["Rows", "choice_field", "constant_field", "decimal_field", "fits", "integer_field"]

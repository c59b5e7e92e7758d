"""The CSV log reader's fast path: a block of whole lines parsed at once.

:func:`parse_block` takes a few hundred kilobytes of rows (cut at a line end,
ending in ``\\n``), splits them into fields and reads their digits in one
compiled pass, and converts and checks every field with vectorised operations.
It only answers when its answer is certainly the per-row reference's
(:class:`sonarmap.io.csv_log._RowParser`); for anything else it returns
``None`` and the caller parses the block row by row, so errors, skips and
values stay the reference's.  It declines a block with

- a byte outside ``0-9 . - + , \\n`` and ASCII letters (whitespace, ``\\r``,
  ``#`` comments, ``_``, quotes, non-ASCII or undecodable bytes), or a line
  whose field count is wrong (blank lines included);
- a known column's field that Python's ``float()`` rejects, a non-finite pose
  or mount, a negative range other than ``-inf``, an empty field outside
  ``range``;
- a ``sensor`` or ``scan`` field that is not plain digits (``int()`` accepts
  ``+3`` and ``3_0``; declining is exact for those), beyond
  :data:`~sonarmap.io.csv_log.MAX_INDEX`, or a sensor outside the configured
  ring when no mounts are given;
- time or scan numbers that decrease, within the block or from the last row
  before it.

Numbers are converted exactly as ``float()`` does (correctly rounded).  A
plain decimal ``[-]digits[.digits]`` of at most 18 digits, read as one integer
*m* with *f* digits after the point, is ``m / 10**f``.  For *m* <= 2**53 both
are exact doubles (*f* <= 18 < 23), so the one IEEE division is the correctly
rounded value (Clinger's fast path, "How to read floating point numbers
accurately", PLDI 1990); larger mantissas (``repr``'s 17 digits) are divided in
extended precision where numpy's ``longdouble`` has a 64-bit significand or
more (:func:`_rounded`).  The words ``inf``, ``-inf`` and ``nan`` are matched
as such; every other field (exponents, ``+1``, ``Infinity``) goes through
``float()`` itself.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import numpy.typing as npt

from sonarmap.text_kernels import scan_fields

Floats = npt.NDArray[np.float64]
Ints = npt.NDArray[np.int64]

BLOCK_BYTES = 1 << 19  # ~14,000 rows of a typical log
_EXACT_MANTISSA = 2**53
_MAX_DIGITS = 18  # 10**18 < 2**63: a field's digits read as one int64
_WIDEST = 24  # a longer field is not plain (float() reads it)

_ALLOWED = b"0123456789.-+,\n" + bytes(range(ord("a"), ord("z") + 1)) \
    + bytes(range(ord("A"), ord("Z") + 1))  # the bytes a block may hold; any other: the reference
_WORDS = ((b"inf", np.inf), (b"-inf", -np.inf), (b"nan", np.nan))  # float() of each
_POW10 = 10.0 ** np.arange(_MAX_DIGITS + 1)  # exact: 10**k is 5**k * 2**k and 5**18 < 2**53
_POW10_EXTENDED = (10 ** np.arange(_MAX_DIGITS + 1)).astype(np.longdouble)  # from exact int64s
# x86's 80-bit or an IEEE quad long double, whose division is correctly rounded; not
# IBM double-double (ppc64, 105+ bits), whose is not
_EXTENDED = np.finfo(np.longdouble).nmant in (63, 112)


class _Column:
    """One column's fields in a block (:func:`_fields` scanned them), converted across all rows at once."""

    def __init__(self, block: bytes, data: npt.NDArray[np.uint8], fields: _Fields, position: int) -> None:
        self.block, self.data = block, data
        self.starts: Ints = fields.starts[position]
        self.lengths: Ints = fields.lengths[position]
        starts, lengths = self.starts, self.lengths
        self.blank = lengths == 0
        self.negative = data[starts] == ord("-")  # a blank field's start is its separator
        self.mantissa: Ints = fields.mantissa[position]
        digits, points = fields.digits[position], fields.points[position]
        self.point = points > 0
        # [-]digits[.digits], at least one digit and at most _MAX_DIGITS
        self.decimal = ((digits + points + self.negative == lengths) & (points <= 1) & (digits >= 1)
                        & (digits <= _MAX_DIGITS))
        self.fraction = np.where(self.decimal, fields.fraction[position], 0)

    def floats(self, empty: float | None) -> Floats | None:
        """The fields as ``float()`` reads them (module doc); ``None`` if one is not a number.

        An empty field is ``empty``, or not a number when that is ``None``.
        """
        values = self.mantissa / _POW10[self.fraction]
        read = self.decimal & (self.mantissa <= _EXACT_MANTISSA)
        wide = np.flatnonzero(self.decimal & ~read)
        if _EXTENDED and len(wide):
            values[wide], read[wide] = _rounded(self.mantissa[wide], self.fraction[wide])
        values = np.where(self.negative, -values, values)
        if self.blank.any():
            if empty is None:
                return None
            values[self.blank] = empty
        others = ~read & ~self.blank
        if others.any():
            for word, value in _WORDS:  # as writers write them, without a float() each
                # only fields of the word's length are read, so no byte past a field's end (nor
                # past the block's, after a short last field) is
                candidates = np.flatnonzero(others & (self.lengths == len(word)))
                same = np.ones(len(candidates), dtype=np.bool_)
                for offset, byte in enumerate(word):
                    same &= self.data[self.starts[candidates] + offset] == byte
                values[candidates[same]] = value
                others[candidates[same]] = False
        others = np.flatnonzero(others)
        if len(others):
            starts = self.starts[others]
            spans = zip(starts.tolist(), (starts + self.lengths[others]).tolist(), strict=True)
            try:
                values[others] = [float(self.block[start:end]) for start, end in spans]
            except ValueError:
                return None
        return values

    def indices(self, limit: int) -> Floats | None:
        """The fields as integers in [0, ``limit``); ``None`` unless all are plain digits."""
        if not (self.decimal & ~self.point & ~self.negative).all() or (self.mantissa >= limit).any():
            return None
        return self.mantissa.astype(np.float64)


class _Fields(NamedTuple):
    """Every field of a block, (columns, rows) each: where it starts and how long it is, and its
    first ``widest`` bytes read: the digits as one integer (wrapping as int64 does), how many
    digits, points and digits after the first point."""

    starts: Ints
    lengths: Ints
    mantissa: Ints
    digits: npt.NDArray[np.uint8]
    points: npt.NDArray[np.uint8]
    fraction: npt.NDArray[np.uint8]


_ALLOWED_BYTES = np.zeros(256, dtype=np.bool_)
_ALLOWED_BYTES[np.frombuffer(_ALLOWED, np.uint8)] = True


def _fields(data: npt.NDArray[np.uint8], width: int) -> _Fields | None:
    """The fields of the block ``data`` (whole lines), ``None`` unless every byte is allowed
    (:data:`_ALLOWED`) and every line has ``width`` fields."""
    scanned = scan_fields(data, _ALLOWED_BYTES, width, _WIDEST)
    return None if scanned is None else _Fields(*scanned)


def _rounded(mantissa: Ints, fraction: npt.NDArray[np.uint8]) -> tuple[Floats, npt.NDArray[np.bool_]]:
    """``mantissa / 10**fraction`` rounded to a double, and whether that is surely ``float()``'s.

    In extended precision (a 64-bit significand) the quotient ``q`` of the two
    exact operands is the nearest extended value to the decimal ``D``.  Every
    midpoint between two doubles is an extended value, so none lies strictly
    between ``D`` and ``q``: rounding ``q`` to a double gives ``D``'s correctly
    rounded double unless ``q`` is itself a midpoint, which is then left to
    ``float()``.
    """
    quotient = mantissa.astype(np.longdouble) / _POW10_EXTENDED[fraction]
    values = quotient.astype(np.float64)
    rest = quotient - values.astype(np.longdouble)  # exact: the two are within a factor of 2
    gap = np.spacing(values).astype(np.longdouble)  # values > 2**53 > 0: the gap above
    gap = np.where((rest < 0) & (np.frexp(values)[0] == 0.5), gap / 2, gap)  # below a power of 2
    return values, 2 * np.abs(rest) != gap


def parse_block(block: bytes, columns: list[str | None], sensor_limit: int, index_limit: int,
                last_time: float, last_scan: float) -> dict[str, Floats] | None:
    """Each known column's values (float64, as the reference stores them), or ``None``: see the module.

    ``sensor_limit`` is one past the largest sensor index allowed, ``index_limit``
    one past the largest scan number; ``last_time`` and ``last_scan`` are the
    previous row's (``-inf`` before the first).
    """
    data = np.frombuffer(block, dtype=np.uint8)
    if not block or data[-1] != ord("\n"):
        return None
    fields = _fields(data, len(columns))
    if fields is None or not fields.starts.shape[1]:
        return None
    values: dict[str, Floats] = {}
    for position, name in enumerate(columns):
        if name is None:
            continue
        column_fields = _Column(block, data, fields, position)
        if name == "sensor":
            column = column_fields.indices(sensor_limit)
        elif name == "scan":
            column = column_fields.indices(index_limit)
        elif name == "range":
            column = column_fields.floats(np.inf)
            if column is not None and ((column < 0) & (column != -np.inf)).any():
                return None
        else:
            column = column_fields.floats(None)
            if column is not None and not np.isfinite(column).all():
                return None
        if column is None:
            return None
        values[name] = column
    if not _non_decreasing(values["time"], last_time):
        return None
    if "scan" in values and not _non_decreasing(values["scan"], last_scan):
        return None
    return values


def _non_decreasing(values: Floats, last: float) -> bool:
    return bool(values[0] >= last and (values[1:] >= values[:-1]).all())

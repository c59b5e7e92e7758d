"""The compiled byte loops of the text formats, fed by plain arrays: the CSV reader's field scan
(:mod:`sonarmap.io.csv_blocks`) and the JSON records' writer (:mod:`sonarmap.io.json_text`).

They live here, not in :mod:`sonarmap.io`, because I/O modules do not import numba; each is tested
through its caller against the plain reference there (``tests/test_csv_blocks.py``,
``tests/test_json_text.py``).  Indices are unsigned where numba would otherwise add a wraparound
check for negative ones.
"""

from __future__ import annotations

import numba
import numpy as np

INTEGER_HOLE, DECIMAL_HOLE, CHOICE_HOLE = 0, 1, 2
"""The kinds of a JSON record's hole: an integer, a decimal, one of a few texts."""
WIDEST_NUMBER = 2 + 19
"""A sign and an int64's digits: the widest number a hole is written as."""


@numba.njit(cache=True, nogil=True)
def scan_fields(data, allowed, width, widest):  # type: ignore[no-untyped-def]
    """A block of CSV lines ``data`` split into ``width`` fields a line, each field's digits read as
    it goes (:func:`sonarmap.io.csv_blocks.parse_block`): (starts, lengths, mantissa, digits, points,
    fraction), each (width, rows), or ``None`` if a byte is not ``allowed`` or a line has another
    number of fields; only the first ``widest`` bytes of a field are read.  Indices unsigned: numba adds no
    wraparound to them."""
    size, width_u, widest_u, one = np.uint64(data.size), np.uint64(width), np.uint64(widest), np.uint64(1)
    rows, refused = 0, False
    for byte in range(size):  # no early exit: the loop stays branch-free
        refused |= not allowed[data[byte]]
        rows += data[byte] == 10
    if refused:
        return None
    starts = np.empty((width, rows), dtype=np.int64)
    lengths = np.empty((width, rows), dtype=np.int64)
    mantissa = np.zeros((width, rows), dtype=np.int64)
    digits = np.zeros((width, rows), dtype=np.uint8)
    points = np.zeros((width, rows), dtype=np.uint8)
    fraction = np.zeros((width, rows), dtype=np.uint8)
    at = np.uint64(0)
    for row in range(np.uint64(rows)):
        for column in range(width_u):
            start = at
            m, count, point, after = np.int64(0), 0, 0, 0
            while data[at] != 44 and data[at] != 10:  # "," and a line end end a field
                if at - start < widest_u:
                    digit = np.int64(data[at]) - 48
                    if 0 <= digit < 10:
                        m = m * 10 + digit
                        count += 1
                        after += point > 0
                    elif data[at] == 46:  # "."
                        point += 1
                at += one
            if (data[at] == 10) != (column == width_u - one):
                return None  # a line of another number of fields
            starts[column, row], lengths[column, row] = start, at - start
            mantissa[column, row], digits[column, row] = m, count
            points[column, row], fraction[column, row] = point, after
            at += one
    return starts, lengths, mantissa, digits, points, fraction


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
def write_records(constants, constant_bounds, kinds, which, integers, negative, whole, fraction,  # type: ignore[no-untyped-def]
                  choices, choice_text, choice_bounds, first_choice, places, groups, joints, joint_bounds):
    """The loop of :func:`sonarmap.io.json_text.records`: (the texts as bytes, each group's end).

    A decimal is given as its sign, its whole part and its fraction in units of
    10**-``places``; ``joints`` holds the head, the separator and the tail, ``joint_bounds``
    where each begins and ends."""
    rows, holes = integers.shape[0], kinds.size
    widest = 0
    for k in range(choice_bounds.size - 1):
        widest = max(widest, choice_bounds[k + 1] - choice_bounds[k])
    width = constants.size + holes * max(WIDEST_NUMBER + places + 1, widest) + joint_bounds[2]
    out = np.empty(rows * width + groups.size * joint_bounds[3], dtype=np.uint8)
    ends = np.empty(groups.size, dtype=np.int64)
    at, start = 0, 0
    for group in range(groups.size):  # an empty one too: its head and its tail
        for r in range(start, groups[group]):
            head = r == start  # else the separator
            at = _copy(out, at, joints, joint_bounds[0 if head else 1], joint_bounds[1 if head else 2])
            for h in range(holes + 1):
                at = _copy(out, at, constants, constant_bounds[h], constant_bounds[h + 1])
                if h == holes:
                    break
                kind, column = kinds[h], which[h]
                if kind == INTEGER_HOLE:
                    at = _write_integer(out, at, integers[r, column])
                elif kind == DECIMAL_HOLE:
                    at = _write_decimal(out, at, negative[r, column], whole[r, column], fraction[r, column],
                                        places)
                else:
                    text = first_choice[column] + choices[r, column]
                    at = _copy(out, at, choice_text, choice_bounds[text], choice_bounds[text + 1])
        if start == groups[group]:
            at = _copy(out, at, joints, joint_bounds[0], joint_bounds[1])
        at = _copy(out, at, joints, joint_bounds[2], joint_bounds[3])
        ends[group] = at
        start = groups[group]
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

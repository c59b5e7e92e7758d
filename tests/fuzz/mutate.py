"""Hypothesis strategies that damage valid inputs: bytes, text lines and MCAP records.

Positions are drawn as plain integers and taken modulo the input's length, so
hypothesis shrinks a failing input toward the first byte and the fewest edits.
"""

from __future__ import annotations

import struct

from hypothesis import strategies as st

MCAP_MAGIC = b"\x89MCAP0\r\n"
_PREFIX = struct.Struct("<BQ")
# Values that break length and count fields: 0, one off, sign bits, 2^31, 2^32, 2^40, 2^64 - 1.
INTERESTING = (0, 1, 0x7F, 0x80, 0xFF, 0x7FFF, 0xFFFF, 0x7FFFFFFF, 0x80000000, 0xFFFFFFFF,
               1 << 40, (1 << 63) - 1, (1 << 64) - 1)

_position = st.integers(min_value=0, max_value=1 << 20)


def _at(data: bytes | bytearray, position: int) -> int:
    return position % (len(data) + 1)


@st.composite
def _edit(draw: st.DrawFn, data: bytearray) -> bytearray:
    kind = draw(st.sampled_from(("flip", "set", "delete", "insert", "truncate", "duplicate",
                                 "interesting")))
    at = _at(data, draw(_position))
    if kind == "flip" and data:
        at %= len(data)
        data[at] ^= 1 << draw(st.integers(0, 7))
    elif kind == "set" and data:
        data[at % len(data)] = draw(st.integers(0, 255))
    elif kind == "delete":
        del data[at:at + draw(st.integers(1, 64))]
    elif kind == "insert":
        data[at:at] = draw(st.binary(min_size=1, max_size=16))
    elif kind == "truncate":
        del data[at:]
    elif kind == "duplicate":
        piece = data[at:at + draw(st.integers(1, 256))]
        to = _at(data, draw(_position))
        data[to:to] = piece
    elif kind == "interesting":
        width = draw(st.sampled_from((1, 2, 4, 8)))
        value = draw(st.sampled_from(INTERESTING)) & ((1 << 8 * width) - 1)
        data[at:at + width] = value.to_bytes(width, "little")
    return data


@st.composite
def mutated(draw: st.DrawFn, seeds: tuple[bytes, ...], max_edits: int = 6) -> bytes:
    """One of ``seeds`` with a few byte-level edits."""
    data = bytearray(draw(st.sampled_from(seeds)))
    for _ in range(draw(st.integers(0, max_edits))):
        data = draw(_edit(data))
    return bytes(data)


@st.composite
def mutated_lines(draw: st.DrawFn, seeds: tuple[bytes, ...], tokens: tuple[str, ...]) -> bytes:
    """A text seed with lines duplicated, dropped or swapped and fields replaced by ``tokens``."""
    lines = draw(st.sampled_from(seeds)).split(b"\n")
    for _ in range(draw(st.integers(1, 6))):
        if not lines:
            break
        k = draw(_position) % len(lines)
        kind = draw(st.sampled_from(("duplicate", "drop", "swap", "field", "split")))
        if kind == "duplicate":
            lines.insert(draw(_position) % (len(lines) + 1), lines[k])
        elif kind == "drop":
            del lines[k]
        elif kind == "swap":
            j = draw(_position) % len(lines)
            lines[k], lines[j] = lines[j], lines[k]
        elif kind == "field":
            fields = lines[k].split(b",")
            fields[draw(_position) % len(fields)] = draw(st.sampled_from(tokens)).encode()
            lines[k] = b",".join(fields)
        else:
            at = draw(_position) % (len(lines[k]) + 1)
            lines[k:k + 1] = [lines[k][:at], lines[k][at:]]
    return b"\n".join(lines)


def split_records(data: bytes) -> tuple[bytes, list[bytes]] | None:
    """An MCAP file's magic and its records (prefix and body), or None if it does not frame."""
    if not data.startswith(MCAP_MAGIC):
        return None
    records, at = [], len(MCAP_MAGIC)
    while at + _PREFIX.size <= len(data):
        _, length = _PREFIX.unpack_from(data, at)
        end = at + _PREFIX.size + length
        if end > len(data):
            break
        records.append(data[at:end])
        at = end
    tail = data[at:]
    return MCAP_MAGIC, records + ([tail] if tail else [])


@st.composite
def mutated_mcap(draw: st.DrawFn, seeds: tuple[bytes, ...]) -> bytes:
    """An MCAP seed with records duplicated, dropped, reordered or given huge lengths, then bytes edited."""
    seed = draw(st.sampled_from(seeds))
    split = split_records(seed)
    assert split is not None
    magic, records = split
    for _ in range(draw(st.integers(0, 4))):
        if not records:
            break
        k = draw(_position) % len(records)
        kind = draw(st.sampled_from(("duplicate", "drop", "swap", "length", "cut")))
        if kind == "duplicate":
            records.insert(draw(_position) % (len(records) + 1), records[k])
        elif kind == "drop":
            del records[k]
        elif kind == "swap":
            j = draw(_position) % len(records)
            records[k], records[j] = records[j], records[k]
        elif kind == "length" and len(records[k]) >= _PREFIX.size:
            length = draw(st.sampled_from((1 << 40, (1 << 64) - 1, 0, len(records[k]))))
            records[k] = records[k][:1] + struct.pack("<Q", length) + records[k][_PREFIX.size:]
        elif kind == "cut":
            records[k] = records[k][:draw(_position) % (len(records[k]) + 1)]
    data = bytearray(magic + b"".join(records))
    for _ in range(draw(st.integers(0, 3))):
        data = draw(_edit(data))
    return bytes(data)


def one_of_inputs(*strategies: st.SearchStrategy[bytes]) -> st.SearchStrategy[bytes]:
    """Mutations of valid inputs, plus plain random bytes (the parsers' first line of defence)."""
    return st.one_of(*strategies, st.binary(max_size=512))

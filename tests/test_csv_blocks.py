"""The CSV reader's block parser against the per-row reference: same arrays, skips and errors."""

from __future__ import annotations

import math
import tempfile
from dataclasses import fields
from itertools import pairwise
from pathlib import Path
from unittest import mock

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from sonarmap.errors import SonarmapError
from sonarmap.io import csv_log
from sonarmap.io.csv_blocks import parse_block
from sonarmap.io.csv_log import MAX_INDEX, LogOptions, iter_csv_log
from sonarmap.readings import SonarLog

HEADER = "time,x,y,theta,sensor,range"
COLUMNS: list[str | None] = ["time", "x", "y", "theta", "sensor", "range"]


def outcome(path: Path, options: LogOptions, chunk: int, by_blocks: bool,
            block_bytes: int) -> tuple[list[SonarLog], str | None]:
    """The chunks read, and the error that ended the reading (type and message), if one did."""
    chunks: list[SonarLog] = []
    with mock.patch.object(csv_log, "BLOCK_BYTES", block_bytes):
        try:
            for part in iter_csv_log(path, options, chunk, by_blocks=by_blocks):
                chunks.append(part)
        except SonarmapError as err:
            return chunks, f"{type(err).__name__}: {err}"
    return chunks, None


def assert_same_logs(left: list[SonarLog], right: list[SonarLog]) -> None:
    assert len(left) == len(right)
    for one, other in zip(left, right, strict=True):
        for item in fields(SonarLog):
            a, b = getattr(one, item.name), getattr(other, item.name)
            if isinstance(a, np.ndarray) and isinstance(b, np.ndarray):
                assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), item.name  # bit for bit
            else:
                assert a == b, item.name


# --- random logs, valid and not ------------------------------------------------------------------

FLOAT_TEXT = st.one_of(
    st.floats(-1e6, 1e6).map(repr),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(0, 6).flatmap(lambda places: st.decimals(-10**4, 10**4, places=places)).map(str),
    st.integers(-10**20, 10**20).map(str),
    st.sampled_from(["1.", ".5", "-.5", "-0", "-0.0", "+1", "1e3", "1E-3", "1_0", " 2.5", "2.5 ",
                     "0.30000000000000004", "9007199254740993", "123456789012345678901234567",
                     "inf", "-inf", "nan", "-nan", "Infinity", "INF", "", "-", ".", "1.2.3", "1e",
                     "--1", "abc", "0x10", "1-", "\t3"]),
)
INDEX_TEXT = st.one_of(
    st.integers(0, 25).map(str),
    st.integers(0, 10**17).map(str),
    st.sampled_from(["+3", "03", "3_0", "3.0", "-0", "-1", "", " 4", "1e2", str(MAX_INDEX),
                     str(MAX_INDEX + 1), "9" * 30, "x"]),
)
RANGE_TEXT = st.one_of(FLOAT_TEXT, st.just(""), st.floats(0, 8).map(lambda v: f"{v:.3f}"))


@st.composite
def logs(draw: st.DrawFn) -> tuple[bytes, LogOptions]:
    """A log file's bytes and the options to read it with."""
    names = ["time", "x", "y", "theta", "sensor", "range"]
    if draw(st.booleans()):
        names += ["sensor_x", "sensor_y", "sensor_yaw"]
    if draw(st.booleans()):
        names.append("scan")
    unknown = draw(st.booleans())
    if unknown:
        names.append("temp")
    names = draw(st.permutations(names))
    clean = draw(st.floats(0, 1))  # the share of rows written plainly, as writers do
    rows = []
    time, scan = 0.0, 0
    for _ in range(draw(st.integers(0, 40))):
        time += draw(st.sampled_from([0.0, 0.1, 0.25, 1.0, -0.5]))
        scan += draw(st.sampled_from([0, 0, 1, 2, -1]))
        plain = draw(st.floats(0, 1)) < clean
        row = []
        for name in names:
            if name == "time":
                row.append(repr(time) if plain or draw(st.booleans()) else draw(FLOAT_TEXT))
            elif name == "scan":
                row.append(str(scan) if plain else draw(INDEX_TEXT))
            elif name == "sensor":
                row.append(str(draw(st.integers(0, 19))) if plain else draw(INDEX_TEXT))
            elif name == "range":
                row.append(draw(st.sampled_from(["", "inf", "-inf", "nan", "1.25"])) if plain
                           else draw(RANGE_TEXT))
            elif name == "temp":
                row.append(draw(st.sampled_from(["21.5", "", "warm", "#", "é"])))
            else:
                row.append(f"{draw(st.floats(-50, 50)):.3f}" if plain else draw(FLOAT_TEXT))
        if draw(st.integers(0, 30)) == 0:
            row = row[:-1] if draw(st.booleans()) else [*row, "1"]
        rows.append(",".join(row))
    lines = [",".join(names), *rows]
    for _ in range(draw(st.integers(0, 2))):  # comments and blank lines anywhere
        lines.insert(draw(st.integers(0, len(lines))), draw(st.sampled_from(["# note", "", "  "])))
    ends = draw(st.lists(st.sampled_from(["\n"] * 8 + ["\r\n", "\r"]), min_size=len(lines),
                         max_size=len(lines)))
    text = "".join(line + end for line, end in zip(lines, ends, strict=True))
    if draw(st.booleans()):
        text = text.rstrip("\r\n")  # no line end at the end of the file
    data = text.encode()
    if draw(st.integers(0, 9)) == 0:
        data = b"\xef\xbb\xbf" + data
    if draw(st.integers(0, 19)) == 0:
        at = draw(st.integers(0, len(data)))
        data = data[:at] + b"\xff" + data[at:]
    options = LogOptions(sensor_count=draw(st.sampled_from([4, 20])),
                         allow_unknown_columns=unknown, skip_bad=draw(st.booleans()))
    return data, options


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(log=logs(), chunk=st.integers(1, 12), block_bytes=st.integers(1, 400))
def test_the_block_parser_reads_every_log_as_the_row_parser_does(log: tuple[bytes, LogOptions],
                                                                 chunk: int, block_bytes: int) -> None:
    data, options = log
    with tempfile.TemporaryDirectory() as temp:
        path = Path(temp) / "log.csv"
        path.write_bytes(data)
        blocks, blocks_error = outcome(path, options, chunk, True, block_bytes)
        rows, rows_error = outcome(path, options, chunk, False, block_bytes)
    assert blocks_error == rows_error
    assert_same_logs(blocks, rows)


# --- what the fast path takes and what it declines -------------------------------------------------

def block(*rows: str) -> bytes:
    return "".join(row + "\n" for row in rows).encode()


def test_plain_rows_are_read_by_the_block_parser_exactly() -> None:
    rows = ["0.30000000000000004,1.,-.5,-0,3,", "0.4,1e3,2.5,-0.0,4,-inf", "0.4,+1,0,0,019,nan"]
    values = parse_block(block(*rows), COLUMNS, 20, MAX_INDEX + 1, -math.inf, -math.inf)
    assert values is not None
    for name, column in values.items():
        expected = [float(row.split(",")[COLUMNS.index(name)] or "inf") for row in rows]
        assert column.tobytes() == np.array(expected).tobytes(), name
    assert math.copysign(1.0, values["theta"][0]) == -1.0  # "-0" keeps its sign


@pytest.mark.parametrize("rows", [
    ["0,0,0,0,1,1.0", "# a comment"],
    ["0,0,0,0,1,1.0", ""],
    ["0,0,0,0,1,1.0\r"],
    ["0,0,0,0, 1,1.0"],
    ["0,0,0,0,1,1.0,7"],
    ["0,0,0,0,1"],
    ["0,abc,0,0,1,1.0"],
    ["0,inf,0,0,1,1.0"],
    ["0,,0,0,1,1.0"],
    ["0,0,0,0,3.0,1.0"],
    ["0,0,0,0,+3,1.0"],
    ["0,0,0,0,-0,1.0"],
    ["0,0,0,0,20,1.0"],
    ["0,0,0,0,1,-0.5"],
    ["0,0,0,0,1,1.0", "-1,0,0,0,1,1.0"],
    ["0,0,0,0,1,é"],
    ["0,1_0,0,0,1,1.0"],
])
def test_anything_the_reference_may_read_differently_is_declined(rows: list[str]) -> None:
    assert parse_block(block(*rows), COLUMNS, 20, MAX_INDEX + 1, -math.inf, -math.inf) is None


def test_a_short_last_field_is_not_read_past_the_block() -> None:
    # "+1" goes to float(); matching it against the word "-inf" must not read the bytes after
    # it, of which the block has only its line end (found by hypothesis: an IndexError)
    values = parse_block(block("0,0,0,0,1,+1"), COLUMNS, 20, MAX_INDEX + 1, -math.inf, -math.inf)
    assert values is not None and values["range"].tolist() == [1.0]


def test_ordering_carries_across_blocks() -> None:
    rows = block("1.0,0,0,0,1,1.0,5")
    columns = [*COLUMNS, "scan"]
    assert parse_block(rows, columns, 20, MAX_INDEX + 1, 1.0, 5.0) is not None
    assert parse_block(rows, columns, 20, MAX_INDEX + 1, 1.5, 5.0) is None
    assert parse_block(rows, columns, 20, MAX_INDEX + 1, 1.0, 6.0) is None


def test_a_clean_log_never_reaches_the_row_parser(tmp_path: Path) -> None:
    path = tmp_path / "log.csv"
    ranges = ["" if t % 3 else repr(1.0 + t / 7) for t in range(500)]
    path.write_text("# a comment\n" + HEADER + "\n" + "".join(
        f"{t * 0.1!r},1.5,-2.25,0.5,{t % 20},{ranges[t]}\n" for t in range(500)))
    with mock.patch.object(csv_log, "BLOCK_BYTES", 1000), \
            mock.patch.object(csv_log._RowParser, "parse", side_effect=AssertionError):
        chunks = list(iter_csv_log(path, LogOptions(20), 64))
    reference = list(iter_csv_log(path, LogOptions(20), 64, by_blocks=False))
    assert [len(c) for c in chunks] == [64] * 7 + [52]
    assert_same_logs(chunks, reference)


def test_long_decimals_round_as_float_does() -> None:
    rng = np.random.default_rng(7)
    texts = [repr(float(v)) for v in (*rng.uniform(-10, 10, 2000), *rng.normal(0, 1e5, 500))]
    for digits, point in zip(rng.integers(0, 10, (2000, 18)), rng.integers(0, 19, 2000), strict=True):
        text = "".join(map(str, digits))
        texts.append(f"{text[:point]}.{text[point:]}")
    texts += [f"{2**53 + k}{tail}" for k in range(-2, 9) for tail in ("", ".0", ".5")]  # midpoints
    # within 2**-64 of a midpoint between two doubles: rounding the extended quotient to a double
    # would round twice (found by searching midpoints for a nearby 18-digit decimal)
    texts += ["90.9836650320418201", "3.00876202222003708", "845.655374322202249"]
    values = parse_block(block(*(f"0,{text},0,0,1,1.0" for text in texts)), COLUMNS, 20,
                         MAX_INDEX + 1, -math.inf, -math.inf)
    assert values is not None
    assert values["x"].tobytes() == np.array([float(text) for text in texts]).tobytes()


@pytest.mark.parametrize("line_end", ["\r", "\r\n", "\n"])
def test_blocks_stay_bounded_whatever_the_line_ends(tmp_path: Path, line_end: str) -> None:
    # a CR-only log has no LF at all: its blocks must still be cut at its line ends
    path = tmp_path / "log.csv"
    rows = [HEADER] + [f"{k * 0.1:.1f},1.0,1.0,0.0,{k % 20},2.5" for k in range(2_000)]
    path.write_bytes(line_end.join(rows).encode() + line_end.encode())
    with mock.patch.object(csv_log, "BLOCK_BYTES", 1_000):
        blocks = list(csv_log._blocks(path))
    data = path.read_bytes()
    assert b"".join(blocks) == (data if data.endswith(b"\n") else data + b"\n")  # one LF added
    # a block: what was read, with the part line left over from the read before
    assert len(blocks) > 20 and max(map(len, blocks)) <= 1_000 + 40
    # never between the halves of a CRLF
    assert not any(block.endswith(b"\r") and later.startswith(b"\n")
                   for block, later in pairwise(blocks))
    assert_same_logs(outcome(path, LogOptions(sensor_count=20), 300, True, 1_000)[0],
                     outcome(path, LogOptions(sensor_count=20), 300, False, 1_000)[0])


def test_chunks_of_no_readings_are_refused(tmp_path: Path) -> None:
    path = tmp_path / "log.csv"
    path.write_text(f"{HEADER}\n0.0,1,1,0,0,2.5\n")
    with pytest.raises(ValueError, match="chunk_readings"):
        next(iter_csv_log(path, LogOptions(sensor_count=20), 0))

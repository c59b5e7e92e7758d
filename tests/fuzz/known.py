"""Defects fuzzing found in files other engineers are changing: known, reported, not yet fixed.

Each has an xfail regression test in ``tests/test_fuzz_regressions.py``.  The
fuzz runs count an input that fails this way as *known* and go on, so that the
rest of the budget can still find new defects; remove an entry once its test
passes.
"""

from __future__ import annotations

import traceback

_MCAP = ("mcap_native", "mcap_ros2")
# (targets, exception type, file the exception is raised in, function, a phrase of its message)
KNOWN_DEFECTS: tuple[tuple[tuple[str, ...], str, str, str, str], ...] = (
    # mcap_records._decompress: a zstd frame header declaring 2**40 bytes is allocated before
    # its size is compared with the chunk's declared uncompressed size
    (_MCAP, "MemoryError", "mcap_records.py", "_decompress", ""),
    # mcap_records: a record field declaring a length >= 2**63 (Chunk.read's data length, a
    # string's) makes mcap's ReadDataStream.read raise OverflowError, which is not caught
    (_MCAP, "OverflowError", "data_stream.py", "read", ""),
    # native_mcap.NativeCollector: sensor / scan beyond float64 or int64 (no upper bound)
    (("mcap_native",), "OverflowError", "native_mcap.py", "", "int too large to convert to float"),
    (("mcap_native",), "AssertionError", "targets.py", "check_log", "scan negative or going back"),
    (("mcap_native",), "AssertionError", "targets.py", "check_log", "negative transducer index"),
)


def known_defect(target: str, err: BaseException) -> str | None:
    """The matching entry of :data:`KNOWN_DEFECTS` as text, or None for a new defect."""
    frame = traceback.extract_tb(err.__traceback__)[-1]
    for targets, kind, filename, function, phrase in KNOWN_DEFECTS:
        if (target in targets and type(err).__name__ == kind and frame.filename.endswith(filename)
                and (not function or frame.name == function) and phrase in str(err)):
            return f"{kind} in {filename}:{function or frame.name}"
    return None

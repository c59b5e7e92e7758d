"""Defects fuzzing found in files other engineers are changing: known, reported, not yet fixed.

Each has an xfail regression test in ``tests/test_fuzz_regressions.py``.  The
fuzz runs count an input that fails this way as *known* and go on, so that the
rest of the budget can still find new defects; remove an entry once its test
passes.
"""

from __future__ import annotations

import traceback

# (targets, exception type, file the exception is raised in, function, a phrase of its message)
KNOWN_DEFECTS: tuple[tuple[tuple[str, ...], str, str, str, str], ...] = (
    # none open: the MCAP ones found so far (a zstd frame declaring 2**40 bytes, lengths
    # >= 2**63, indices beyond float64) are fixed and have regression tests
)


def known_defect(target: str, err: BaseException) -> str | None:
    """The matching entry of :data:`KNOWN_DEFECTS` as text, or None for a new defect."""
    frame = traceback.extract_tb(err.__traceback__)[-1]
    for targets, kind, filename, function, phrase in KNOWN_DEFECTS:
        if (target in targets and type(err).__name__ == kind and frame.filename.endswith(filename)
                and (not function or frame.name == function) and phrase in str(err)):
            return f"{kind} in {filename}:{function or frame.name}"
    return None

"""A log's readings in chunks, each with the neighbours its heuristics look at.

The safety circle (§4) and the doorway features (§5) of a reading use the
readings of the other transducers at most ``window_s`` before and after it
(see :mod:`sonarmap.heuristics.safety_circle`).  So a log read in chunks is
interpreted exactly as if it were read whole when each chunk comes with the
readings within ``window_s`` before its first reading and after its last: the
*context*.  :func:`in_context` holds back a chunk until the readings after it
reach past its window, and keeps of the readings before it only those still in
the window, so memory stays bounded by a chunk and a window's worth of readings.
Times are non-decreasing within a log (every reader guarantees it).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np

from sonarmap.readings import SonarLog, concat_logs


@dataclass(frozen=True)
class InContext:
    """``log.readings(slice(start, stop))`` is the chunk; the rest of ``log`` is its context."""

    log: SonarLog
    start: int
    stop: int


def in_context(chunks: Iterable[SonarLog], window_s: float) -> Iterator[InContext]:
    """Each non-empty chunk of one log with its context (see the module docstring).

    The context reaches a little further than ``window_s``: the heuristics test
    |t_k - t_j| <= window_s, and t0 - window_s computed in floating point can fall
    on the other side of a reading they take (0.898 - 0.198 <= 0.7, yet 0.198 + 0.7
    < 0.898).  Readings beyond the window change nothing: the heuristics leave them out.
    """
    window_s = window_s * (1.0 + 1e-9) + 1e-9
    pending: deque[SonarLog] = deque()  # read, not yet given out; pending[0] is next
    before: SonarLog | None = None  # readings just before pending[0], within the window
    for chunk in chunks:
        if len(chunk) == 0:
            continue
        pending.append(chunk.readings(slice(None)))
        while len(pending) > 1 and pending[-1].time_s[-1] > pending[0].time_s[-1] + window_s:
            yield _with_context(pending, before, window_s)
            before = _tail(before, pending.popleft(), window_s)
    while pending:
        yield _with_context(pending, before, window_s)
        before = _tail(before, pending.popleft(), window_s)


def _with_context(pending: deque[SonarLog], before: SonarLog | None, window_s: float) -> InContext:
    chunk = pending[0]
    end = chunk.time_s[-1] + window_s
    after = []
    for later in list(pending)[1:]:
        within = int(np.searchsorted(later.time_s, end, side="right"))
        after.append(later.readings(slice(0, within)))
        if within < len(later):
            break
    head = []
    if before is not None:
        first = int(np.searchsorted(before.time_s, chunk.time_s[0] - window_s, side="left"))
        head = [before.readings(slice(first, None))]
    start = len(head[0]) if head else 0
    return InContext(concat_logs([*head, chunk, *after]), start, start + len(chunk))


def _tail(before: SonarLog | None, chunk: SonarLog, window_s: float) -> SonarLog:
    """The readings of ``before`` + ``chunk`` within the window of any later reading."""
    joined = chunk if before is None else concat_logs([before, chunk])
    first = int(np.searchsorted(joined.time_s, chunk.time_s[-1] - window_s, side="left"))
    return joined.readings(slice(first, None))

"""The masked run updates of sonarmap.lanes, compiled, against their plain Python loops and against
the integrators' own update of one cell at a time."""

from __future__ import annotations

import numpy as np
import pytest
from numba import njit

from sonarmap.config import IntegratorName
from sonarmap.integrators import INTEGRATORS
from sonarmap.lanes import RUN_LANES, add_lanes, probabilistic_sum_lanes, update_run
from sonarmap.sweep import _FASTMATH

LANE_FUNCTIONS = (add_lanes, probabilistic_sum_lanes)


@njit(cache=True)
def _compiled_add(state, layer, starts, evidence, row, firsts, counts):  # type: ignore[no-untyped-def]
    add_lanes(state, layer, starts, evidence, row, firsts, counts)


@njit(cache=True)
def _compiled_sum(state, layer, starts, evidence, row, firsts, counts):  # type: ignore[no-untyped-def]
    probabilistic_sum_lanes(state, layer, starts, evidence, row, firsts, counts)


COMPILED = {add_lanes: _compiled_add, probabilistic_sum_lanes: _compiled_sum}


@pytest.mark.parametrize("function", LANE_FUNCTIONS)
def test_compiled_lanes_equal_the_loops_and_touch_only_the_runs(function) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(7)
    for _ in range(200):
        state = rng.uniform(0.0, 0.9, size=(2, 1, 3 * RUN_LANES)).astype(np.float32)
        evidence = rng.uniform(0.0, 0.9, size=(3, 3 * RUN_LANES)).astype(np.float32)
        # three disjoint runs of the state, the last one possibly ending at its very end
        lengths = rng.integers(0, RUN_LANES + 3, size=3)
        cuts = np.sort(rng.choice(np.arange(state.shape[2] + 1), size=6, replace=False))
        starts = tuple(int(c) for c in cuts[0::2])
        room = zip(lengths, cuts[0::2], cuts[1::2], strict=True)
        counts = tuple(int(min(length, b - a)) for length, a, b in room)
        firsts = tuple(int(k) for k in rng.integers(0, 2 * RUN_LANES, size=3))
        layer, row = int(rng.integers(0, 2)), int(rng.integers(0, 3))
        expected, got = state.copy(), state.copy()
        function(expected, layer, starts, evidence, row, firsts, counts)
        COMPILED[function](got, layer, starts, evidence, row, firsts, counts)
        assert np.array_equal(got.view(np.uint32), expected.view(np.uint32))
        changed = np.flatnonzero(got[layer, 0] != state[layer, 0])
        inside = np.zeros(state.shape[2], dtype=bool)
        for a, count in zip(starts, counts, strict=True):
            inside[a:a + min(count, RUN_LANES)] = True
        assert inside[changed].all()  # no cell outside a run is written
        assert np.array_equal(got[1 - layer], state[1 - layer])
        if sum(counts) > 0 and function is add_lanes:
            assert changed.size > 0 or not evidence[row].any()


def test_a_run_longer_than_the_lanes_stops_at_them() -> None:
    state = np.zeros((1, 1, 2 * RUN_LANES), dtype=np.float32)
    evidence = np.ones((1, 2 * RUN_LANES), dtype=np.float32)
    _compiled_add(state, 0, (0,), evidence, 0, (0,), (2 * RUN_LANES,))
    assert state[0, 0, :RUN_LANES].tolist() == [1.0] * RUN_LANES
    assert not state[0, 0, RUN_LANES:].any()


def _run_kernels(integrator):  # type: ignore[no-untyped-def]
    update, update_lanes = integrator.update, integrator.update_lanes

    @njit(fastmath=_FASTMATH)
    def by_lanes(state, start, evidence, first, cells):  # type: ignore[no-untyped-def]
        update_run(update_lanes, state, np.uint64(start), evidence, 1, np.uint64(first), np.uint64(cells))

    @njit(fastmath=_FASTMATH)
    def by_cells(state, start, evidence, first, cells):  # type: ignore[no-untyped-def]
        for t in range(cells):
            update(state, 0, start + t, evidence[1, first + t], evidence[2, first + t])

    return by_lanes, by_cells


@pytest.mark.parametrize("method", list(IntegratorName))
def test_a_run_in_lanes_is_the_integrators_update_of_each_cell(method) -> None:  # type: ignore[no-untyped-def]
    integrator = INTEGRATORS[method]
    by_lanes, by_cells = _run_kernels(integrator)
    rng = np.random.default_rng(3)
    for cells in (1, 5, RUN_LANES - 1, RUN_LANES, RUN_LANES + 1, 3 * RUN_LANES + 7):
        state = rng.uniform(-2.0, 0.9, size=(len(integrator.layers), 1, 4 * RUN_LANES)).astype(np.float32)
        evidence = rng.uniform(-1.0, 0.9, size=(3, 5 * RUN_LANES)).astype(np.float32)
        start, first = int(rng.integers(0, 4 * RUN_LANES - cells + 1)), int(rng.integers(0, RUN_LANES))
        expected, got = state.copy(), state.copy()
        by_cells(expected, start, evidence, first, cells)
        by_lanes(got, start, evidence, first, cells)
        assert np.array_equal(got.view(np.uint32), expected.view(np.uint32))
        assert not np.array_equal(got, state)

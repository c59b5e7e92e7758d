"""The masked run updates of sonarmap.lanes, compiled, against their plain Python loops and against
the integrators' own update of one cell at a time."""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import numba
import numpy as np
import pytest
from numba import njit

from sonarmap.config import IntegratorName
from sonarmap.integrators import INTEGRATORS
from sonarmap.kernel_cache import cached_kernel
from sonarmap.lanes import RUN_LANES, add_lanes, probabilistic_sum_lanes, update_run
from sonarmap.sweep import _FASTMATH

LANE_FUNCTIONS = (add_lanes, probabilistic_sum_lanes)


# cached under the package's sources (not numba's own cache, blind to edits of sonarmap.lanes)
@cached_kernel()
def _compiled_add(state, layer, starts, evidence, row, firsts, counts):  # type: ignore[no-untyped-def]
    add_lanes(state, layer, starts, evidence, row, firsts, counts)


@cached_kernel()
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


GUARDED_CHILD = """
import ctypes, math, mmap, sys
import numpy as np
sys.path.insert(0, {tests!r})
from test_sweep import EPS, OMEGA, C, batch_of
from sonarmap.batch import BeamBatch
from sonarmap.config import BeamModelName, IntegratorName
from sonarmap.integrators import INTEGRATORS
from sonarmap.sweep import build_sweep, whole_grid

method, safety, mode = IntegratorName({method!r}), {safety!r}, {mode!r}
integrator, shape, res = INTEGRATORS[method], (50, 50), 0.02
size = len(integrator.layers) * shape[0] * shape[1] * 4
pages = -(-size // mmap.PAGESIZE)
memory = mmap.mmap(-1, (pages + 1) * mmap.PAGESIZE)
address = ctypes.addressof(ctypes.c_char.from_buffer(memory))
end = address + pages * mmap.PAGESIZE  # the first byte of the unreadable page
libc = ctypes.CDLL(None)
libc.mprotect.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_int]
assert libc.mprotect(end, mmap.PAGESIZE, 0) == 0
if mode == "overrun":  # the guard works: reading past the state faults
    print(ctypes.c_float.from_address(end).value)
    sys.exit(0)
guarded = np.frombuffer(memory, np.float32, size // 4, pages * mmap.PAGESIZE - size)
guarded = guarded.reshape(len(integrator.layers), *shape)
guarded[...] = integrator.create(*shape)
# a beam towards the grid's far corner, whose cell (49, 49), the state's last, it covers
reading = dict(sx=0.25, sy=0.25, yaw=math.pi / 4, r=1.0, we=1.0, wo=1.0, rx=0.25, ry=0.25,
               m=0.2 if safety else math.inf)
batch = batch_of([reading])
arrays = [getattr(batch, name) for name in BeamBatch.__dataclass_fields__]
sweep = build_sweep(BeamModelName.EXPONENTIAL, method, safety)
plain = integrator.create(*shape)
for state in (guarded, plain):
    sweep(state, 0.0, 0.0, res, *arrays, OMEGA, EPS, C, 0.0, 0.0, float(safety), 0, shape[0],
          *whole_grid(state))
assert plain[-1, -1, -1] != integrator.create(1, 1)[-1, 0, 0], "the beam misses the last cell"
assert np.array_equal(guarded.view(np.uint32), plain.view(np.uint32))
print("ok")
"""


def _guarded(method: IntegratorName, safety: bool, mode: str) -> subprocess.CompletedProcess[str]:
    code = GUARDED_CHILD.format(tests=str(Path(__file__).resolve().parent), method=method.value,
                                safety=safety, mode=mode)
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)


@pytest.mark.skipif(sys.platform != "linux", reason="mprotect through ctypes")
@pytest.mark.parametrize("method", list(IntegratorName))
@pytest.mark.parametrize("safety", [False, True])  # the row's one run; the last of its runs outside the gap
def test_a_run_ending_at_the_states_very_end_reads_and_writes_nothing_past_it(method, safety) -> None:  # type: ignore[no-untyped-def]
    """The walker on a state whose last cell ends where an unreadable page begins: a masked lane's
    address lies past the state, so a lane read or written there would fault (as the control
    shows); the map is that of the same state in ordinary memory, bit for bit."""
    control = _guarded(method, safety, "overrun")
    assert control.returncode == -signal.SIGSEGV, control
    run = _guarded(method, safety, "kernel")
    assert run.returncode == 0 and run.stdout.strip() == "ok", run.stderr


@pytest.mark.parametrize("function", LANE_FUNCTIONS)
@pytest.mark.parametrize("strided", ["state", "evidence"])
def test_the_compiled_lanes_refuse_arrays_whose_cells_are_not_consecutive(function, strided) -> None:  # type: ignore[no-untyped-def]
    """A masked vector is consecutive memory: given a strided view, the compiled form would update
    cells outside it from the wrong evidence, so it refuses to compile (the loop takes any view)."""
    state = np.zeros((1, 1, 2 * RUN_LANES), dtype=np.float32)
    evidence = np.arange(1, 2 * RUN_LANES + 1, dtype=np.float32).reshape(1, -1)
    if strided == "state":
        state = state[:, :, ::2]
    else:
        evidence = evidence[:, ::2]
    expected = state.copy()
    function(expected, 0, (0,), evidence, 0, (0,), (5,))
    assert np.count_nonzero(expected) == 5
    with pytest.raises(numba.core.errors.TypingError):
        COMPILED[function](state, 0, (0,), evidence, 0, (0,), (5,))

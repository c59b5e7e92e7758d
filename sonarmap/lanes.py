"""Updates of short runs of cells, one masked vector each: no loop, no branch, no cell outside the run.

Outside a beam's gap (:mod:`sonarmap.gap`) a row's runs of cells are short, 2-6 cells at 0.1 m:
a loop over each, which the compiler vectorises behind runtime checks of its arrays' overlap and
ends one cell at a time, runs mostly in those checks and in the mispredicted branch that ends
it.  These functions update up to :data:`RUN_LANES` consecutive cells of a layer of the state in
one vector of that many lanes, the lanes beyond the run masked off (AVX-512's masked loads and
stores, which neither read nor write a masked lane's memory: a run at the very end of a row or
of the state's window is updated just as one in its middle).  Each is a plain Python loop too,
the reference the compiled form is tested against (tests/test_lanes.py); compiled, it is
LLVM's ``llvm.masked.load`` / ``llvm.masked.store`` intrinsics, which LLVM lowers to AVX's
``vmaskmovps`` without AVX-512 and to one lane at a time, behind a branch each, without AVX:
neither touches a masked lane's memory either (numba's ``NUMBA_CPU_NAME`` haswell and generic,
with their ``NUMBA_CPU_FEATURES``, ran tests/test_lanes.py's state ending at an unreadable page).

The arithmetic of a lane is the integrator's own (:mod:`sonarmap.integrators`), in float32,
its instructions given the fast-math flags of the function they are compiled into (numba's
pass adds them), so that the compiler fuses them as it does the integrator's update in the
walker's loops: the same values, bit for bit (tests/test_gap.py compares the walkers).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from llvmlite import ir
from numba.core import cgutils as _cgutils
from numba.core import types
from numba.extending import intrinsic, overload, register_jitable

cgutils: Any = _cgutils  # numba's helpers carry no annotations

RUN_LANES = 16
"""Cells per masked vector: 16 float32 fill a 512-bit vector (two 256-bit ones without AVX-512)."""

def add_lanes(state: Any, layer: int, starts: Any, evidence: Any, row: int, firsts: Any,
              counts: Any) -> None:
    """state[layer, 0, i + t] += evidence[row, k + t] for each run (i, k, count) of the tuples
    ``starts``, ``firsts``, ``counts`` and 0 <= t < min(count, :data:`RUN_LANES`).

    The runs' cells must be distinct; all are read before any is written.
    """
    for i, k, count in zip(starts, firsts, counts, strict=True):
        for t in range(min(count, RUN_LANES)):
            state[layer, 0, i + t] += evidence[row, k + t]


def probabilistic_sum_lanes(state: Any, layer: int, starts: Any, evidence: Any, row: int,
                            firsts: Any, counts: Any) -> None:
    """p = p + r·(1 - p) for p = state[layer, 0, i + t], r = evidence[row, k + t], as
    :func:`add_lanes`."""
    for i, k, count in zip(starts, firsts, counts, strict=True):
        for t in range(min(count, RUN_LANES)):
            p = state[layer, 0, i + t]
            state[layer, 0, i + t] = p + evidence[row, k + t] * (type(p)(1.0) - p)


@register_jitable(inline='always')
def update_run(update_lanes: Any, state: Any, start: Any, evidence: Any, row: int, first: Any,
               cells: Any) -> None:
    """An integrator's ``update_lanes`` (:mod:`sonarmap.integrators`) of a whole run of ``cells`` > 0
    cells, from ``start`` in the state and ``first`` in rows ``row``, ``row + 1`` of ``evidence``:
    :data:`RUN_LANES` at a time, once for most runs.  Offsets unsigned (numba wraps negative
    signed indices, so the compiler knows none is)."""
    update_lanes(state, (start,), evidence, row, (first,), (cells,))
    lanes = np.uint64(RUN_LANES)
    for chunk in range(np.uint64(1), (cells + lanes - np.uint64(1)) // lanes):
        offset = np.uint64(chunk) * lanes
        update_lanes(state, (start + offset,), evidence, row, (first + offset,), (cells - offset,))


def _masked_lanes(combine: Any) -> Any:
    """An intrinsic of the signature of :func:`add_lanes` whose runs each set the lanes t < count
    of state[layer, 0, i:] to ``combine(builder, vector_type, p, r)`` of the lanes of
    state[layer, 0, i:] and evidence[row, k:]: masked loads and stores of :data:`RUN_LANES`
    float32, every run's loads before any store (a load that overlaps an earlier masked store's
    vector, in bytes if not in lanes, waits for the store to complete: rows' runs are closer
    than a vector).  C-contiguous arrays only: a vector's lanes are consecutive in memory."""
    def typer(typingctx: Any, state: Any, layer: Any, starts: Any, evidence: Any, row: Any,
              firsts: Any, counts: Any) -> Any:
        runs = [tuple_type for tuple_type in (starts, firsts, counts)
                if isinstance(tuple_type, types.UniTuple) and isinstance(tuple_type.dtype, types.Integer)]
        # C-contiguous only: a masked vector is consecutive memory, which a strided view's cells are not
        if not (isinstance(state, types.Array) and isinstance(evidence, types.Array)
                and state.layout == evidence.layout == "C"
                and state.dtype == types.float32 and evidence.dtype == types.float32
                and state.ndim == 3 and evidence.ndim == 2 and len(runs) == 3
                and starts.count == firsts.count == counts.count):
            return None
        signature = types.none(state, layer, starts, evidence, row, firsts, counts)

        def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
            state_type, layer_type, starts_type, evidence_type, row_type, firsts_type, counts_type = sig.args
            intp = context.get_value_type(types.intp)
            int32 = ir.IntType(32)

            def pointer(array_type: Any, array: Any, indices: list[tuple[Any, Any]]) -> Any:
                ary = context.make_array(array_type)(context, builder, array)
                at = [context.cast(builder, value, value_type, types.intp) for value, value_type in indices]
                return cgutils.get_item_pointer2(context, builder, ary.data,
                                                 cgutils.unpack_tuple(builder, ary.shape),
                                                 cgutils.unpack_tuple(builder, ary.strides),
                                                 array_type.layout, at)

            vector = ir.VectorType(ir.FloatType(), RUN_LANES)
            mask_type = ir.VectorType(ir.IntType(1), RUN_LANES)
            align = ir.Constant(int32, 4)
            # a pointer to the vector: "ptr" (mangled p0) where llvmlite's pointers are opaque
            # (llvmlite >= 0.45), "<16 x float>*" (p0v16f32) where they are typed (LLVM 14's)
            pointer_type = ir.PointerType(vector)
            opaque = str(pointer_type) == "ptr"
            mangled = f"v{RUN_LANES}f32.p0" + ("" if opaque else f"v{RUN_LANES}f32")
            load = cgutils.get_or_insert_function(
                builder.module, ir.FunctionType(vector, [pointer_type, int32, mask_type, vector]),
                f"llvm.masked.load.{mangled}")
            store = cgutils.get_or_insert_function(
                builder.module, ir.FunctionType(ir.VoidType(), [vector, pointer_type, int32, mask_type]),
                f"llvm.masked.store.{mangled}")

            def as_vector(element: Any) -> Any:
                return element if element.type == pointer_type else builder.bitcast(element, pointer_type)

            iota = ir.Constant(ir.VectorType(int32, RUN_LANES), list(range(RUN_LANES)))
            nothing = ir.Constant(vector, [0.0] * RUN_LANES)
            zero = ir.Constant(intp, 0)
            lanes = ir.Constant(intp, RUN_LANES)
            loaded = []
            unpacked = [cgutils.unpack_tuple(builder, args[at]) for at in (2, 5, 6)]
            for i, k, count in zip(*unpacked, strict=True):
                cells = as_vector(pointer(state_type, args[0], [(args[1], layer_type), (zero, types.intp),
                                                                (i, starts_type.dtype)]))
                values = as_vector(pointer(evidence_type, args[3], [(args[4], row_type),
                                                                    (k, firsts_type.dtype)]))
                # the count, at most RUN_LANES, in every lane: the mask is the lanes below it
                count = context.cast(builder, count, counts_type.dtype, types.intp)
                below = builder.icmp_signed("<", count, lanes)
                count = builder.trunc(builder.select(below, count, lanes), int32)
                counts = builder.insert_element(ir.Constant(iota.type, None), count, ir.Constant(int32, 0))
                counts = builder.shuffle_vector(counts, ir.Constant(iota.type, None),
                                                ir.Constant(iota.type, [0] * RUN_LANES))
                mask = builder.icmp_signed("<", iota, counts)
                loaded.append((cells, mask, builder.call(load, [cells, align, mask, nothing]),
                               builder.call(load, [values, align, mask, nothing])))
            for cells, mask, p, r in loaded:
                builder.call(store, [combine(builder, vector, p, r), cells, align, mask])
            return context.get_dummy_value()
        return signature, codegen
    return intrinsic(typer)


def _add(builder: Any, vector: Any, p: Any, r: Any) -> Any:
    return builder.fadd(p, r)


def _probabilistic_sum(builder: Any, vector: Any, p: Any, r: Any) -> Any:
    one = ir.Constant(vector, [1.0] * RUN_LANES)
    return builder.fadd(p, builder.fmul(r, builder.fsub(one, p)))


_add_lanes = _masked_lanes(_add)
_probabilistic_sum_lanes = _masked_lanes(_probabilistic_sum)


@overload(add_lanes)
def _add_lanes_compiled(state: Any, layer: Any, starts: Any, evidence: Any, row: Any, firsts: Any,
                        counts: Any) -> Any:
    def compiled(state: Any, layer: Any, starts: Any, evidence: Any, row: Any, firsts: Any,
                 counts: Any) -> Any:
        _add_lanes(state, layer, starts, evidence, row, firsts, counts)
    return compiled


@overload(probabilistic_sum_lanes)
def _probabilistic_sum_lanes_compiled(state: Any, layer: Any, starts: Any, evidence: Any, row: Any,
                                      firsts: Any, counts: Any) -> Any:
    def compiled(state: Any, layer: Any, starts: Any, evidence: Any, row: Any, firsts: Any,
                 counts: Any) -> Any:
        _probabilistic_sum_lanes(state, layer, starts, evidence, row, firsts, counts)
    return compiled

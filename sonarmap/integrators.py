"""Integration methods (§2): how one reading's evidence changes a cell.

"The internal structure of the map depends on the used integration method"
(§2), so each integrator owns its cell state: a float32 array of shape
(layers, height, width).  An :class:`Integrator` is

- ``layers`` / ``initial``: the names of the state layers and their start values;
- ``evidence(f_empty, f_occ, c)``: one reading's f_E, f_O at a cell (from
  :mod:`sonarmap.beams`) in the integrator's own terms, two numbers, c being the
  maximum confidence.  It touches no state, so the walker computes it for all
  cells of a beam in one vectorised loop;
- ``update(state, j, i, e0, e1)``: integrate that evidence into cell (j, i);
- ``update_lanes(state, starts, evidence, row, firsts, counts)``: the same ``update`` of
  cells state[:, 0, i + t] with evidence[row, k + t], evidence[row + 1, k + t], for each run
  (i, k, count) of the tuples and 0 <= t < min(count, :data:`sonarmap.lanes.RUN_LANES`), a
  masked vector a run (:mod:`sonarmap.lanes`), bit for bit;
- ``decay(state, j, i, m)``: move cell (j, i) toward unknown by multiplier m;
- ``occupancy(state)``: a map in [0, 1] with 0.5 as the unknown level, the
  quantity the decision thresholds of :mod:`sonarmap.decision` apply to.

``update`` and ``decay`` are numba-compilable and inlined into the cone walker.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
from numba.extending import register_jitable

from sonarmap.config import IntegratorName
from sonarmap.lanes import add_lanes, probabilistic_sum_lanes
from sonarmap.vecmath import Float32, atanh2, atanh2_32

State = npt.NDArray[np.float32]


@register_jitable
def bayes_log_evidence(f_empty: float, f_occ: float, max_confidence: float) -> tuple[float, float]:
    """(logit P(R|Oc), 0) with P(R|Oc) = 0.5 + (c - 0.5)·(f_O - f_E) (§2.2 with Fig. 2).

    0.5 is the unknown level; occupancy lifts P(R|Oc) above it, emptiness lowers it
    below, and c < 1 keeps it inside [1-c, c], so no single reading can drive a cell
    to 0 or 1.  logit(0.5 + (c - 0.5)·x) = 2·atanh((2c - 1)·x).
    """
    return atanh2((2.0 * max_confidence - 1.0) * (f_occ - f_empty)), 0.0


@register_jitable
def bayes_log_evidence32(f_empty: Float32, f_occ: Float32, max_confidence: Float32
                         ) -> tuple[Float32, Float32]:
    """:func:`bayes_log_evidence` in float32, for the walker."""
    return (atanh2_32((np.float32(2.0) * max_confidence - np.float32(1.0)) * (f_occ - f_empty)),
            np.float32(0.0))


@register_jitable
def bayes_update(state: Any, j: int, i: int, log_evidence: float, _unused: float) -> None:
    """Bayes' rule of §2.2 in log-odds: logit P(Oc|R) = logit P(Oc) + logit P(R|Oc).

    Exactly the paper's P(Oc|R) = P(R|Oc)P(Oc) / (P(R|Oc)P(Oc) + (1-P(R|Oc))(1-P(Oc)));
    stored as log-odds so that a cell never rounds to exactly 0 or 1 however
    many readings agree, and any later reading can still move it.
    """
    state[0, j, i] += log_evidence


@register_jitable
def bayes_update_lanes(state: Any, starts: Any, evidence: Any, row: int, firsts: Any, counts: Any
                       ) -> None:
    """:func:`bayes_update` of runs of cells (see the module's docstring)."""
    add_lanes(state, 0, starts, evidence, row, firsts, counts)


@register_jitable
def bayes_decay(state: Any, j: int, i: int, m: float) -> None:
    """P_new = P_old·m + 0.5·(1 - m) (§2.2), in log-odds: L_new = 2·atanh(m·tanh(L/2))."""
    if m < 1.0:
        state[0, j, i] = 2.0 * math.atanh(m * math.tanh(0.5 * state[0, j, i]))


def bayes_occupancy(state: State) -> npt.NDArray[np.float64]:
    """P(Oc) from the log-odds layer."""
    # the logistic function, as tanh so that no log-odds overflows
    p_occ: npt.NDArray[np.float64] = 0.5 + 0.5 * np.tanh(0.5 * state[0].astype(np.float64))
    return p_occ


@register_jitable
def addition_evidence(f_empty: float, f_occ: float, max_confidence: float) -> tuple[float, float]:
    """(r_E, r_O) = (c·f_E, c·f_O): the reading's emptiness and occupancy, below c < 1 (§2.1)."""
    return max_confidence * f_empty, max_confidence * f_occ


@register_jitable
def addition_evidence32(f_empty: Float32, f_occ: Float32, max_confidence: Float32
                        ) -> tuple[Float32, Float32]:
    """:func:`addition_evidence` in float32, for the walker."""
    return max_confidence * f_empty, max_confidence * f_occ


@register_jitable
def addition_update(state: Any, j: int, i: int, r_empty: float, r_occ: float) -> None:
    """p = p + r - p·r for p_E and p_O (§2.1).

    Evaluated as p + r·(1 - p), the same value, which in floating point never
    decreases p and never exceeds 1 (for 0 <= r < 1).  In the state's float32, not
    float64: the walker then updates twice the cells per vector instruction, with no
    conversions (1.0 as a float64 literal made the whole update float64), for a
    rounding or two more per update (1 - p is exact for p >= 1/2).
    """
    one = np.float32(1.0)
    p_empty = state[0, j, i]
    p_occ = state[1, j, i]
    state[0, j, i] = p_empty + r_empty * (one - p_empty)
    state[1, j, i] = p_occ + r_occ * (one - p_occ)


@register_jitable
def addition_update_lanes(state: Any, starts: Any, evidence: Any, row: int, firsts: Any,
                          counts: Any) -> None:
    """:func:`addition_update` of runs of cells (see the module's docstring)."""
    probabilistic_sum_lanes(state, 0, starts, evidence, row, firsts, counts)
    probabilistic_sum_lanes(state, 1, starts, evidence, row + 1, firsts, counts)


@register_jitable
def addition_decay(state: Any, j: int, i: int, m: float) -> None:
    """Multiply old p_E and p_O by m before integration (§2.1)."""
    state[0, j, i] *= m
    state[1, j, i] *= m


def addition_occupancy(state: State) -> npt.NDArray[np.float64]:
    """(1 + p_O - p_E)/2: the relative strength of occupancy over emptiness, 0.5 = unknown."""
    strength: npt.NDArray[np.float64] = 0.5 * (1.0 + state[1].astype(np.float64)
                                               - state[0].astype(np.float64))
    return strength


@dataclass(frozen=True)
class Integrator:
    """One integration method: its state layout and its per-cell operations."""

    layers: tuple[str, ...]
    initial: tuple[float, ...]
    evidence: Callable[[float, float, float], tuple[float, float]]
    evidence32: Callable[[Float32, Float32, Float32], tuple[Float32, Float32]]
    update: Callable[..., None]
    update_lanes: Callable[..., None]
    decay: Callable[..., None]
    occupancy: Callable[[State], npt.NDArray[np.float64]]
    long_evidence: bool
    """Whether ``evidence32`` is long (a division and a polynomial, as Bayes' 2·atanh): the
    walker then computes it in a loop of its own, else in the beam model's loop.  (Measured
    at 0.02 m: Bayes' in the beam model's loop made the walker 0.86-0.96x as fast, the
    addition's there 1.01-1.13x, with the one-division quotients of
    :func:`sonarmap.vecmath.two_quotients32`, neutral for Bayes.)"""
    zero_evidence_is_identity: bool
    """Whether ``update`` with ``evidence32(0, 0, c)`` leaves every cell the walker can produce
    without decay as it is, bit for bit: the walker then leaves a beam's gap, where f_E = f_O = 0
    (:mod:`sonarmap.gap`), alone instead of updating it (with decay on, the gap's cells still
    decay, so it updates them).  True of both integrators, by IEEE arithmetic in round to
    nearest: their evidence of (0, 0) is (+0, +0) (c > 0.5: (2c - 1)·(0 - 0) = +0, and
    2·atanh(+0) = +0; c·0 = +0), and x + (+0) = x for every x but -0, which no state holds: a
    state starts at +0 and a sum is -0 only if both terms are -0 (Bayes' x + e; the addition's
    p + r·(1 - p), whose r·(1 - p) >= 0 is -0 only for r = -0, fused or not).  (Adding -0 would
    leave every x as it is, -0 too.)"""

    def create(self, height: int, width: int) -> State:
        """A fresh state: every cell unknown."""
        state = np.empty((len(self.layers), height, width), dtype=np.float32)
        for layer, value in enumerate(self.initial):
            state[layer].fill(value)
        return state


INTEGRATORS: dict[IntegratorName, Integrator] = {
    IntegratorName.BAYES: Integrator(
        ("log_odds",), (0.0,), bayes_log_evidence, bayes_log_evidence32, bayes_update,
        bayes_update_lanes, bayes_decay, bayes_occupancy, long_evidence=True, zero_evidence_is_identity=True,
    ),
    IntegratorName.ADDITION: Integrator(
        ("p_empty", "p_occupied"), (0.0, 0.0), addition_evidence, addition_evidence32,
        addition_update, addition_update_lanes, addition_decay, addition_occupancy, long_evidence=False,
        zero_evidence_is_identity=True,
    ),
}

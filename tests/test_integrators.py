"""Integrators (§2): the paper's formulas and the properties the issue asks for."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sonarmap.config import IntegratorName
from sonarmap.integrators import (
    INTEGRATORS,
    addition_decay,
    addition_evidence,
    addition_update,
    bayes_decay,
    bayes_log_evidence,
    bayes_update,
)

BAYES = INTEGRATORS[IntegratorName.BAYES]
ADDITION = INTEGRATORS[IntegratorName.ADDITION]
fractions = st.floats(0.0, 1.0)
evidence = st.tuples(fractions, fractions)


def p_of(state: np.ndarray) -> float:
    return float(BAYES.occupancy(state)[0, 0])


def bayes(state: np.ndarray, f_empty: float, f_occ: float, c: float = 0.95) -> None:
    bayes_update(state, 0, 0, *bayes_log_evidence(f_empty, f_occ, c))


def addition(state: np.ndarray, f_empty: float, f_occ: float, c: float = 0.95) -> None:
    addition_update(state, 0, 0, *addition_evidence(f_empty, f_occ, c))


def test_every_method_has_an_integrator_and_starts_unknown() -> None:
    assert set(INTEGRATORS) == set(IntegratorName)
    for integrator in INTEGRATORS.values():
        state = integrator.create(2, 3)
        assert state.dtype == np.float32 and state.shape == (len(integrator.layers), 2, 3)
        assert np.all(integrator.occupancy(state) == 0.5)


def p_r(f_empty: float, f_occ: float, c: float) -> float:
    """P(R|Oc) = P(Oc|R) from an unknown prior, read back from the log-odds evidence."""
    log_odds = bayes_log_evidence(f_empty, f_occ, c)[0]
    return 1.0 / (1.0 + math.exp(-log_odds))


def test_bayes_evidence_puts_unknown_at_one_half_and_is_bounded_by_the_confidence() -> None:
    assert p_r(0.0, 0.0, 0.95) == 0.5
    assert p_r(0.0, 1.0, 0.95) == pytest.approx(0.95)
    assert p_r(1.0, 0.0, 0.95) == pytest.approx(0.05)
    assert p_r(0.5, 0.0, 0.9) == pytest.approx(0.3)
    assert bayes_log_evidence(0.3, 0.8, 0.95)[1] == 0.0


@given(st.floats(0.01, 0.99), evidence, st.floats(0.51, 0.99))
def test_bayes_update_is_the_papers_formula(prior: float, f: tuple[float, float], c: float
                                            ) -> None:
    state = np.zeros((1, 1, 1), dtype=np.float64)
    state[0, 0, 0] = math.log(prior / (1 - prior))
    bayes(state, f[0], f[1], c)
    p_r = 0.5 + (c - 0.5) * (f[1] - f[0])  # Fig. 2: 0.5 the unknown level
    expected = p_r * prior / (p_r * prior + (1 - p_r) * (1 - prior))
    assert p_of(state) == pytest.approx(expected, rel=1e-8)


@given(st.lists(evidence, min_size=2, max_size=30), st.randoms())
def test_bayes_is_order_independent_without_decay(readings, shuffler) -> None:
    forward = BAYES.create(1, 1)
    for f_e, f_o in readings:
        bayes(forward, f_e, f_o)
    shuffled = list(readings)
    shuffler.shuffle(shuffled)
    other = BAYES.create(1, 1)
    for f_e, f_o in shuffled:
        bayes(other, f_e, f_o)
    # float32 sums of at most 30 terms of |logit| <= 2.95: rounding differs by < 1e-4
    assert other[0, 0, 0] == pytest.approx(forward[0, 0, 0], abs=1e-4)


def test_many_agreeing_readings_never_make_a_cell_certain() -> None:
    """Log-odds storage: 10,000 occupied readings leave P < 1, and emptiness still moves it."""
    state = BAYES.create(1, 1)
    for _ in range(10_000):
        bayes(state, 0.0, 1.0)
    high = float(state[0, 0, 0])
    assert math.isfinite(high) and high > 100
    bayes(state, 1.0, 0.0)
    assert state[0, 0, 0] < high


@given(st.floats(-50, 50), st.floats(0.0, 1.0))
def test_bayes_decay_is_the_papers_formula(log_odds: float, m: float) -> None:
    state = np.array([[[log_odds]]], dtype=np.float64)
    before = p_of(state)
    bayes_decay(state, 0, 0, m)
    assert p_of(state) == pytest.approx(before * m + 0.5 * (1 - m), abs=1e-12)


@given(st.floats(-1e6, 1e6), st.floats(0.0, 0.999))
def test_decay_keeps_bayes_off_zero_and_one(log_odds: float, m: float) -> None:
    state = np.array([[[log_odds]]], dtype=np.float32)
    bayes_decay(state, 0, 0, m)
    assert math.isfinite(state[0, 0, 0])
    assert abs(state[0, 0, 0]) <= 2 * math.atanh(m) * (1 + 1e-6) + 1e-6
    assert 0.0 < p_of(state) < 1.0


def test_bayes_decay_by_one_changes_nothing_even_for_a_certain_cell() -> None:
    state = np.array([[[40.0]]], dtype=np.float32)  # tanh(20) rounds to 1.0
    bayes_decay(state, 0, 0, 1.0)
    assert state[0, 0, 0] == 40.0


def test_addition_by_hand() -> None:
    state = ADDITION.create(1, 1)
    addition(state, 1.0, 0.5, 0.8)  # r_E = 0.8, r_O = 0.4
    assert state[:, 0, 0] == pytest.approx([0.8, 0.4])
    addition(state, 0.5, 0.0, 0.8)  # p_E = 0.8 + 0.4 - 0.32
    assert state[:, 0, 0] == pytest.approx([0.88, 0.4])
    addition_decay(state, 0, 0, 0.5)
    assert state[:, 0, 0] == pytest.approx([0.44, 0.2])
    assert ADDITION.occupancy(state)[0, 0] == pytest.approx(0.5 * (1 + 0.2 - 0.44))


@given(st.lists(evidence, min_size=1, max_size=50))
def test_addition_is_monotone_and_stays_below_one(readings) -> None:
    state = ADDITION.create(1, 1)
    before = state[:, 0, 0].copy()
    for f_e, f_o in readings:
        addition(state, f_e, f_o)
        now = state[:, 0, 0].copy()
        assert np.all(now >= before) and np.all(now <= 1.0)
        before = now


@given(st.lists(evidence, min_size=1, max_size=200), st.floats(0.05, 0.99))
def test_decay_keeps_addition_off_one(readings, m: float) -> None:
    """With decay m before each update, p <= c / (1 - m(1 - c)) < 1 (the fixed point for r = c)."""
    c = 0.95
    state = ADDITION.create(1, 1).astype(np.float64)
    for f_e, f_o in readings:
        addition_decay(state, 0, 0, m)
        addition(state, f_e, f_o, c)
    assert np.all(state[:, 0, 0] <= c / (1 - m * (1 - c)) + 1e-12)
    assert np.all(state[:, 0, 0] < 1.0)

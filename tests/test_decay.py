"""Decay toward unknown (§2.1): the multiplier m as a constant or f(d)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from sonarmap.config import DecayConfig, DecayKind
from sonarmap.decay import decay_multiplier, decay_parameters


def paper_f(d: float, sigma: float) -> float:
    return 1 - math.exp(-d * d / (2 * sigma * sigma)) / math.sqrt(2 * math.pi * sigma * sigma)


def test_no_decay_and_constant_decay() -> None:
    assert decay_parameters(DecayConfig()) == (0.0, 0.0)
    a, k = decay_parameters(DecayConfig(kind=DecayKind.CONSTANT, factor=0.9))
    for d2 in (0.0, 1.0, 100.0):
        assert decay_multiplier(d2, a, k) == pytest.approx(0.9)


@given(st.floats(0.0, 20.0), st.floats(1 / math.sqrt(2 * math.pi), 10.0))
def test_distance_decay_is_the_papers_f_where_that_is_a_probability(d: float, sigma: float
                                                                    ) -> None:
    a, k = decay_parameters(DecayConfig(kind=DecayKind.DISTANCE, sigma_m=sigma))
    assert decay_multiplier(d * d, a, k) == pytest.approx(paper_f(d, sigma), abs=1e-12)


@given(st.floats(0.0, 20.0), st.floats(0.01, 10.0))
def test_distance_decay_always_stays_in_zero_one(d: float, sigma: float) -> None:
    a, k = decay_parameters(DecayConfig(kind=DecayKind.DISTANCE, sigma_m=sigma))
    assert 0.0 <= decay_multiplier(d * d, a, k) <= 1.0


def test_small_sigma_forgets_completely_at_the_robot_and_nothing_far_away() -> None:
    sigma = 0.1  # the paper's f(0) would be 1 - 3.99 < 0
    assert paper_f(0.0, sigma) < 0
    a, k = decay_parameters(DecayConfig(kind=DecayKind.DISTANCE, sigma_m=sigma))
    assert decay_multiplier(0.0, a, k) == 0.0
    assert decay_multiplier(1.0, a, k) == pytest.approx(1.0)
    assert decay_multiplier(0.1**2, a, k) == pytest.approx(1 - math.exp(-0.5))

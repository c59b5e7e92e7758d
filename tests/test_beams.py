"""Beam models (§3) against values computed by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from sonarmap.beams import (
    BEAM_MODELS,
    angular,
    angular32,
    empty_region_end_m,
    exponential_emptiness,
    exponential_occupancy,
    quadratic_emptiness,
    quadratic_occupancy,
    safety_emptiness32,
    simplified_emptiness,
)
from sonarmap.config import BeamModelName

OMEGA = math.radians(30.0)


def test_angular_term_is_one_on_axis_and_zero_at_the_lobe_edge() -> None:
    assert angular(0.0, OMEGA) == 1.0
    assert angular(OMEGA / 4, OMEGA) == pytest.approx(0.75)  # 1 - (1/2)^2
    assert angular(-OMEGA / 4, OMEGA) == pytest.approx(0.75)
    assert angular(OMEGA / 2, OMEGA) == 0.0
    assert angular(OMEGA, OMEGA) == 0.0  # outside the lobe: 0, not negative


def test_quadratic_model_by_hand() -> None:
    # R = 2.1, ε = 0.1: the empty region ends at R - ε = 2.0
    assert quadratic_emptiness(0.0, 2.1, 0.1) == 1.0
    assert quadratic_emptiness(1.0, 2.1, 0.1) == pytest.approx(0.75)
    assert quadratic_emptiness(2.0, 2.1, 0.1) == pytest.approx(0.0)
    assert quadratic_emptiness(2.05, 2.1, 0.1) == 0.0
    assert quadratic_occupancy(2.1, 2.1, 0.1) == 1.0
    assert quadratic_occupancy(2.15, 2.1, 0.1) == pytest.approx(0.75)
    assert quadratic_occupancy(2.05, 2.1, 0.1) == pytest.approx(0.75)
    assert quadratic_occupancy(2.0, 2.1, 0.1) == pytest.approx(0.0)
    assert quadratic_occupancy(1.5, 2.1, 0.1) == 0.0
    assert quadratic_occupancy(2.3, 2.1, 0.1) == 0.0


def test_exponential_model_by_hand() -> None:
    # E_r(1) with R - ε = 2: (e^-1 - e^-2) / (1 - e^-2) = 0.268941...
    assert exponential_emptiness(1.0, 2.1, 0.1) == pytest.approx(0.2689414, rel=1e-6)
    assert exponential_emptiness(0.0, 2.1, 0.1) == pytest.approx(1.0)
    assert exponential_emptiness(2.0, 2.1, 0.1) == pytest.approx(0.0, abs=1e-15)
    assert exponential_emptiness(2.01, 2.1, 0.1) == 0.0
    assert simplified_emptiness(1.0, 2.1, 0.1) == pytest.approx(math.exp(-1))
    assert simplified_emptiness(2.0, 2.1, 0.1) == pytest.approx(math.exp(-2))
    assert simplified_emptiness(2.01, 2.1, 0.1) == 0.0
    # O_r weighted by 1/(R+1): R = 3 gives a peak of 1/4
    assert exponential_occupancy(3.0, 3.0, 0.1) == pytest.approx(0.25)
    assert exponential_occupancy(3.05, 3.0, 0.1) == pytest.approx(0.1875)
    assert exponential_occupancy(3.2, 3.0, 0.1) == 0.0


def test_a_reading_shorter_than_its_error_has_no_empty_region() -> None:
    for model in BEAM_MODELS.values():
        assert model.emptiness(0.0, 0.05, 0.1) == 0.0


def test_every_model_name_has_a_model() -> None:
    assert set(BEAM_MODELS) == set(BeamModelName)


def integral(f, lo: float, hi: float, n: int = 4001) -> float:
    xs = np.linspace(lo, hi, n)
    ys = np.array([f(x) for x in xs])
    return float(np.sum((ys[1:] + ys[:-1]) / 2 * np.diff(xs)))


@given(st.floats(0.3, 30.0))
def test_exponential_model_bounds_the_information_of_one_reading(r: float) -> None:
    """§3.2: the integrals of E_r and O_r stay below constants whatever R is.

    (∫ e^{-δ} over [0, R-ε] is 1 - e^{ε-R} < 1; the trapezoid rule overestimates
    this convex integrand by O(h²), hence the 1e-5.)"""
    assert integral(lambda d: exponential_emptiness(d, r, 0.1), 0, r) <= 1.0 + 1e-5
    assert integral(lambda d: simplified_emptiness(d, r, 0.1), 0, r) <= 1.0 + 1e-5
    assert integral(lambda d: exponential_occupancy(d, r, 0.1), r - 0.1, r + 0.1) <= 0.2 / 1.3


def test_quadratic_model_does_not_bound_it() -> None:
    """The motivation of §3.2: far readings of the quadratic model carry more emptiness."""
    near = integral(lambda d: quadratic_emptiness(d, 1.0, 0.1), 0, 1.0)
    far = integral(lambda d: quadratic_emptiness(d, 6.0, 0.1), 0, 6.0)
    assert far > 5 * near
    assert far == pytest.approx(2 / 3 * 5.9, rel=1e-4)  # ∫(1 - (δ/a)²) dδ over [0, a] = 2a/3


@pytest.mark.parametrize("model", list(BeamModelName))
def test_float32_forms_agree_with_the_formulas(model: BeamModelName) -> None:
    """The walker's float32 forms, inside the empty region and from δ - R, to 1e-6."""
    beam = BEAM_MODELS[model]
    f32 = np.float32
    for r in (0.2, 0.5, 2.1, 6.9):
        for d in np.linspace(0.0, r - 0.1, 37)[:-1]:  # [:-1]: rounding could leave the region
            assert beam.emptiness32(f32(d), f32(r), f32(0.1), f32(1.0)) == pytest.approx(
                beam.emptiness(float(f32(d)), float(f32(r)), float(f32(0.1))), abs=1e-6)
        for d in np.linspace(r - 0.12, r + 0.12, 37):
            assert beam.occupancy32(f32(d - r), f32(r), f32(0.1)) == pytest.approx(
                beam.occupancy(d, r, 0.1), abs=1e-6)
    assert angular32(f32(OMEGA / 4), f32(OMEGA)) == pytest.approx(angular(OMEGA / 4, OMEGA), abs=1e-6)
    assert safety_emptiness32(f32(1.0), f32(2.0), f32(0.1), f32(0.5)) == pytest.approx(
        math.exp(-2.0), rel=1e-6)
    assert empty_region_end_m(2.0, 0.1, 1.0, True) == pytest.approx(0.9)
    assert empty_region_end_m(2.0, 0.1, 1.0, False) == pytest.approx(1.9)

"""The vectorisable elementary functions against the math module, on their stated domains."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sonarmap.vecmath import (
    atanh2,
    atanh2_32,
    bearing,
    bearing_of_half_tangent32,
    exp_neg,
    exp_neg32,
    mantissa_exponent32,
    prefer_widest_vectors,
    two_quotients32,
)

X = np.linspace(0.0, 60.0, 6001)
Z = np.linspace(-0.98, 0.98, 4001)
THETA = np.linspace(-math.pi / 4, math.pi / 4, 4001)


@njit  # no cache: numba would not see edits of the vecmath functions it inlines
def compiled(x, z, theta):  # type: ignore[no-untyped-def]
    out = np.empty((3, x.size))
    for k in range(x.size):
        out[0, k] = exp_neg(x[k])
        out[1, k] = atanh2(z[k % z.size])
        out[2, k] = bearing(math.sin(theta[k % theta.size]), math.cos(theta[k % theta.size]), 1.0)
    return out


def test_exp_neg_within_1e_10_relative() -> None:
    exact = np.exp(-np.minimum(X, 40.0))
    python = np.array([exp_neg(x) for x in X])
    assert np.max(np.abs(python - exact) / exact) < 1e-10
    assert np.max(np.abs(compiled(X, Z, THETA)[0] - exact) / exact) < 1e-10


def test_atanh2_within_1e_8_absolute() -> None:
    exact = 2.0 * np.arctanh(Z)
    assert np.max(np.abs(np.array([atanh2(z) for z in Z]) - exact)) < 1e-8
    got = compiled(np.zeros(Z.size), Z, THETA)[1]
    assert np.max(np.abs(got - exact)) < 1e-8


def test_bearing_within_1e_11_absolute_and_its_sign() -> None:
    got = np.array([bearing(math.sin(t), math.cos(t), 1.0) for t in THETA])
    assert np.max(np.abs(got - THETA)) < 1e-11
    assert np.max(np.abs(compiled(np.zeros(THETA.size), Z, THETA)[2] - THETA)) < 1e-11
    assert bearing(1.0, 1.0, math.sqrt(2.0)) > 0 > bearing(-1.0, 1.0, math.sqrt(2.0))


@njit  # no cache: numba would not see edits of the vecmath functions it inlines
def compiled32(x, z, theta):  # type: ignore[no-untyped-def]
    out = np.empty((3, x.size), dtype=np.float32)
    for k in range(x.size):
        out[0, k] = exp_neg32(x[k])
        out[1, k] = atanh2_32(z[k])
        out[2, k] = bearing_of_half_tangent32(np.float32(math.tan(0.5 * theta[k])))
    return out


def test_float32_forms_within_their_bounds_compiled_and_in_python() -> None:
    x, z = X.astype(np.float32), Z.astype(np.float32)
    got = compiled32(x, np.resize(z, x.size), np.resize(THETA, x.size))
    exact = np.exp(-np.minimum(x.astype(np.float64), 40.0))
    assert np.max(np.abs(got[0] - exact) / exact) < 2e-7
    # against the exact function of the float32 argument
    assert np.max(np.abs(got[1, :Z.size] - 2.0 * np.arctanh(z.astype(np.float64)))) < 5e-7
    assert np.max(np.abs(got[2, :THETA.size] - THETA)) < 3e-7
    assert [exp_neg32(v) for v in x[::97]] == list(got[0, ::97])
    assert [atanh2_32(v) for v in z[::97]] == list(got[1, :Z.size:97])


@njit
def compiled_split(x):  # type: ignore[no-untyped-def]
    out = np.empty((2, x.size), dtype=np.float32)
    for k in range(x.size):
        out[0, k], out[1, k] = mantissa_exponent32(x[k])
    return out


def test_mantissa_exponent32_is_exact_and_in_its_interval() -> None:
    x = np.concatenate([np.geomspace(1e-30, 1e30, 2001), np.nextafter(np.sqrt([0.5, 2.0]), 0),
                        np.sqrt([0.5, 2.0]), [1.0, 2.0, 0.5]]).astype(np.float32)
    mantissa, exponent = compiled_split(x)
    assert np.all(mantissa >= np.float32(np.sqrt(0.5))) and np.all(mantissa < np.sqrt(2.0))
    assert np.all(exponent == np.round(exponent))
    assert np.array_equal(np.ldexp(mantissa.astype(np.float64), exponent.astype(int)), x)
    python = np.array([mantissa_exponent32(v) for v in x[::37]], dtype=np.float32).T
    assert np.array_equal(python, np.stack([mantissa[::37], exponent[::37]]))


@njit
def compiled_quotients(a, b, c, d):  # type: ignore[no-untyped-def]
    out = np.empty((2, a.size), dtype=np.float32)
    for k in range(a.size):
        out[0, k], out[1, k] = two_quotients32(a[k], b[k], c[k], d[k])
    return out


def test_two_quotients32_within_2_5e_7_relative_and_at_a_zero_divisor() -> None:
    rng = np.random.default_rng(7)
    # the walker's ranges: |cross| <= δ, δ + dot in (0, 2δ], δ² - R², δ + R, for δ, R up to 10 m
    a, b, c, d = (rng.uniform(lo, hi, 20_000).astype(np.float32)
                  for lo, hi in ((-10.0, 10.0), (1e-3, 20.0), (-100.0, 100.0), (0.05, 20.0)))
    got = compiled_quotients(a, b, c, d)
    for quotient, (num, den) in zip(got, ((a, b), (c, d)), strict=True):
        exact = num.astype(np.float64) / den.astype(np.float64)
        assert np.max(np.abs(quotient - exact) / np.abs(exact)) < 2.5e-7
    assert [two_quotients32(a[k], b[k], c[k], d[k]) for k in range(0, a.size, 997)] == [
        tuple(got[:, k]) for k in range(0, a.size, 997)]
    # the cell at the transducer: cross = dot = δ = 0, δ² - R² = -R², δ + R = R
    f32 = np.float32
    assert compiled_quotients(*(np.array([v], dtype=np.float32) for v in (0.0, 0.0, -4.0, 2.0))
                              )[:, 0].tolist() == [0.0, -2.0]
    assert two_quotients32(f32(0.0), f32(0.0), f32(0.0), f32(0.0)) == (0.0, 0.0)


@njit
def widest_sum(x):  # type: ignore[no-untyped-def]
    prefer_widest_vectors()
    total = np.float32(0.0)
    for v in x:
        total += v
    return total


def test_prefer_widest_vectors_marks_its_caller_and_changes_no_result() -> None:
    x = np.arange(100, dtype=np.float32)
    assert widest_sum(x) == np.float32(4950.0)
    (llvm_ir,) = widest_sum.inspect_llvm().values()
    assert '"prefer-vector-width"="512"' in llvm_ir

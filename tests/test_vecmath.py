"""The vectorisable elementary functions against the math module, on their stated domains."""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sonarmap.vecmath import atanh2, bearing, exp_neg

X = np.linspace(0.0, 60.0, 6001)
Z = np.linspace(-0.98, 0.98, 4001)
THETA = np.linspace(-math.pi / 4, math.pi / 4, 4001)


@njit(cache=True)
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

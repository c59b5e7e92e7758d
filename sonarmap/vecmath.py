"""Elementary functions the compiler can vectorise, on the bounded domains the models need.

numba compiles ``math.exp``, ``math.atan2`` and ``math.atanh`` to calls into the
C library, one cell at a time; these versions use only +, ×, ÷ and √, which the
compiler turns into SIMD instructions, so the cone walker evaluates a whole beam
several cells per instruction.  Each reduces its argument by an exact identity,
then sums a short Taylor series; the error bounds below are checked in
``tests/test_vecmath.py`` against the ``math`` module.  They are plain Python as
well, and give the same values there.
"""

from __future__ import annotations

import math

from numba.extending import register_jitable

EXP_NEG_MAX_ARG = 40.0
"""e^{-x} is taken as e^{-40} (4e-18) beyond this: far below any evidence that matters."""

# Series coefficients, highest power first (Horner's scheme).
_EXP_SERIES = tuple(1.0 / math.factorial(k) for k in range(12, -1, -1))
_ATANH_SERIES = tuple(1.0 / (2 * k + 1) for k in range(12, -1, -1))
_ATAN_SERIES = tuple((-1.0) ** k / (2 * k + 1) for k in range(12, -1, -1))
# (13 terms each: the compiler unrolls loops this short, and only unrolled ones vectorise)


@register_jitable
def exp_neg(x: float) -> float:
    """e^{-x} for x >= 0, relative error < 1e-10.

    e^{-x} = (e^{-x/64})^64: the series of e^{-y} to y^12 on y = x/64 <= 0.625,
    then six squarings.
    """
    y = -min(x, EXP_NEG_MAX_ARG) * (1.0 / 64.0)
    p = 0.0
    for coefficient in _EXP_SERIES:
        p = p * y + coefficient
    for _ in range(6):
        p = p * p
    return p


@register_jitable
def atanh2(z: float) -> float:
    """2·atanh(z) = ln((1+z)/(1-z)) for |z| <= 0.98, absolute error < 1e-8.

    atanh(z) = 2·atanh(z / (1 + √(1 - z²))) applied twice brings |z| below
    tanh(atanh(0.98)/4) = 0.52, where the series z + z³/3 + ... + z²⁵/25 suffices.
    (|z| = 2c - 1 <= 0.98 for the largest allowed confidence c = 0.99.)
    """
    for _ in range(2):
        z = z / (1.0 + math.sqrt(1.0 - z * z))
    u = z * z
    s = 0.0
    for coefficient in _ATANH_SERIES:
        s = s * u + coefficient
    return 8.0 * z * s


@register_jitable
def bearing(cross: float, dot: float, dist: float) -> float:
    """θ = atan2(cross, dot) for |θ| <= 45°, absolute error < 1e-11.

    With dist = √(cross² + dot²): t = tan(θ/2) = cross/(dist + dot) has
    |t| <= tan(22.5°) = 0.415, where atan's series to t²⁵ suffices.  The beam
    models ask only for bearings inside the lobe, |θ| <= ω/2 < 45°.
    """
    t = cross / max(dist + dot, 1e-300)
    u = t * t
    s = 0.0
    for coefficient in _ATAN_SERIES:
        s = s * u + coefficient
    return 2.0 * t * s

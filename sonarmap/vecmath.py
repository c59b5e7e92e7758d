"""Elementary functions the compiler can vectorise, on the bounded domains the models need.

numba compiles ``math.exp``, ``math.atan2`` and ``math.atanh`` to calls into the
C library, one cell at a time; these versions use only +, ×, ÷ and √, which the
compiler turns into SIMD instructions, so the cone walker evaluates a whole beam
several cells per instruction.  Each reduces its argument by an exact identity,
then sums a short series (Taylor's, or a minimax polynomial for the float32 forms); the
error bounds below are checked in
``tests/test_vecmath.py`` against the ``math`` module.  They are plain Python as
well, and give the same values there.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from llvmlite import ir
from numba.core import types
from numba.extending import intrinsic, overload, register_jitable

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


# Single precision: the walker evaluates a beam's evidence in float32, twice the lanes per
# instruction and a divider several times faster than float64's.  The bit-level identities
# (x = m·2^e) need a bitcast, an LLVM no-op numba has no public spelling for.
F32 = np.float32
Float32 = Any
"""A float32 scalar: numba's in compiled code, numpy's in Python (typed loosely for mypy)."""
_LOG2E = F32(1.0 / math.log(2.0))
_LN2_HI = F32(0.693359375)  # 9 significant bits: n·_LN2_HI is exact for |n| < 2^15
_LN2_LO = F32(math.log(2.0) - 0.693359375)
# Minimax polynomials on the reduced domains |r| <= ln(2)/2 and |t| <= tan(π/8): float32
# accuracy in 5 and 4 terms where the Taylor series needs 9 (the walker's loops are bound by
# their arithmetic).  atan's is Cephes' atanf (S. L. Moshier); exp's P in
# e^y = 1 + y + y²·P(y) is fitted for relative error (Lawson's iteration), 3.9e-9 with these
# float32 coefficients, where Cephes' expf spends a sixth term on 1.1e-9, both far below
# the float32 rounding of the result.
_EXP_POLY_32 = tuple(F32(c) for c in (1.3814563e-3, 8.3687017e-3, 4.1668389e-2, 1.6666521e-1,
                                      4.9999994e-1))
_ATAN_POLY_32 = tuple(F32(c) for c in (8.05374449538e-2, -1.38776856032e-1, 1.99777106478e-1,
                                       -3.33329491539e-1))
# 2·atanh(s) = s·(2 + s²·Q(s²)) on |s| <= 1/3, Q of degree 3 fitted minimax (Lawson's
# iteration) for absolute error: 2.7e-9 with these float32 coefficients, far below the
# float32 rounding of the result (degree 2 gives 8.5e-8 and raised the function's measured
# error from 2.2e-7 to 3.3e-7).
_ATANH_POLY_32 = tuple(F32(c) for c in (0.28428231, 0.27906744, 0.40028282, 0.66666272, 2.0))
_ROOT_HALF_BITS = np.int32(0x3F3504F3)
"""The bits of float32 √½ (0.70710677)."""


def float32_from_bits(bits: Any) -> Float32:
    """The float32 whose IEEE 754 bits are the low 32 of the integer ``bits``."""
    return np.uint32(int(bits) & 0xFFFFFFFF).view(np.float32)


def bits_of_float32(x: Float32) -> Any:
    """The IEEE 754 bits of the float32 ``x``, as an int32."""
    return np.float32(x).view(np.int32)


@intrinsic
def _bitcast_to_float32(typingctx: Any, bits: Any) -> Any:
    # numba widens integer arithmetic to 64 bits: the low 32 are the float's
    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        low = builder.trunc(args[0], ir.IntType(32)) if bits.bitwidth > 32 else args[0]
        return builder.bitcast(low, ir.FloatType())
    return types.float32(bits), codegen


@intrinsic
def _bitcast_to_int32(typingctx: Any, x: Any) -> Any:
    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        return builder.bitcast(args[0], ir.IntType(32))
    return types.int32(types.float32), codegen


def mantissa_exponent32(x: Float32) -> tuple[Float32, Float32]:
    """(m, e) with x = m·2^e, m in [√½, √2), for a positive normal float32 x; e as a float32.

    Read from the bits offset by those of √½ (:data:`_ROOT_HALF_BITS`), so m needs no
    comparison: Cephes' reduction for a logarithm.
    """
    offset = int(bits_of_float32(x)) - int(_ROOT_HALF_BITS)
    return (float32_from_bits((offset & 0x7FFFFF) + int(_ROOT_HALF_BITS)),
            F32(offset >> 23))


@intrinsic
def _mantissa_exponent32(typingctx: Any, x: Any) -> Any:
    # in 32-bit integers: numba's own int32 arithmetic is done in int64, which the
    # vectorised loop paid for in sign extensions (vpmovsxdq) and an int64 conversion
    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        int32 = ir.IntType(32)
        root_half = ir.Constant(int32, int(_ROOT_HALF_BITS))
        offset = builder.sub(builder.bitcast(args[0], int32), root_half)
        mantissa = builder.add(builder.and_(offset, ir.Constant(int32, 0x7FFFFF)), root_half)
        exponent = builder.sitofp(builder.ashr(offset, ir.Constant(int32, 23)), ir.FloatType())
        return context.make_tuple(builder, signature.return_type,
                                  (builder.bitcast(mantissa, ir.FloatType()), exponent))
    pair: Any = types.UniTuple
    return pair(types.float32, 2)(types.float32), codegen


@overload(mantissa_exponent32)
def _mantissa_exponent32_compiled(x: Any) -> Any:
    def compiled(x: Any) -> Any:
        return _mantissa_exponent32(x)  # type: ignore[call-arg]
    return compiled


@overload(float32_from_bits)
def _float32_from_bits_compiled(bits: Any) -> Any:
    def compiled(bits: Any) -> Any:
        return _bitcast_to_float32(bits)  # type: ignore[call-arg]
    return compiled


@overload(bits_of_float32)
def _bits_of_float32_compiled(x: Any) -> Any:
    def compiled(x: Any) -> Any:
        return _bitcast_to_int32(x)  # type: ignore[call-arg]
    return compiled


@intrinsic
def prefer_widest_vectors(typingctx: Any) -> Any:
    """Let the compiler vectorise the calling function with the CPU's widest vectors.

    LLVM tunes for 256-bit vectors on AVX-512 processors (some lower their clock for 512-bit
    work) unless a function asks otherwise; the walker asks, and its loops then take 16
    float32 (8 float64) cells per instruction where 8 (4) was the limit: measured 0.99-1.18x
    at 0.02 m over the bench's 12 rows (1.05-1.18x for Bayes), with the same results to the
    bit (README, Performance).  Where the CPU has no vectors wider than 256 bits, the request
    changes nothing.  It marks the function whose code calls it (an intrinsic is emitted in
    place), so it must be called in the kernel's own body, not through a helper.
    (``prefer-vector-width`` is a string attribute, which llvmlite's set of function
    attributes does not list; it is added to the set directly, and not at all should that set
    change type: tests/test_vecmath.py would tell.)
    """
    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        attributes = builder.function.attributes
        if isinstance(attributes, set):  # should llvmlite's set change, the code is only slower
            set.add(attributes, '"prefer-vector-width"="512"')
        return context.get_dummy_value()
    return types.none(), codegen


@register_jitable
def horner32(coefficients: Any, x: Float32) -> Float32:
    """The polynomial of ``coefficients`` (highest power first) at x, by Horner's scheme.

    Started from the leading coefficient, not from 0·x + it: without the no-NaN and
    no-infinity assumptions the compiler must keep that product, one more multiply-add
    per polynomial per cell.
    """
    p = coefficients[0]
    for coefficient in coefficients[1:]:
        p = p * x + coefficient
    return p


@register_jitable
def exp_neg32(x: Float32) -> Float32:
    """e^{-x} in float32 for x >= 0, relative error < 2e-7.

    e^{-x} = 2^{-n}·e^{-r} with n the nearest integer to x/ln 2 and |r| <= ln(2)/2
    (Cody-Waite: ln 2 in two parts, so r is exact), e^{y} = 1 + y + y²·P(y) on y = -r
    with a degree-4 minimax P, and 2^{-n} built from its exponent bits.  x is
    capped at :data:`EXP_NEG_MAX_ARG`.
    """
    x = min(x, F32(EXP_NEG_MAX_ARG))
    n = np.int32(x * _LOG2E + F32(0.5))
    nf = F32(n)
    y = nf * _LN2_LO - (x - nf * _LN2_HI)
    p = horner32(_EXP_POLY_32, y)
    return (p * (y * y) + y + F32(1.0)) * float32_from_bits((np.int32(127) - n) << np.int32(23))


@register_jitable
def two_quotients32(a: Float32, b: Float32, c: Float32, d: Float32) -> tuple[Float32, Float32]:
    """(a/b, c/d) in float32 with one division, for b, d >= 0; relative error < 2.5e-7 each.

    r = 1/(b·d), then a/b = a·d·r and c/d = c·b·r: four roundings each (< 4·2^-24), where
    two divisions give one each but cost a division's throughput more (the walker's loops
    are bound by their divisions and square roots as much as by their other arithmetic).
    b and d are raised to 1e-18 first, so that neither quotient is 0·∞ when b or d is 0 (the
    cell at the transducer: a/b is then 0 for a = 0, and c/d stays c/d); their product then
    stays above float32's smallest normal number.
    """
    b = max(b, F32(1e-18))
    d = max(d, F32(1e-18))
    r = F32(1.0) / (b * d)
    return a * (d * r), c * (b * r)


@register_jitable
def bearing_of_half_tangent32(t: Float32) -> Float32:
    """θ = 2·atan(t) in float32 for |t| <= tan(π/8) (|θ| <= 45°), absolute error < 3e-7.

    t = tan(θ/2) is cross/(dist + dot) for a point at distance dist whose cross and dot
    products with the beam's axis are cross and dot (as :func:`bearing`); atan t =
    t + t³·P(t²) with Cephes' degree-3 minimax P.
    """
    u = t * t
    p = horner32(_ATAN_POLY_32, u)
    return F32(2.0) * (t + t * u * p)


@register_jitable
def atanh2_32(z: Float32) -> Float32:
    """2·atanh(z) = ln((1+z)/(1-z)) in float32 for |z| <= 0.98, absolute error < 5e-7.

    With 1+z = a·2^i and 1-z = b·2^k, a and b in [√½, √2) (:func:`mantissa_exponent32`,
    no comparison or select), ln((1+z)/(1-z)) = (i-k)·ln 2 + ln(a/b), and
    ln(a/b) = 2·atanh(s), s = (a-b)/(a+b), |s| < 1/3, is 2s + s³·Q(s²) with a degree-3
    minimax Q: one division, where forming (1+z)/(1-z) first takes two.
    (Beyond the rounding of 1±z itself: 2/(1-z²) <= 50 times z's own rounding.)
    """
    a, i = mantissa_exponent32(F32(1.0) + z)
    b, k = mantissa_exponent32(F32(1.0) - z)
    e = i - k
    s = (a - b) / (a + b)
    u = s * s
    p = horner32(_ATANH_POLY_32, u)
    return e * _LN2_HI + (e * _LN2_LO + s * p)

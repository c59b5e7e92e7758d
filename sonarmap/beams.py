"""Beam models (§3): one reading R turned into emptiness f_E and occupancy f_O.

For a point at distance δ from the transducer and angle θ from the beam axis,
f_E(δ, θ) = E_r(δ)·An(θ) and f_O(δ, θ) = O_r(δ)·An(θ) (§3.1).  The models differ
only in the radial functions E_r and O_r, so a :class:`BeamModel` is that pair;
the angular term An is shared.  Every function here is a plain Python function
that numba can also compile (``register_jitable``), so the formulas can be
checked by hand in Python and are inlined into the cone walker of
:mod:`sonarmap.sweep`; e^{-x} comes from :mod:`sonarmap.vecmath` so that the
walker's loop over a beam's cells vectorises.

Units: δ, R and ε in metres, θ and ω in radians, as in the paper.  The
exponential functions use e^{-δ} with δ in metres, exactly as printed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from numba.extending import register_jitable

from sonarmap.config import BeamModelName
from sonarmap.vecmath import F32, Float32, exp_neg, exp_neg32

RadialFunction = Callable[[float, float, float], float]


@register_jitable(inline='always')
def angular(theta_rad: float, beam_width_rad: float) -> float:
    """An(θ) = 1 - (2θ/ω)² for |θ| <= ω/2, else 0 (§3.1)."""
    t = 2.0 * theta_rad / beam_width_rad
    return max(0.0, 1.0 - t * t)


@register_jitable(inline='always')
def quadratic_emptiness(delta_m: float, range_m: float, max_error_m: float) -> float:
    """E_r(δ) = 1 - (δ/(R-ε))² for δ in [0, R-ε], else 0 (§3.1)."""
    reach = range_m - max_error_m
    t = delta_m / max(reach, 1e-300)
    return 1.0 - t * t if delta_m <= reach else 0.0


@register_jitable(inline='always')
def quadratic_occupancy(delta_m: float, range_m: float, max_error_m: float) -> float:
    """O_r(δ) = 1 - ((δ-R)/ε)² for δ in [R-ε, R+ε], else 0 (§3.1)."""
    t = (delta_m - range_m) / max_error_m
    return max(0.0, 1.0 - t * t)


@register_jitable(inline='always')
def exponential_emptiness(delta_m: float, range_m: float, max_error_m: float) -> float:
    """E_r(δ) = (e^{-δ} - e^{ε-R}) / (1 - e^{ε-R}) for δ in [0, R-ε], else 0 (§3.2).

    Bounded information per reading: the integral of E_r over δ stays below a
    constant whatever R is.
    """
    reach = range_m - max_error_m
    floor = exp_neg(reach)
    value = (exp_neg(delta_m) - floor) / max(1.0 - floor, 1e-300)
    return value if delta_m <= reach else 0.0


@register_jitable(inline='always')
def simplified_emptiness(delta_m: float, range_m: float, max_error_m: float) -> float:
    """E_rs(δ) = e^{-δ} for δ in [0, R-ε], else 0: the simplified form of §3.2."""
    return exp_neg(delta_m) if delta_m <= range_m - max_error_m else 0.0


@register_jitable(inline='always')
def exponential_occupancy(delta_m: float, range_m: float, max_error_m: float) -> float:
    """O_r(δ) = 1/(R+1) · (1 - ((δ-R)/ε)²) for δ in [R-ε, R+ε], else 0 (§3.2)."""
    t = (delta_m - range_m) / max_error_m
    return max(0.0, 1.0 - t * t) / (range_m + 1.0)


@register_jitable(inline='always')
def safety_emptiness(delta_m: float, range_m: float, max_error_m: float, safe_radius_m: float,
                     confine: bool) -> float:
    """E_r(δ) = e^{-δ/M} for δ in [0, R-ε], else 0: the safety-circle model of §4.

    M is the minimum range over the half-scan (:mod:`sonarmap.heuristics.safety_circle`);
    it replaces the emptiness of whichever model is chosen, occupancy unchanged.
    With ``confine`` (beyond the paper) emptiness also ends at the circle, on
    [0, min(R, M) - ε]: the circle of radius M is the area §4 proves free, and
    e^{-δ/M} past it would let a too-long reading clear space behind a wall a
    little at a time, from every position that sees it.
    """
    end = min(range_m, safe_radius_m) if confine else range_m
    return exp_neg(delta_m / safe_radius_m) if delta_m <= end - max_error_m else 0.0


# The walker's single-precision forms of the same formulas (tests/test_beams.py checks
# them against the ones above).  Which cells lie in the empty region (δ <= R - ε, or the
# confined circle's min(R, M) - ε) the walker decides from the exact squared distance,
# so these give E_r inside the region only; O_r takes δ - R, which the walker computes
# without float32's cancellation (|δ - R| is tiny where O_r matters, δ itself is not).

@register_jitable(inline='always')
def angular32(theta_rad: Float32, beam_width_rad: Float32) -> Float32:
    """An(θ) of :func:`angular` in float32."""
    t = F32(2.0) * theta_rad / beam_width_rad
    return max(F32(0.0), F32(1.0) - t * t)


@register_jitable(inline='always')
def quadratic_emptiness32(delta_m: Float32, range_m: Float32, max_error_m: Float32,
                          safe_radius_m: Float32) -> Float32:
    """E_r of :func:`quadratic_emptiness` inside its empty region, float32."""
    t = delta_m / (range_m - max_error_m)
    return F32(1.0) - t * t


@register_jitable(inline='always')
def exponential_emptiness32(delta_m: Float32, range_m: Float32, max_error_m: Float32, safe_radius_m: Float32
                            ) -> Float32:
    """E_r of :func:`exponential_emptiness` inside its empty region, float32."""
    floor = exp_neg32(range_m - max_error_m)
    return (exp_neg32(delta_m) - floor) / (F32(1.0) - floor)


@register_jitable(inline='always')
def simplified_emptiness32(delta_m: Float32, range_m: Float32, max_error_m: Float32, safe_radius_m: Float32
                           ) -> Float32:
    """E_rs of :func:`simplified_emptiness` inside its empty region, float32."""
    return exp_neg32(delta_m)


@register_jitable(inline='always')
def safety_emptiness32(delta_m: Float32, range_m: Float32, max_error_m: Float32,
                       safe_radius_m: Float32) -> Float32:
    """e^{-δ/M} of :func:`safety_emptiness` inside its empty region, float32."""
    return exp_neg32(delta_m / safe_radius_m)


@register_jitable(inline='always')
def empty_region_end_m(range_m: float, max_error_m: float, safe_radius_m: float, confine: bool
                       ) -> float:
    """Where the empty region ends: R - ε, or min(R, M) - ε for the confined safety circle."""
    return (min(range_m, safe_radius_m) if confine else range_m) - max_error_m


@register_jitable(inline='always')
def quadratic_occupancy32(offset_m: Float32, range_m: Float32, max_error_m: Float32) -> Float32:
    """O_r of :func:`quadratic_occupancy` from δ - R, float32."""
    t = offset_m / max_error_m
    return max(F32(0.0), F32(1.0) - t * t)


@register_jitable(inline='always')
def exponential_occupancy32(offset_m: Float32, range_m: Float32, max_error_m: Float32) -> Float32:
    """O_r of :func:`exponential_occupancy` from δ - R, float32."""
    t = offset_m / max_error_m
    return max(F32(0.0), F32(1.0) - t * t) / (range_m + F32(1.0))


@dataclass(frozen=True)
class BeamModel:
    """A spatial interpretation model: the radial emptiness E_r and occupancy O_r.

    ``emptiness32`` and ``occupancy32`` are the walker's float32 forms of the same two.
    """

    emptiness: RadialFunction
    occupancy: RadialFunction
    emptiness32: Callable[[Float32, Float32, Float32, Float32], Float32]
    occupancy32: Callable[[Float32, Float32, Float32], Float32]


BEAM_MODELS: dict[BeamModelName, BeamModel] = {
    BeamModelName.QUADRATIC: BeamModel(quadratic_emptiness, quadratic_occupancy,
                                       quadratic_emptiness32, quadratic_occupancy32),
    BeamModelName.EXPONENTIAL: BeamModel(exponential_emptiness, exponential_occupancy,
                                         exponential_emptiness32, exponential_occupancy32),
    BeamModelName.EXPONENTIAL_SIMPLIFIED: BeamModel(simplified_emptiness, exponential_occupancy,
                                                    simplified_emptiness32, exponential_occupancy32),
}

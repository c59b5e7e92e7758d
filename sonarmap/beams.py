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
from sonarmap.vecmath import exp_neg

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


@dataclass(frozen=True)
class BeamModel:
    """A spatial interpretation model: the radial emptiness E_r and occupancy O_r."""

    emptiness: RadialFunction
    occupancy: RadialFunction


BEAM_MODELS: dict[BeamModelName, BeamModel] = {
    BeamModelName.QUADRATIC: BeamModel(quadratic_emptiness, quadratic_occupancy),
    BeamModelName.EXPONENTIAL: BeamModel(exponential_emptiness, exponential_occupancy),
    BeamModelName.EXPONENTIAL_SIMPLIFIED: BeamModel(simplified_emptiness, exponential_occupancy),
}

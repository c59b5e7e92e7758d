"""Decay toward unknown before each integration (§2.1, §2.2).

The paper multiplies old values by m before integrating a reading, m being a
constant or f(d) = 1 - e^{-d²/2σ²}/√(2πσ²), d the cell's distance to the robot.
Both are one formula here, m = 1 - a·e^{-d²·k}:

- constant m: a = 1 - m, k = 0;
- f(d): k = 1/(2σ²) and a = min(1, 1/√(2πσ²)).  The paper's amplitude
  1/√(2πσ²) exceeds 1 when σ < 1/√(2π) ≈ 0.399 m, which would make m negative
  near the robot, i.e. not a probability.  Capping a at 1 keeps m in [0, 1], is
  continuous in σ and d, and equals the paper's f(d) wherever that is valid;
  m = 0 means "forget this cell completely" (reset it to unknown).

Decay is applied to the cells a reading updates, just before its evidence is
integrated (see README, "Interpretation of the paper").
"""

from __future__ import annotations

import math

from numba.extending import register_jitable

from sonarmap.config import DecayConfig, DecayKind


def decay_parameters(config: DecayConfig) -> tuple[float, float]:
    """(a, k) of m = 1 - a·e^{-d²·k}; a = 0 means no decay."""
    if config.kind is DecayKind.NONE:
        return 0.0, 0.0
    if config.kind is DecayKind.CONSTANT:
        return 1.0 - config.factor, 0.0
    sigma = config.sigma_m
    return min(1.0, 1.0 / math.sqrt(2.0 * math.pi * sigma * sigma)), 1.0 / (2.0 * sigma * sigma)


@register_jitable
def decay_multiplier(dist_sq_m2: float, amplitude: float, inv_two_sigma_sq: float) -> float:
    """m = 1 - a·e^{-d²/2σ²} for a cell at squared distance d² from the robot (§2.1)."""
    return 1.0 - amplitude * math.exp(-dist_sq_m2 * inv_two_sigma_sq)

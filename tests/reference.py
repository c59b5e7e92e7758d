"""Slow, obviously correct formulas of the paper, to test the kernels against.

Written from the paper (§2.1, §2.2, §3.1, §3.2) without reusing sonarmap's own
functions: every cell of the grid is tested for lying in the beam, in float64.
"""

from __future__ import annotations

import math

import numpy as np


def emptiness(model: str, delta: float, r: float, eps: float, safe_radius: float = math.inf,
              confine: bool = False) -> float:
    """E_r of §3.1 / §3.2, or of the safety circle (§4) when a safe radius M is given."""
    if delta > r - eps or r - eps <= 0:
        return 0.0
    if safe_radius < math.inf:
        if confine and delta > safe_radius - eps:
            return 0.0
        return math.exp(-delta / safe_radius)
    if model == "quadratic":
        return 1 - (delta / (r - eps)) ** 2
    if model == "exponential":
        return (math.exp(-delta) - math.exp(eps - r)) / (1 - math.exp(eps - r))
    return math.exp(-delta)  # exponential_simplified


def occupancy(model: str, delta: float, r: float, eps: float) -> float:
    """O_r of §3.1 / §3.2."""
    if abs(delta - r) > eps:
        return 0.0
    o = 1 - ((delta - r) / eps) ** 2
    return o if model == "quadratic" else o / (r + 1)


def fuse_reference(state, origin_x, origin_y, res, readings, model, method, omega, eps, c,
                   decay_a=0.0, decay_k=0.0, confine=False):
    """Integrate ``readings`` (dicts with sx, sy, yaw, r, we, wo, rx, ry, m) into ``state``.

    ``state`` is a float64 array (layers, height, width): log-odds for "bayes",
    (p_E, p_O) for "addition".  Returns the number of cell updates.
    """
    cells = 0
    _, height, width = state.shape
    for rd in readings:
        r_max = rd["r"] + eps if rd["wo"] > 0 else rd["r"] - eps
        for j in range(height):
            for i in range(width):
                x = origin_x + (i + 0.5) * res
                y = origin_y + (j + 0.5) * res
                dx, dy = x - rd["sx"], y - rd["sy"]
                delta = math.hypot(dx, dy)
                theta = math.atan2(math.sin(math.atan2(dy, dx) - rd["yaw"]),
                                   math.cos(math.atan2(dy, dx) - rd["yaw"]))
                if delta > r_max or abs(theta) > omega / 2:
                    continue
                cells += 1
                an = 1 - (2 * theta / omega) ** 2
                fe = rd["we"] * an * emptiness(model, delta, rd["r"], eps, rd["m"], confine)
                fo = rd["wo"] * an * occupancy(model, delta, rd["r"], eps)
                m = 1 - decay_a * math.exp(-((x - rd["rx"]) ** 2 + (y - rd["ry"]) ** 2) * decay_k)
                if method == "bayes":
                    p_old = 1 / (1 + math.exp(-state[0, j, i]))
                    if decay_a > 0:
                        p_old = p_old * m + 0.5 * (1 - m)
                    p_r = 0.5 + (c - 0.5) * (fo - fe)
                    p_new = p_r * p_old / (p_r * p_old + (1 - p_r) * (1 - p_old))
                    state[0, j, i] = math.log(p_new / (1 - p_new))
                else:
                    for layer, f in ((0, fe), (1, fo)):
                        p = state[layer, j, i] * (m if decay_a > 0 else 1.0)
                        state[layer, j, i] = p + c * f - p * c * f
    return cells


def random_readings(rng: np.random.Generator, n: int, extent_m: float, safety: bool = False
                    ) -> list[dict]:
    """Readings from random poses inside a square [0, extent]^2; with ``safety`` each has an M."""
    out = []
    for _ in range(n):
        echo = rng.random() < 0.8
        out.append({
            "sx": rng.uniform(0.2, extent_m - 0.2), "sy": rng.uniform(0.2, extent_m - 0.2),
            "yaw": rng.uniform(-math.pi, math.pi), "r": rng.uniform(0.3, extent_m * 0.6),
            "we": 1.0 if echo else 0.5, "wo": 1.0 if echo else 0.0,
            "rx": rng.uniform(0, extent_m), "ry": rng.uniform(0, extent_m),
            "m": rng.uniform(0.2, 2.0) if safety else math.inf,
        })
    return out

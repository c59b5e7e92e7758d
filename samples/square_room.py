"""Write samples/square_room.csv: a robot circling a box in a 6 m x 4 m room.

A deliberately simple, seeded generator for the demo and the end-to-end tests:
diffuse walls only, the paper's ring (20 transducers 18 degrees apart, 30 degree
lobe, 0.2-7.0 m, interlaced firing).  Each reading is the nearest wall point
inside the lobe (the first echo of a diffuse wall), plus 1 cm Gaussian noise,
rounded to 1 cm; beyond 7 m there is no echo (an empty range).  The real
simulator, with specular walls and multiple reflections, is a separate issue.

Usage: python samples/square_room.py OUT.csv
"""

from __future__ import annotations

import math
import sys

import numpy as np

WALLS = [  # (x0, y0, x1, y1), metres: the room, then a 1 m x 0.6 m box
    (0.0, 0.0, 6.0, 0.0), (6.0, 0.0, 6.0, 4.0), (6.0, 4.0, 0.0, 4.0), (0.0, 4.0, 0.0, 0.0),
    (2.5, 1.7, 3.5, 1.7), (3.5, 1.7, 3.5, 2.3), (3.5, 2.3, 2.5, 2.3), (2.5, 2.3, 2.5, 1.7),
]
WAYPOINTS = [(1.0, 1.0), (5.0, 1.0), (5.0, 3.0), (1.0, 3.0), (1.0, 1.0)]
COUNT, SPACING, LOBE, RADIUS = 20, math.radians(18.0), math.radians(30.0), 0.2
MAX_RANGE, MIN_RANGE = 7.0, 0.2
STEP_M, ROUND_S = 0.05, 0.1  # robot advance and time per firing round
RAYS = 61  # rays sampled across the lobe


def first_echo(x: float, y: float, yaw: float) -> float:
    """Nearest wall distance over the lobe's rays, or inf."""
    best = math.inf
    for offset in np.linspace(-LOBE / 2, LOBE / 2, RAYS):
        dx, dy = math.cos(yaw + offset), math.sin(yaw + offset)
        for x0, y0, x1, y1 in WALLS:
            ex, ey = x1 - x0, y1 - y0
            det = dx * -ey - dy * -ex
            if abs(det) < 1e-12:
                continue
            t = ((x0 - x) * -ey - (y0 - y) * -ex) / det
            s = (dx * (y0 - y) - dy * (x0 - x)) / det
            if t > 0 and 0 <= s <= 1:
                best = min(best, t)
    return best


def poses() -> list[tuple[float, float, float]]:
    out = []
    for (xa, ya), (xb, yb) in zip(WAYPOINTS, WAYPOINTS[1:], strict=False):
        heading = math.atan2(yb - ya, xb - xa)
        steps = round(math.hypot(xb - xa, yb - ya) / STEP_M)
        out += [(xa + (xb - xa) * k / steps, ya + (yb - ya) * k / steps, heading)
                for k in range(steps)]
    return out


def main(path: str) -> None:
    rng = np.random.default_rng(2)
    lines = ["# samples/square_room.csv, written by samples/square_room.py (seed 2)",
             "time,x,y,theta,sensor,range"]
    for n, (x, y, theta) in enumerate(poses()):
        for sensor in range(n % 2, COUNT, 2):  # interlaced: even round, odd round, ...
            yaw = theta + sensor * SPACING
            sx, sy = x + RADIUS * math.cos(yaw), y + RADIUS * math.sin(yaw)
            r = first_echo(sx, sy, yaw) + rng.normal(0.0, 0.01)
            text = "" if r >= MAX_RANGE else f"{max(r, MIN_RANGE):.2f}"
            lines.append(f"{n * ROUND_S:.2f},{x:.3f},{y:.3f},{theta:.4f},{sensor},{text}")
    with open(path, "w", encoding="utf-8") as handle:
        handle.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main(sys.argv[1])

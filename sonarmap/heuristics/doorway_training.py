"""Learning the doorway thresholds max_angle and max_dist from labelled scans (§5).

"These threshold constants can be obtained via training data incorporating
normal wall (diffuse reflectivity ...), smooth wall (specular reflectivity ...)
and normal walls with door in it" (§5).  The labelled scans here are simulated:
each world file (:mod:`sonarmap.world`) knows its walls, their surfaces and its
doorways, and :func:`sonarmap.simulate.simulate` fires the ring along its
trajectory with several seeds.  Every reading with a complete five-reading
window (either of its two, :class:`~sonarmap.heuristics.doorway.ScanWindows`)
is a labelled example.

What counts (the benchmark's and the training's definitions):

* a reading **points through** a doorway when d3's beam axis, up to its range
  (or the maximum range without an echo), crosses one of the world's doorway
  segments;
* it **looks through** it when, besides, its range reaches beyond the doorway
  segment by more than ε (``sensors.max_error_m``; no echo reaches beyond):
  the reading is evidence of open space behind the door line, which is what
  §5's test can recognise.  A reading that points through but stops within ε
  of the line heard the wall beside the opening (the lobe is ω wide, a door
  under a metre) and is evidence of a wall there;
* per reading, a recognition is **true** when it looks through a doorway and
  **false** when it does not even point through one (one that points through
  but stops within ε of the line is neither: the §5 test's depth condition
  makes it rare); a reading that looks through a doorway and is not
  recognised is **missed**;
* per doorway, recognitions are clustered as ``detect-doors`` does
  (:mod:`sonarmap.doorways`); a cluster of at least ``doorway.min_sightings``
  recognitions is a found doorway; one within :data:`MATCH_M` of a doorway
  segment, with at least one of its recognitions pointing through that doorway,
  is **true** (finds that doorway), any other **false** (recognitions of a wall
  beside a door are no finding of it); a doorway some reading of the run looks
  through but no true cluster found is **missed**.
  Each simulated run is one map: counts are summed over runs.

Seeds ``0 .. n-1`` (added to each world's own seed) make the examples; the
first ``n - held_out`` train, the last ``held_out`` test.  Training tries every
max_angle in 1°..45° (1° steps) and max_dist in 0.02..1.00 m (0.02 m steps)
and keeps the pair with the best F1 score per doorway, ties broken by the F1
per reading, then by the smaller thresholds (the stricter detector); the
held-out seeds give its precision and recall, per reading and per doorway.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from sonarmap.batch import DoorwayReadings, transducer_poses
from sonarmap.config import Config, DoorwayConfig
from sonarmap.doorways import cluster_doorways
from sonarmap.heuristics.doorway import ScanWindows, doorway_windows
from sonarmap.simulate import simulate
from sonarmap.world import World

ANGLES_DEG = np.arange(1.0, 46.0, 1.0)
MATCH_M = 0.5  # a recognised doorway this close to a true one found it
DISTS_M = np.round(np.arange(0.02, 1.0001, 0.02), 2)


@dataclass(frozen=True)
class Examples:
    """Labelled five-reading scans: their features, and where d3 points and looks through a doorway."""

    candidates: ScanWindows
    door: npt.NDArray[np.bool_]  # points through a doorway (module docstring)
    pointed: npt.NDArray[np.int64]  # which of ``doorways_m`` it points through; -1: none
    through: npt.NDArray[np.bool_]  # looks through one
    doorways_m: tuple[tuple[tuple[float, float], tuple[float, float]], ...]  # the world's
    seen: npt.NDArray[np.bool_]  # which of those some reading of the run looks through


@dataclass(frozen=True)
class Counts:
    """Detections against labels."""

    true_positives: int
    false_positives: int
    false_negatives: int

    @property
    def precision(self) -> float | None:
        found = self.true_positives + self.false_positives
        return self.true_positives / found if found else None

    @property
    def recall(self) -> float | None:
        doors = self.true_positives + self.false_negatives
        return self.true_positives / doors if doors else None

    @property
    def f1(self) -> float:
        both = 2 * self.true_positives + self.false_positives + self.false_negatives
        return 2 * self.true_positives / both if both else 0.0


def crossing_m(sx: npt.NDArray[np.float64], sy: npt.NDArray[np.float64],
               ux: npt.NDArray[np.float64], uy: npt.NDArray[np.float64],
               segment: tuple[tuple[float, float], tuple[float, float]]) -> npt.NDArray[np.float64]:
    """Distance along each ray s + t·u (t >= 0, u a unit vector) to ``segment``; +inf if it misses."""
    (cx, cy), (dx, dy) = segment
    ex, ey = dx - cx, dy - cy
    wx, wy = cx - sx, cy - sy
    denominator = ux * ey - uy * ex
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (wx * ey - wy * ex) / denominator
        s = (wx * uy - wy * ux) / denominator
    hit = (denominator != 0) & (t >= 0) & (s >= 0) & (s <= 1)
    return np.where(hit, t, np.inf)


def examples(world: World, config: Config, seed: int) -> Examples:
    """The labelled scans of one simulated run of ``world``."""
    log = simulate(world, config.sensors, seed).log
    x, y, yaw, position, count = transducer_poses(log, config.sensors)
    sensors = config.sensors
    candidates = doorway_windows(log.time_s, position, count, x, y, yaw, log.range_m,
                                 sensors.max_range_m, sensors.beam_width_rad,
                                 config.safety_circle.window_s, config.doorway.min_depth_m)
    reach = np.where(np.isfinite(log.range_m) & (log.range_m > 0),
                     np.minimum(log.range_m, sensors.max_range_m), sensors.max_range_m)
    ux, uy = np.cos(yaw), np.sin(yaw)
    door = np.zeros(len(log), dtype=bool)
    pointed = np.full(len(log), -1, dtype=np.int64)
    through = np.zeros(len(log), dtype=bool)
    seen = []
    for number, segment in enumerate(world.doorways_m):
        t = crossing_m(x, y, ux, uy, segment)
        points = (t <= reach) & candidates.valid
        door |= points
        pointed[points] = number
        looks = (t + sensors.max_error_m < reach) & candidates.valid
        through |= looks
        seen.append(bool(looks.any()))
    return Examples(candidates, door, pointed, through, world.doorways_m,
                    np.array(seen, dtype=bool))


def count(found: npt.NDArray[np.bool_], run: Examples) -> Counts:
    """Reading-level counts (module docstring)."""
    return Counts(int(np.count_nonzero(found & run.through)),
                  int(np.count_nonzero(found & ~run.door)),
                  int(np.count_nonzero(~found & run.through)))


def train(train_set: Sequence[Examples], base: DoorwayConfig) -> DoorwayConfig:
    """The thresholds with the best F1 on ``train_set`` (see the module docstring)."""
    best: tuple[tuple[float, float], DoorwayConfig] | None = None
    for angle in ANGLES_DEG:
        for dist in DISTS_M:
            trial = dataclasses.replace(base, max_angle_deg=float(angle), max_dist_m=float(dist))
            score = (evaluate_doorways(train_set, trial).f1, evaluate(train_set, trial).f1)
            if best is None or score > best[0]:
                best = (score, trial)
    assert best is not None
    return best[1]


def evaluate(test_set: Sequence[Examples], thresholds: DoorwayConfig) -> Counts:
    """Reading-level detections of ``thresholds`` on ``test_set``, summed."""
    return _summed([count(e.candidates.recognised(thresholds)[0], e) for e in test_set])


def evaluate_doorways(test_set: Sequence[Examples], thresholds: DoorwayConfig,
                      match_m: float = MATCH_M) -> Counts:
    """Doorway-level counts: recognitions clustered (:mod:`sonarmap.doorways`), see the module docstring."""
    totals = []
    for run in test_set:
        found, c = run.candidates.recognised(thresholds)
        n = int(np.count_nonzero(found))
        readings = DoorwayReadings(np.zeros(n), np.zeros(n, dtype=np.int64), c.point_x_m[found],
                                   c.point_y_m[found], c.alpha_deg[found], c.beta_deg[found],
                                   c.d_m[found], c.wall_yaw_rad[found], np.full(n, np.nan))
        index, clusters = cluster_doorways(readings, min_sightings=thresholds.min_sightings)
        pointed = run.pointed[found]
        hit = np.zeros(len(run.doorways_m), dtype=bool)
        false = 0
        for number, cluster in enumerate(clusters):
            near = np.array([_distance(cluster.x_m, cluster.y_m, s) < match_m
                             and bool(np.any(pointed[index == number] == j))
                             for j, s in enumerate(run.doorways_m)], dtype=bool)
            hit |= near
            false += not near.any()
        totals.append(Counts(int(np.count_nonzero(hit)), false,
                             int(np.count_nonzero(~hit & run.seen))))
    return _summed(totals)


def _summed(totals: Sequence[Counts]) -> Counts:
    return Counts(sum(c.true_positives for c in totals), sum(c.false_positives for c in totals),
                  sum(c.false_negatives for c in totals))


def _distance(x: float, y: float, segment: tuple[tuple[float, float], tuple[float, float]]
              ) -> float:
    """From point (x, y) to the nearest point of ``segment``."""
    (ax, ay), (bx, by) = segment
    dx, dy = bx - ax, by - ay
    t = max(0.0, min(1.0, ((x - ax) * dx + (y - ay) * dy) / max(dx * dx + dy * dy, 1e-300)))
    return math.hypot(x - ax - t * dx, y - ay - t * dy)

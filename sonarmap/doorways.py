"""Doorways from doorway readings: repeated detections of one doorway clustered into one (§5).

Each reading recognised as a doorway (:mod:`sonarmap.heuristics.doorway`) gives a
point B on the wall line in front of the opening.  Points closer than
``radius_m`` to each other, directly or through a chain of such points, belong
to one doorway (single linkage): its position is their mean, its count how
many readings saw it, and its extent the span of the points along the mean
wall direction.  A cluster of fewer than ``min_sightings`` readings
(``doorway.min_sightings``) is no doorway: a real doorway is recognised from
consecutive positions and scans, a coincidence of five echoes (a wall's end
beside an obstacle) seldom twice in the same place.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from sonarmap.batch import DoorwayReadings

CLUSTER_RADIUS_M = 0.6
"""Detections of one doorway fall within a door's width of each other (about 0.8-1 m)."""


@dataclass(frozen=True)
class Doorway:
    """One doorway: where, how often seen, and its extent along the wall."""

    x_m: float
    y_m: float
    count: int
    start_m: tuple[float, float]
    end_m: tuple[float, float]


def cluster_doorways(readings: DoorwayReadings, radius_m: float = CLUSTER_RADIUS_M,
                     min_sightings: int = 1) -> tuple[npt.NDArray[np.int64], list[Doorway]]:
    """The doorway index of every reading (-1: too few sightings), and the doorways, largest
    count first."""
    points = np.column_stack([readings.point_x_m, readings.point_y_m])
    parent = np.arange(len(points))

    def root(k: int) -> int:
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = int(parent[k])
        return k

    for k in range(len(points)):
        near = np.flatnonzero(np.hypot(*(points[k + 1:] - points[k]).T) < radius_m) + k + 1
        for j in near:
            parent[root(int(j))] = root(k)
    roots = np.array([root(k) for k in range(len(points))], dtype=np.int64)
    groups = sorted(set(roots.tolist()), key=lambda r: -int(np.count_nonzero(roots == r)))
    groups = [g for g in groups if np.count_nonzero(roots == g) >= min_sightings]
    index = np.full(len(points), -1, dtype=np.int64)
    doorways = []
    for number, group in enumerate(groups):
        members = roots == group
        index[members] = number
        doorways.append(_doorway(points[members], readings.wall_yaw_rad[members]))
    return index, doorways


def _doorway(points: npt.NDArray[np.float64], wall_yaw_rad: npt.NDArray[np.float64]) -> Doorway:
    centre = points.mean(axis=0)
    # the mean of directions taken modulo 180°: average the doubled angles
    yaw = 0.5 * np.arctan2(np.sin(2 * wall_yaw_rad).mean(), np.cos(2 * wall_yaw_rad).mean())
    along = np.array([np.cos(yaw), np.sin(yaw)])
    offsets = (points - centre) @ along
    start, end = centre + offsets.min() * along, centre + offsets.max() * along
    return Doorway(float(centre[0]), float(centre[1]), len(points),
                   (float(start[0]), float(start[1])), (float(end[0]), float(end[1])))

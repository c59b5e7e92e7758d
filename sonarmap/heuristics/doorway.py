"""Doorway detection from five consecutive readings (§5, Fig. 5).

The readings d1..d5 of five consecutive transducers of the ring (18° apart on
the paper's robot: 72° of horizon) end at echo points P1..P5.  With the *main
axis* the line of d3 (its transducer and its direction):

* α is the angle between the line P2-P4 and the main axis;
* β is the angle between the line P1-P5 and the main axis;
* d is the distance between A and B, where A is the intersection of the line
  P1-P5 with the main axis and B that of the line P2-P4.

A doorway is at d3 iff |α - 90°| < max_angle, |β - α| < max_angle and
|d| < max_dist (§5), and — a condition the paper implies but does not write —
d3 reaches beyond the wall the other four see by at least ``min_depth_m``:
d3 longer than the distance from its transducer to B plus that depth.  Without
it every flat wall seen squarely would be a "doorway"; the four neighbours
must have echoes, since a line needs its points.

A d3 with no echo (at or beyond max range) is no view through a doorway
(beyond the paper): one such reading cannot be told from a dropout, an echo
lost in front of the wall, and a dropout in front of a flat wall passes every
other test (README, Doorway benchmark, counts them on the simulated worlds).
What it costs: a doorway whose far side lies beyond max range is recognised
only from readings that hear something behind it (a jamb's side, a wall
further in).

Where the echo points lie (beyond the paper): a sonar reports the *first*
echo anywhere in its lobe (ω wide), not the one on its axis, so a reading of
R says the nearest surface is on the arc of radius R across the lobe.  A wall
touches that arc where the arc reaches furthest along the wall's normal: at
the normal's bearing when it lies inside the lobe, else at the lobe's edge
nearest to it.  Placing each echo on the axis instead pulls the points of the
outer transducers towards the robot (18° off a square wall, the axis point
of a ±15° lobe is at cos 18°/cos 3° = 0.95 of the wall's distance, 36° off at
cos 36°/cos 21° = 0.87), so that on a plain flat wall d was about -0.086 × its
distance.  :func:`place_on_arcs` therefore places P2, P4 (and P1, P5) where
the wall through them would touch their arcs, by fixed-point iteration from
the axis points: a flat wall at any tilt is the fixed point, its points then
exactly on it, so α, β and d are those of the wall itself.

Angles are measured counter-clockwise from the main axis to the line drawn from
the clockwise point to the counter-clockwise one (P2 to P4, P1 to P5), in
[0°, 180°): a wall square to d3 gives α = β = 90°, and walls tilted opposite
ways give angles on opposite sides of 90°.  "Consecutive" is the ring's
angular order (any count and spacing; five readings unevenly spaced, or
spanning half a turn or more, are not consecutive: a transducer missing from
the log, or the open ends of a partial ring), and the five readings are those
of one scan: each neighbour's reading nearest in time to d3 within
``window_s``, as for the safety circle
(:mod:`sonarmap.heuristics.safety_circle`), each point placed in the world
where its reading was taken.  A neighbour's reading without an echo is passed
over for that transducer's next nearest one (beyond the paper): a lost echo
says nothing about the wall, and the line needs the point.

Each reading is d3 of two windows (beyond the paper): with interlaced firing
its round makes one scan with the round before and another with the round
after, and a moving robot sees the wall and the jambs differently from the
two.  The first window takes each neighbour's reading nearest in time, the
second its reading on the other side of d3 in time where there is one within
``window_s`` (with every reading of a round stamped alike, the neighbours of
d3's own round are the same in both).  A reading is a doorway when either
window passes the test (:class:`ScanWindows`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numba
import numpy as np
import numpy.typing as npt
from numba.extending import register_jitable

from sonarmap.config import DoorwayConfig

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]


@register_jitable
def _axis_crossing(px: float, py: float, qx: float, qy: float, sx: float, sy: float,
                   ux: float, uy: float) -> tuple[float, float]:
    """(t, angle_deg) of the line p-q: it crosses the axis s + t·u at t, at that angle to u."""
    vx, vy = qx - px, qy - py
    angle = math.degrees(math.atan2(ux * vy - uy * vx, ux * vx + uy * vy)) % 180.0
    denominator = ux * vy - uy * vx  # cross(u, v): zero when the line runs along the axis
    if abs(denominator) < 1e-12:
        return math.inf, angle
    return ((px - sx) * vy - (py - sy) * vx) / denominator, angle


ARC_ITERATIONS = 6  # the points move by less than a millimetre after 3 or 4 on the shipped worlds


@register_jitable
def place_on_arcs(px: FloatArray, py: FloatArray, sx: FloatArray, sy: FloatArray,
                  yaw: FloatArray, range_m: FloatArray, half_width_rad: FloatArray, i: int,
                  j: int) -> None:
    """Move echo points i and j (in place) to where the wall through them touches their arcs.

    Point k's arc: radius ``range_m[k]`` about (sx[k], sy[k]), across yaw[k] ± half_width_rad[k].
    The wall's normal is taken facing away from the transducers; see the module docstring.
    An iteration that moves neither point ends them (those left would repeat it).
    """
    for _ in range(ARC_ITERATIONS):
        before = (px[i], py[i], px[j], py[j])
        nx, ny = py[i] - py[j], px[j] - px[i]  # perpendicular to the line i-j
        length = math.sqrt(nx * nx + ny * ny)
        if length < 1e-12:
            return
        if nx * (px[i] + px[j] - sx[i] - sx[j]) + ny * (py[i] + py[j] - sy[i] - sy[j]) < 0:
            nx, ny = -nx, -ny
        normal = math.atan2(ny, nx)
        for k in (i, j):
            off = (normal - yaw[k] + math.pi) % (2.0 * math.pi) - math.pi
            bearing = yaw[k] + min(max(off, -half_width_rad[k]), half_width_rad[k])
            px[k] = sx[k] + range_m[k] * math.cos(bearing)
            py[k] = sy[k] + range_m[k] * math.sin(bearing)
        if (px[i], py[i], px[j], py[j]) == before:
            return


@register_jitable
def doorway_features(px: FloatArray, py: FloatArray, sx: float, sy: float, ux: float, uy: float
                     ) -> tuple[float, float, float, float]:
    """(α°, β°, d m, t_B m) of echo points P1..P5 (arrays of 5) about the axis s + t·u.

    t_B is the distance along the main axis from d3's transducer to B.
    """
    t_b, alpha = _axis_crossing(px[1], py[1], px[3], py[3], sx, sy, ux, uy)
    t_a, beta = _axis_crossing(px[0], py[0], px[4], py[4], sx, sy, ux, uy)
    return alpha, beta, t_a - t_b, t_b


@numba.njit(cache=True, nogil=True)
def _all_features(readings, rows, ex, ey, sensor_x_m, sensor_y_m, yaw, reach, half_width,  # type: ignore[no-untyped-def]
                  out, wall_yaw):
    """out[k] = :func:`doorway_features` of reading k's five points, each on its arc
    (:func:`place_on_arcs`), for each k in ``readings``; wall_yaw[k] the direction P2-P4."""
    for k in readings:
        r = rows[k]
        px, py = ex[r], ey[r]
        sx, sy, yaws, sr, sh = sensor_x_m[r], sensor_y_m[r], yaw[r], reach[r], half_width[r]
        place_on_arcs(px, py, sx, sy, yaws, sr, sh, 1, 3)
        place_on_arcs(px, py, sx, sy, yaws, sr, sh, 0, 4)
        out[k] = doorway_features(px, py, sensor_x_m[k], sensor_y_m[k], math.cos(yaw[k]),
                                  math.sin(yaw[k]))
        wall_yaw[k] = math.atan2(py[3] - py[1], px[3] - px[1])


@numba.njit(cache=True, nogil=True)
def _scan_neighbours(time_s, ring_position, count, window_s, echo):  # type: ignore[no-untyped-def]
    """Both windows of every reading k (module docstring): (nearest, other_side), each row its
    own index and those of its four ring neighbours' readings with an echo (-1: none within
    ``window_s``).  nearest takes each neighbour's reading nearest in time; other_side, where the
    neighbour also has one on the other side of k in time within ``window_s``, that one.

    One sweep each way keeps, per reading, only its four neighbours' latest readings."""
    n = time_s.size
    before = np.full((n, 5), -1, dtype=np.int64)
    after = np.full((n, 5), -1, dtype=np.int64)
    latest = np.full(count, -1, dtype=np.int64)
    for k in range(n):
        if echo[k]:
            latest[ring_position[k]] = k
        for slot in (0, 1, 3, 4):
            before[k, slot] = latest[(ring_position[k] + slot - 2) % count]
    latest[:] = -1
    for k in range(n - 1, -1, -1):
        if echo[k]:
            latest[ring_position[k]] = k
        for slot in (0, 1, 3, 4):
            after[k, slot] = latest[(ring_position[k] + slot - 2) % count]
    nearest = np.full((n, 5), -1, dtype=np.int64)
    other_side = np.full((n, 5), -1, dtype=np.int64)
    for k in range(n):
        nearest[k, 2] = other_side[k, 2] = k
        for slot in (0, 1, 3, 4):
            best, gap = -1, window_s
            for j in (before[k, slot], after[k, slot]):
                if j >= 0 and abs(time_s[j] - time_s[k]) <= gap:
                    best, gap = j, abs(time_s[j] - time_s[k])
            nearest[k, slot] = best
            other = after[k, slot] if best == before[k, slot] else before[k, slot]
            if (best >= 0 and other >= 0 and abs(time_s[other] - time_s[k]) <= window_s
                    and (time_s[other] - time_s[k]) * (time_s[best] - time_s[k]) < 0):
                best = other
            other_side[k, slot] = best
    return nearest, other_side


@dataclass(frozen=True)
class DoorwayCandidates:
    """Every reading's features; ``detected`` where the thresholds call it a doorway."""

    alpha_deg: FloatArray
    beta_deg: FloatArray
    d_m: FloatArray
    point_x_m: FloatArray  # B, in the world
    point_y_m: FloatArray
    wall_yaw_rad: FloatArray  # direction of the line P2-P4, in the world
    distance_m: FloatArray  # t_B: from d3's transducer to B along its axis
    deeper: npt.NDArray[np.bool_]  # d3 has an echo beyond the wall by min_depth_m
    valid: npt.NDArray[np.bool_]  # all five readings present, the four neighbours with echoes

    def detected(self, thresholds: DoorwayConfig) -> npt.NDArray[np.bool_]:
        """The test of §5, with the depth condition (see the module docstring)."""
        return (self.valid & self.deeper
                & (np.abs(self.alpha_deg - 90.0) < thresholds.max_angle_deg)
                & (np.abs(self.beta_deg - self.alpha_deg) < thresholds.max_angle_deg)
                & (np.abs(self.d_m) < thresholds.max_dist_m))


@dataclass(frozen=True)
class ScanWindows:
    """Each reading's two five-reading windows (module docstring): ``nearest``, its neighbours'
    readings nearest in time, and ``other_side``, those on the other side of d3 in time."""

    nearest: DoorwayCandidates
    other_side: DoorwayCandidates

    @property
    def valid(self) -> npt.NDArray[np.bool_]:
        """Readings with at least one complete window."""
        return self.nearest.valid | self.other_side.valid

    def recognised(self, thresholds: DoorwayConfig) -> tuple[npt.NDArray[np.bool_],
                                                             DoorwayCandidates]:
        """Which readings are doorways in either window, and every reading's features: those of
        the nearest window unless only the other one recognises it."""
        nearest, other = self.nearest.detected(thresholds), self.other_side.detected(thresholds)
        use = other & ~nearest
        features = {field.name: np.where(use, getattr(self.other_side, field.name),
                                         getattr(self.nearest, field.name))
                    for field in dataclasses.fields(DoorwayCandidates)}
        return nearest | other, DoorwayCandidates(**features)


def doorway_windows(time_s: FloatArray, ring_position: IntArray, count: int,
                    sensor_x_m: FloatArray, sensor_y_m: FloatArray, sensor_yaw_rad: FloatArray,
                    range_m: FloatArray, max_range_m: float | FloatArray,
                    beam_width_rad: float | FloatArray, window_s: float,
                    min_depth_m: float) -> ScanWindows:
    """Both windows of every reading taken as d3 (:func:`doorway_candidates`, the same arguments)."""
    scan = _Scan.of(time_s, ring_position, count, sensor_x_m, sensor_y_m, sensor_yaw_rad, range_m,
                    max_range_m, beam_width_rad, window_s)
    nearest, other_side = (scan.candidates(rows, min_depth_m) for rows in scan.windows)
    return ScanWindows(nearest, other_side)


def doorway_candidates(time_s: FloatArray, ring_position: IntArray, count: int,
                       sensor_x_m: FloatArray, sensor_y_m: FloatArray, sensor_yaw_rad: FloatArray,
                       range_m: FloatArray, max_range_m: float | FloatArray,
                       beam_width_rad: float | FloatArray, window_s: float,
                       min_depth_m: float, other_side: bool = False) -> DoorwayCandidates:
    """The §5 features of every reading of one log taken as d3 (world-frame transducer poses).

    ``ring_position`` is each reading's transducer's place in the ring's angular
    order (0..count-1, counter-clockwise); ``range_m`` the raw ranges;
    ``max_range_m`` and the beam width ω one for all readings or one per reading;
    ``other_side`` picks the window of :class:`ScanWindows`.
    """
    scan = _Scan.of(time_s, ring_position, count, sensor_x_m, sensor_y_m, sensor_yaw_rad, range_m,
                    max_range_m, beam_width_rad, window_s)
    return scan.candidates(scan.windows[int(other_side)], min_depth_m)


def recognised_doorways(time_s: FloatArray, ring_position: IntArray, count: int,
                        sensor_x_m: FloatArray, sensor_y_m: FloatArray, sensor_yaw_rad: FloatArray,
                        range_m: FloatArray, max_range_m: float | FloatArray,
                        beam_width_rad: float | FloatArray, window_s: float,
                        thresholds: DoorwayConfig, d3: slice = slice(None)
                        ) -> tuple[npt.NDArray[np.bool_], DoorwayCandidates]:
    """What ``doorway_windows(...).recognised(thresholds)`` says of the readings ``d3`` (the others
    are no doorways; they still serve as neighbours), the same bit for bit, with only the work
    the test needs: the features of readings with an echo, α and t_B from P2 and P4 first, and P1
    and P5 placed only where those pass; the second window only where the first fails and
    holds other readings.

    Returns which readings are doorways, and their features (one row per doorway, in order).
    """
    scan = _Scan.of(time_s, ring_position, count, sensor_x_m, sensor_y_m, sensor_yaw_rad, range_m,
                    max_range_m, beam_width_rad, window_s)
    n = time_s.size
    among = np.zeros(n, dtype=bool)
    among[d3] = True
    among &= scan.echo  # no echo: no doorway (module docstring)
    nearest, other_side = scan.windows
    nearest_ok, other_ok = (_complete(rows, sensor_yaw_rad, among) for rows in scan.windows)
    door = np.zeros(n, dtype=bool)
    features = np.full((n, 4), np.nan)
    wall_yaw = np.full(n, np.nan)
    _recognise(np.flatnonzero(nearest_ok | other_ok), nearest, nearest_ok, other_side, other_ok,
               scan.ex, scan.ey, sensor_x_m, sensor_y_m, sensor_yaw_rad, scan.reach, scan.half,
               range_m, thresholds.min_depth_m, thresholds.max_angle_deg, thresholds.max_dist_m,
               door, features, wall_yaw)
    alpha, beta, d, t_b = features[door].T
    point_x = sensor_x_m[door] + t_b * scan.ux[door]
    point_y = sensor_y_m[door] + t_b * scan.uy[door]
    found = np.ones(alpha.size, dtype=bool)
    return door, DoorwayCandidates(alpha_deg=alpha, beta_deg=beta, d_m=d, point_x_m=point_x,
                                   point_y_m=point_y, wall_yaw_rad=wall_yaw[door], distance_m=t_b,
                                   deeper=found, valid=found)


@numba.njit(cache=True, nogil=True)
def _recognise(readings, nearest, nearest_ok, other_side, other_ok, ex, ey, sensor_x_m,  # type: ignore[no-untyped-def]
               sensor_y_m, yaw, reach, half_width, range_m, min_depth, max_angle, max_dist, door,
               out, wall_yaw):
    """:class:`DoorwayCandidates`' ``detected`` of each reading k in ``readings`` in either window
    (``*_ok``: complete), into door[k]; where it is, out[k] = (α, β, d, t_B) and wall_yaw[k] of the
    window that recognises it (the nearest if both), as :func:`_all_features` computes them."""
    window = np.empty((7, 5))  # a window's points, transducers, yaws, ranges and half widths
    for k in readings:
        ux, uy = math.cos(yaw[k]), math.sin(yaw[k])
        same = nearest_ok[k]  # the other window the same readings: the same features, failed
        for slot in range(5):
            same &= nearest[k, slot] == other_side[k, slot]
        for side in range(2):
            if not (nearest_ok[k] if side == 0 else other_ok[k] and not same):
                continue
            r = nearest[k] if side == 0 else other_side[k]
            for slot in range(5):  # filled in place: no arrays allocated a window
                m = r[slot]
                window[0, slot], window[1, slot], window[2, slot] = ex[m], ey[m], sensor_x_m[m]
                window[3, slot], window[4, slot] = sensor_y_m[m], yaw[m]
                window[5, slot], window[6, slot] = reach[m], half_width[m]
            px, py, sx, sy, yaws, sr, sh = window
            place_on_arcs(px, py, sx, sy, yaws, sr, sh, 1, 3)
            t_b, alpha = _axis_crossing(px[1], py[1], px[3], py[3], sensor_x_m[k], sensor_y_m[k],
                                        ux, uy)
            if not (range_m[k] > t_b + min_depth and abs(alpha - 90.0) < max_angle):
                continue
            place_on_arcs(px, py, sx, sy, yaws, sr, sh, 0, 4)
            t_a, beta = _axis_crossing(px[0], py[0], px[4], py[4], sensor_x_m[k], sensor_y_m[k],
                                       ux, uy)
            if abs(beta - alpha) < max_angle and abs(t_a - t_b) < max_dist:
                door[k] = True
                out[k] = (alpha, beta, t_a - t_b, t_b)
                wall_yaw[k] = math.atan2(py[3] - py[1], px[3] - px[1])
                break


@dataclass(frozen=True)
class _Scan:
    """What the features of every reading as d3 start from (world frame)."""

    echo: npt.NDArray[np.bool_]  # an echo within range
    reach: FloatArray  # R where there is an echo, else 0
    ex: FloatArray  # the echo point on the axis
    ey: FloatArray
    ux: FloatArray  # the axis
    uy: FloatArray
    half: FloatArray  # ω/2
    windows: tuple[IntArray, IntArray]  # :func:`_scan_neighbours`' nearest and other_side
    time_s: FloatArray
    sensor_x_m: FloatArray
    sensor_y_m: FloatArray
    sensor_yaw_rad: FloatArray
    range_m: FloatArray

    @classmethod
    def of(cls, time_s: FloatArray, ring_position: IntArray, count: int, sensor_x_m: FloatArray,
           sensor_y_m: FloatArray, sensor_yaw_rad: FloatArray, range_m: FloatArray,
           max_range_m: float | FloatArray, beam_width_rad: float | FloatArray, window_s: float
           ) -> _Scan:
        n = time_s.size
        echo = np.isfinite(range_m) & (range_m < max_range_m) & (range_m > 0)
        reach = np.where(echo, range_m, 0.0)
        ux, uy = np.cos(sensor_yaw_rad), np.sin(sensor_yaw_rad)
        windows = (_scan_neighbours(time_s, ring_position, count, window_s, echo) if n
                   else (np.zeros((0, 5), np.int64), np.zeros((0, 5), np.int64)))
        half = np.ascontiguousarray(np.broadcast_to(0.5 * np.asarray(beam_width_rad, dtype=np.float64),
                                                    (n,)))
        return cls(echo, reach, sensor_x_m + reach * ux, sensor_y_m + reach * uy, ux, uy, half,
                   windows, time_s, sensor_x_m, sensor_y_m, sensor_yaw_rad, range_m)

    def candidates(self, near: IntArray, min_depth_m: float) -> DoorwayCandidates:
        """Every reading's features in the window ``near``."""
        n = self.time_s.size
        valid = _complete(near, self.sensor_yaw_rad)
        features = np.full((n, 4), np.nan)
        wall_yaw = np.full(n, np.nan)
        _all_features(np.flatnonzero(valid), near, self.ex, self.ey, self.sensor_x_m,
                      self.sensor_y_m, self.sensor_yaw_rad, self.reach, self.half, features,
                      wall_yaw)
        alpha, beta, d, t_b = features.T
        # no echo: no doorway (module docstring)
        deeper = valid & self.echo & (self.range_m > t_b + min_depth_m)
        with np.errstate(invalid="ignore"):  # no B (NaN, or inf along the axis): NaN points, by design
            point_x, point_y = self.sensor_x_m + t_b * self.ux, self.sensor_y_m + t_b * self.uy
        return DoorwayCandidates(
            alpha_deg=alpha, beta_deg=beta, d_m=d, point_x_m=point_x, point_y_m=point_y,
            wall_yaw_rad=wall_yaw, distance_m=t_b,
            deeper=deeper, valid=valid,
        )


def _complete(near: IntArray, sensor_yaw_rad: FloatArray,
              among: npt.NDArray[np.bool_] | None = None) -> npt.NDArray[np.bool_]:
    """Which windows (rows of ``near``) are complete: all five readings there, consecutive —
    evenly spaced, counter-clockwise, within half a turn (module docstring); of ``among`` only."""
    valid: npt.NDArray[np.bool_] = np.all(near >= 0, axis=1)
    if among is not None:
        valid &= among
    rows = np.flatnonzero(valid)
    gaps = np.mod(np.diff(sensor_yaw_rad[near[rows]], axis=1), 2.0 * np.pi)
    valid[rows] = (gaps.max(axis=1) < 1.5 * gaps.min(axis=1)) & (gaps.sum(axis=1) < np.pi)
    return valid

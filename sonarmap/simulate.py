"""The sonar simulator: the first echo of every reading in a known world, and its ground truth.

Physics (§4, Fig. 4 and Fig. 6)
-------------------------------
Each reading fires one transducer of the configured ring from its *true* pose.
Its lobe (beam width ω, ``sensors.beam_width_deg``) is modelled as
``RAYS_PER_LOBE`` rays spread evenly over ω, the axis included.  Each ray is
traced through the world's wall segments and obstacle edges:

* a **diffuse** surface scatters sound in every direction, so an echo returns
  along the way the sound came, at the path length L travelled so far;
* a **specular** surface echoes back along the path only when the ray meets it
  within the surface's critical angle of its normal; otherwise the ray is
  mirrored and travels on;
* a ray is followed through at most ``MAX_REFLECTIONS`` mirrorings and while
  L < max range; a longer path returns nothing.

Edges are echoes too, as §4 assumes ("every visible edge (junction of two
obstacle surfaces) is detectable"): a wall end or a corner where walls meet at
an angle returns an echo at its distance when it lies inside the lobe, nothing
stands between it and the transducer, and the transducer looks into a corner
or at an edge: seen between two walls that continue each other in a straight
line (a change of surface along a wall, or the flat side of a T-junction) a
point is no edge.  How strong the echo is depends on the kind of edge (Kuc &
Siegel 1987, "Physically based simulation model for acoustic sensor robot
navigation", IEEE PAMI 9(6); Bozma & Kuc 1991, IEEE PAMI 13(12)):

* a **concave** corner (the free space facing the transducer spans less than
  180°) is a retroreflector: it sends the sound back as strongly as a plane
  seen square, and is heard wherever it is in the lobe, like a wall;
* a **convex** edge (a wall end, a door jamb, an obstacle's corner: the free
  space facing it spans more than 180°) only diffracts: a point scatterer, its
  echo falls with the two-way spherical spreading 1/r² (a plane's, an image
  source's, with 1/2r) and with the two-way beam pattern b(θ)² of the
  transducer, θ the edge's bearing off the axis.  It is heard where
  b(θ)²/r² reaches the detection threshold, i.e. within r <= EDGE_RANGE_M ·
  b(θ).  b is the circular piston's far field, b(θ) = |2 J1(x)/x| with
  x = j₁₁ sin θ / sin(ω/2) (j₁₁ = 3.8317, the first zero of J1: the main
  lobe's nulls at ±ω/2, which is how the ring's ω is read here; Kinsler et
  al., Fundamentals of Acoustics, §7.5).  EDGE_RANGE_M, how far an edge on the
  axis is heard, is a modelling choice, not a measurement: 3 m, under half the
  range at which a plane is.  The edge 10° off the axis of the paper's 30°
  lobe is then heard within 1.1 m, 13° off within 0.4 m.

The reading is the shortest echo over the lobe's rays: the first echo to come
back, which is what the Polaroid ranging module reports.  A path with
mirrorings is longer than the distance to the wall it first met, so smooth
walls produce the too-long ranges of the paper's Fig. 4 and Fig. 6, readings
that place an obstacle behind the wall (§4).  The true range then gets Gaussian
noise (``noise.range_sigma_m``), is rounded to a multiple of
``noise.quantum_m``, raised to ``sensors.min_range_m`` if below it, and becomes
+inf (no echo, REP 117) at or beyond ``sensors.max_range_m`` or, with
probability ``noise.dropout``, regardless.

Not modelled: side lobes, attenuation and the beam pattern for walls (a
diffuse echo from anywhere in the lobe within max range is heard), the robot's
body, edges seen through a mirror.

Firing and motion (§6)
----------------------
Firing rounds follow each other every 1/``scan_rate_hz`` s.  With interlaced
firing (:mod:`sonarmap.scans`) round k fires the transducers of parity k mod 2,
with sequential firing every transducer, in increasing index; every reading of
a round carries the round's time and pose.  Waypoints are driven at constant
speed with the heading along the segment (turning in place at a waypoint takes
no time); at each of the ``stops`` the robot fires one full cycle (two rounds
when interlaced) and then drives to the next stop without firing.  Odometry
drift is a random walk per metre driven (standard deviations grow as the square
root of the distance): the heading error accumulates and turns every later step,
and each step gets its own x, y error.  Only the logged pose drifts; the echoes
come from the true pose, which :class:`Simulation` returns as well.

Everything random is drawn from one ``numpy.random.Generator`` seeded by the
world's ``seed`` (or the caller's), in a fixed order: the same seed gives the
same log, bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from sonarmap.config import Firing, SensorConfig
from sonarmap.errors import ConfigError
from sonarmap.readings import SonarLog
from sonarmap.ring import ring_mounts
from sonarmap.world import Point, Trajectory, World

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

RAYS_PER_LOBE = 31  # 1° apart across the paper's 30° lobe
MAX_REFLECTIONS = 3
READING_CHUNK = 256  # readings traced at once (x RAYS_PER_LOBE rays)
PAIRS_PER_CHUNK = 1 << 20  # (ray, segment) pairs intersected at once: temporaries of a few MB
MAX_READINGS = 2_000_000  # a 60 MB log and about two minutes of tracing; beyond it, a typo
MIN_HIT_M = 1e-9  # a ray leaving a surface must not hit it again at distance 0
COS_TOLERANCE = 1e-12
FLAT_RAD = math.radians(1.0)  # walls within 1° of a straight line make no edge
EDGE_SIGHT_M = 1e-6  # an edge is in sight if nothing is hit this much before it
EDGE_RANGE_M = 3.0  # a convex edge on the lobe's axis is heard up to here (module docstring)
J1_FIRST_ZERO = 3.8317059702075125
# Logged resolution: 1 ms, 1 mm, 1e-4 rad (0.7 mm at 7 m); the true poses are exact.
TIME_DECIMALS, XY_DECIMALS, THETA_DECIMALS = 3, 3, 4
RANGE_DECIMALS = 6  # strips float residue of the quantisation (0.1 * 3 -> 0.3)


@dataclass(frozen=True)
class Poses:
    """Robot poses, one per firing round: time (s), position (m), heading (rad, REP 103)."""

    time_s: FloatArray
    x_m: FloatArray
    y_m: FloatArray
    theta_rad: FloatArray

    def __len__(self) -> int:
        return int(self.time_s.size)


@dataclass(frozen=True)
class Simulation:
    """A simulated log (logged, drifting poses) and the true pose of each firing round."""

    log: SonarLog
    true_poses: Poses
    seed: int


def simulate(world: World, sensors: SensorConfig, seed: int | None = None, *,
             mounts: tuple[FloatArray, FloatArray, FloatArray] | None = None) -> Simulation:
    """Fire ``sensors``' ring along ``world``'s trajectory; see the module docstring.

    Parameters
    ----------
    world
        Walls, surfaces, trajectory and noise (:func:`sonarmap.world.load_world`).
    sensors
        The ring: count, mounts, ω, min and max range, firing scheme.
    seed
        Seeds the noise; ``None`` uses ``world.seed``.
    mounts
        Each transducer's x, y (m) and yaw (rad) in the robot frame, ``sensors.count``
        of each, instead of the ring's evenly spaced ones (a real robot's layout,
        e.g. a Pioneer's); the log then carries them in its mount columns.
    """
    seed = world.seed if seed is None else seed
    per_round = math.ceil(sensors.count / 2) if sensors.firing is Firing.INTERLACED else sensors.count
    readings = _round_count(world.trajectory, sensors.firing) * per_round
    if readings > MAX_READINGS:
        raise ConfigError(world.source, "trajectory",
                          f"would make about {readings:,} readings, more than the simulator's "
                          f"{MAX_READINGS:,}; shorten the path, or raise speed_m_s or lower "
                          f"scan_rate_hz")
    rng = np.random.default_rng(seed)
    true, driven_m = _schedule(world.trajectory, sensors.firing)
    round_of, sensor = _firing(len(true), sensors)
    if mounts is not None and any(np.shape(m) != (sensors.count,) for m in mounts):
        raise ValueError(f"mounts need {sensors.count} values each (sensors.count)")
    placed = ring_mounts(sensors) if mounts is None else mounts
    echo_m = _first_echoes(world, true, round_of, sensor, sensors, placed)
    logged = _odometry(true, driven_m, world, rng)
    log = SonarLog(
        source=world.source,
        time_s=np.round(true.time_s, TIME_DECIMALS)[round_of],
        robot_x_m=np.round(logged.x_m, XY_DECIMALS)[round_of],
        robot_y_m=np.round(logged.y_m, XY_DECIMALS)[round_of],
        robot_theta_rad=np.round(logged.theta_rad, THETA_DECIMALS)[round_of],
        sensor=sensor,
        range_m=_measure(echo_m, world, sensors, rng),
        mount_x_m=None if mounts is None else np.asarray(mounts[0], dtype=np.float64)[sensor],
        mount_y_m=None if mounts is None else np.asarray(mounts[1], dtype=np.float64)[sensor],
        mount_yaw_rad=None if mounts is None else np.asarray(mounts[2], dtype=np.float64)[sensor],
    )
    return Simulation(log, true, seed)


def _round_count(trajectory: Trajectory, firing: Firing) -> int:
    """How many firing rounds the trajectory makes."""
    if not trajectory.waypoints_m:
        return len(trajectory.stops) * (2 if firing is Firing.INTERLACED else 1)
    path = trajectory.waypoints_m
    length = sum(math.dist(a, b) for a, b in zip(path, path[1:], strict=False))
    rounds = length / trajectory.speed_m_s * trajectory.scan_rate_hz
    return math.floor(rounds + 1e-9) + 1 if math.isfinite(rounds) else MAX_READINGS + 1


def _schedule(trajectory: Trajectory, firing: Firing) -> tuple[Poses, FloatArray]:
    """True pose of every firing round, and the distance driven since the previous round."""
    dt = 1.0 / trajectory.scan_rate_hz
    if trajectory.waypoints_m:
        points = np.asarray(trajectory.waypoints_m, dtype=np.float64)
        legs = np.diff(points, axis=0)
        lengths = np.hypot(legs[:, 0], legs[:, 1])
        starts = np.concatenate([[0.0], np.cumsum(lengths)])
        rounds = _round_count(trajectory, firing)
        time_s = dt * np.arange(rounds, dtype=np.float64)
        along = np.minimum(trajectory.speed_m_s * time_s, starts[-1])
        leg = np.clip(np.searchsorted(starts, along, side="right") - 1, 0, len(legs) - 1)
        frac = (along - starts[leg]) / lengths[leg]
        x, y = points[leg, 0] + frac * legs[leg, 0], points[leg, 1] + frac * legs[leg, 1]
        theta = np.arctan2(legs[leg, 1], legs[leg, 0])
        return Poses(time_s, x, y, theta), np.diff(along, prepend=0.0)
    per_stop = 2 if firing is Firing.INTERLACED else 1
    stops = trajectory.stops
    hops = np.array([0.0] + [math.hypot(b.x_m - a.x_m, b.y_m - a.y_m)
                             for a, b in zip(stops, stops[1:], strict=False)])
    arrive = np.cumsum(hops / trajectory.speed_m_s + np.r_[0.0, [per_stop * dt] * (len(stops) - 1)])
    time_s = (arrive[:, None] + dt * np.arange(per_stop)).ravel()
    driven = np.zeros((len(stops), per_stop))
    driven[:, 0] = hops
    pick = np.repeat(np.arange(len(stops)), per_stop)
    x, y, theta = (np.array([getattr(s, name) for s in stops])[pick]
                   for name in ("x_m", "y_m", "theta_rad"))
    return Poses(time_s, x, y, theta), driven.ravel()


def _firing(rounds: int, sensors: SensorConfig) -> tuple[IntArray, IntArray]:
    """(round index, transducer) of every reading, in firing order (§6, :mod:`sonarmap.scans`)."""
    every = np.arange(sensors.count, dtype=np.int64)
    if sensors.firing is Firing.INTERLACED:
        groups = [every[k % 2::2] for k in range(rounds)]
    else:
        groups = [every] * rounds
    sizes = [g.size for g in groups]
    sensor = np.concatenate(groups) if groups else every[:0]
    return np.repeat(np.arange(rounds, dtype=np.int64), sizes), sensor


@dataclass(frozen=True)
class _Segments:
    """Every wall segment a + s·e (0 <= s <= 1), its unit normal and its surface's limits."""

    ax: FloatArray
    ay: FloatArray
    ex: FloatArray
    ey: FloatArray
    nx: FloatArray
    ny: FloatArray
    cos_critical: FloatArray  # cos of the critical angle: an echo if |cos incidence| >= it

    @classmethod
    def of(cls, world: World) -> _Segments:
        rows = [(a[0], a[1], b[0] - a[0], b[1] - a[1], s.critical_angle_rad)
                for (a, b), s in world.segments()]
        ax, ay, ex, ey, critical = np.array(rows, dtype=np.float64).reshape(-1, 5).T
        length = np.hypot(ex, ey)
        return cls(ax, ay, ex, ey, -ey / length, ex / length, np.cos(critical))


@dataclass(frozen=True)
class _Edge:
    """A point where walls end or meet, with the directions (rad, sorted) of the walls leaving it."""

    x_m: float
    y_m: float
    spokes_rad: FloatArray

    def wedge_rad(self, from_x: FloatArray, from_y: FloatArray) -> FloatArray:
        """The angle of free space between the walls at the edge that faces each point."""
        if self.spokes_rad.size < 2:
            return np.full(from_x.shape, 2 * math.pi)
        towards = np.remainder(np.arctan2(from_y - self.y_m, from_x - self.x_m), 2 * math.pi)
        spokes = self.spokes_rad
        after = np.searchsorted(spokes, towards) % spokes.size
        wedge: FloatArray = np.remainder(spokes[after] - spokes[after - 1], 2 * math.pi)
        return wedge

    def looks_like_edge(self, from_x: FloatArray, from_y: FloatArray) -> npt.NDArray[np.bool_]:
        """Whether the wedge between walls that faces each point is not a straight wall."""
        return np.abs(self.wedge_rad(from_x, from_y) - math.pi) > FLAT_RAD


def _edges(world: World) -> tuple[_Edge, ...]:
    """Every wall end and junction that is an edge from at least one side (T-junctions too)."""
    segments = [segment for segment, _ in world.segments()]
    spokes: dict[Point, list[float]] = {}
    for a, b in segments:
        heading = math.atan2(b[1] - a[1], b[0] - a[0])
        spokes.setdefault(a, []).append(heading)
        spokes.setdefault(b, []).append(heading + math.pi)
    ax, ay, bx, by = np.array([(*a, *b) for a, b in segments], dtype=np.float64).reshape(-1, 4).T
    ex, ey = bx - ax, by - ay
    for (px, py), directions in spokes.items():
        along = ((px - ax) * ex + (py - ay) * ey) / (ex * ex + ey * ey)
        on_line = np.abs((px - ax) * ey - (py - ay) * ex) <= 1e-9 * np.hypot(ex, ey)
        for k in np.flatnonzero(on_line & (along > 1e-9) & (along < 1 - 1e-9)):  # a T-junction
            heading = math.atan2(ey[k], ex[k])
            directions += [heading, heading + math.pi]
    edges = []
    for (x, y), directions in spokes.items():
        edge = _Edge(x, y, np.sort(np.remainder(np.array(directions), 2 * math.pi)))
        ring = np.linspace(0.0, 2 * math.pi, 72, endpoint=False)
        if edge.looks_like_edge(x + np.cos(ring), y + np.sin(ring)).any():
            edges.append(edge)
    return tuple(edges)


def _first_echoes(world: World, true: Poses, round_of: IntArray, sensor: IntArray,
                  sensors: SensorConfig,
                  mounts: tuple[FloatArray, FloatArray, FloatArray]) -> FloatArray:
    """True range of each reading's first echo over its lobe, from walls or edges; +inf for none."""
    segments = _Segments.of(world)
    mount_x, mount_y, mount_yaw = (np.asarray(m, dtype=np.float64) for m in mounts)
    theta = true.theta_rad[round_of]
    cos_t, sin_t = np.cos(theta), np.sin(theta)
    sx = true.x_m[round_of] + cos_t * mount_x[sensor] - sin_t * mount_y[sensor]
    sy = true.y_m[round_of] + sin_t * mount_x[sensor] + cos_t * mount_y[sensor]
    yaw = theta + mount_yaw[sensor]
    half = sensors.beam_width_rad / 2
    fan = np.linspace(-half, half, RAYS_PER_LOBE)
    walls = np.empty(sx.size)
    for start in range(0, sx.size, READING_CHUNK):
        part = slice(start, start + READING_CHUNK)
        ray_yaw = (yaw[part, None] + fan).ravel()
        echo = _trace(segments, np.repeat(sx[part], RAYS_PER_LOBE), np.repeat(sy[part], RAYS_PER_LOBE),
                      np.cos(ray_yaw), np.sin(ray_yaw), sensors.max_range_m)
        walls[part] = echo.reshape(-1, RAYS_PER_LOBE).min(axis=1)
    edges = _edge_echoes(_edges(world), segments, sx, sy, yaw, half, sensors.max_range_m)
    return np.minimum(walls, edges)


def _edge_echoes(edges: tuple[_Edge, ...], segments: _Segments, sx: FloatArray, sy: FloatArray,
                 yaw: FloatArray, half_width_rad: float, max_range_m: float) -> FloatArray:
    """Distance to the nearest edge inside each lobe, facing it and in sight; +inf for none."""
    out = np.full(sx.size, np.inf)
    if not edges:
        return out
    rows, dists, ux, uy = [], [], [], []
    for edge in edges:
        vx, vy = edge.x_m - sx, edge.y_m - sy
        dist = np.hypot(vx, vy)
        off_axis = np.abs(np.remainder(np.arctan2(vy, vx) - yaw + math.pi, 2 * math.pi) - math.pi)
        row = np.flatnonzero((off_axis <= half_width_rad) & (dist < max_range_m) & (dist > MIN_HIT_M))
        wedge = edge.wedge_rad(sx[row], sy[row])
        convex = wedge > math.pi + FLAT_RAD
        heard = ~convex | (dist[row] <= EDGE_RANGE_M * beam_pattern(off_axis[row], half_width_rad))
        row = row[(np.abs(wedge - math.pi) > FLAT_RAD) & heard]
        rows.append(row)
        dists.append(dist[row])
        ux.append(vx[row] / dist[row])
        uy.append(vy[row] / dist[row])
    row, dist, dx, dy = (np.concatenate(a) for a in (rows, dists, ux, uy))
    t, _ = _nearest_hit(segments, sx[row], sy[row], dx, dy, np.full(row.size, -1, dtype=np.int64))
    seen = t >= dist - EDGE_SIGHT_M
    np.minimum.at(out, row[seen], dist[seen])
    return out


def beam_pattern(off_axis_rad: FloatArray, half_width_rad: float) -> FloatArray:
    """|2 J1(x)/x|, x = j₁₁ sin θ / sin(ω/2): the piston's far field, nulls at ±ω/2 (docstring).

    J1 by its power series, which at x <= j₁₁ has converged to 1e-16 in 12 terms.
    """
    x = J1_FIRST_ZERO * np.sin(np.abs(off_axis_rad)) / math.sin(half_width_rad)
    half_x2 = -0.25 * x * x
    term = np.ones_like(x)  # (x/2)^(2m) (-1)^m / (m! (m+1)!), m = 0
    total = term.copy()
    for m in range(1, 12):
        term = term * half_x2 / (m * (m + 1))
        total += term
    pattern: FloatArray = np.abs(total)  # 2 J1(x)/x = Σ above
    return pattern


def _trace(segments: _Segments, sx: FloatArray, sy: FloatArray, dx: FloatArray, dy: FloatArray,
           max_range_m: float) -> FloatArray:
    """Range of the first echo of each ray from (sx, sy) along (dx, dy); +inf for none."""
    echo = np.full(sx.size, np.inf)
    live: IntArray = np.arange(sx.size, dtype=np.int64)
    ox, oy, path = sx, sy, np.zeros(sx.size)
    last: IntArray = np.full(sx.size, -1, dtype=np.int64)
    for bounce in range(MAX_REFLECTIONS + 1):
        t, seg = _nearest_hit(segments, ox, oy, dx, dy, last)
        go = path + t < max_range_m
        live, ox, oy, dx, dy = live[go], ox[go], oy[go], dx[go], dy[go]
        path, t, seg = path[go] + t[go], t[go], seg[go]
        hx, hy = ox + t * dx, oy + t * dy
        nx, ny = segments.nx[seg], segments.ny[seg]
        along = dx * nx + dy * ny  # cos of the incidence, signed by the side hit
        heard = np.abs(along) >= segments.cos_critical[seg] - COS_TOLERANCE
        echo[live[heard]] = path[heard]
        if bounce == MAX_REFLECTIONS:
            break
        dx, dy = dx - 2 * along * nx, dy - 2 * along * ny
        keep = ~heard
        live, ox, oy, dx, dy = live[keep], hx[keep], hy[keep], dx[keep], dy[keep]
        path, last = path[keep], seg[keep]
    return echo


def _nearest_hit(segments: _Segments, ox: FloatArray, oy: FloatArray, dx: FloatArray,
                 dy: FloatArray, exclude: IntArray) -> tuple[FloatArray, IntArray]:
    """Distance to and index of the first segment each ray meets (+inf, 0 if none).

    The ray o + t·d meets a + s·e where t = (w × e)/(d × e), s = (w × d)/(d × e),
    w = a - o; ``exclude`` is the segment a ray has just left (-1: none).
    """
    t_min = np.full(ox.size, np.inf)
    seg_min = np.zeros(ox.size, dtype=np.int64)
    if segments.ax.size == 0:
        return t_min, seg_min
    step = max(1, PAIRS_PER_CHUNK // max(1, segments.ax.size))
    for start in range(0, ox.size, step):
        part = slice(start, start + step)
        wx = segments.ax - ox[part, None]
        wy = segments.ay - oy[part, None]
        ddx, ddy = dx[part, None], dy[part, None]
        denom = ddx * segments.ey - ddy * segments.ex
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (wx * segments.ey - wy * segments.ex) / denom
            s = (wx * ddy - wy * ddx) / denom
        hit = (t > MIN_HIT_M) & (s >= 0.0) & (s <= 1.0)
        rows = np.flatnonzero(exclude[part] >= 0)
        hit[rows, exclude[part][rows]] = False
        t = np.where(hit, t, np.inf)
        seg = np.argmin(t, axis=1)
        seg_min[part] = seg
        t_min[part] = t[np.arange(seg.size), seg]
    return t_min, seg_min


def _measure(echo_m: FloatArray, world: World, sensors: SensorConfig,
             rng: np.random.Generator) -> FloatArray:
    """Noise, quantisation, min range, max range and dropout, in that order."""
    noise = world.noise
    range_m = echo_m + rng.normal(0.0, noise.range_sigma_m, echo_m.size)
    if noise.quantum_m > 0:
        range_m = np.round(np.round(range_m / noise.quantum_m) * noise.quantum_m, RANGE_DECIMALS)
    range_m = np.maximum(range_m, sensors.min_range_m)
    range_m[range_m >= sensors.max_range_m] = np.inf
    range_m[rng.random(echo_m.size) < noise.dropout] = np.inf
    return range_m


def _odometry(true: Poses, driven_m: FloatArray, world: World, rng: np.random.Generator) -> Poses:
    """The logged poses: the true ones with random-walk drift per metre driven."""
    noise = world.noise
    spread = np.sqrt(driven_m)
    heading_err = np.cumsum(rng.normal(0.0, 1.0, len(true)) * spread * noise.odometry_theta_sigma_rad)
    # Each step is measured in the heading the odometry believes, turned by the error so far.
    before = np.concatenate([[0.0], heading_err[:-1]])
    step_x, step_y = np.diff(true.x_m, prepend=true.x_m[:1]), np.diff(true.y_m, prepend=true.y_m[:1])
    err_x, err_y = rng.normal(0.0, 1.0, (2, len(true))) * spread * noise.odometry_xy_sigma_m
    cos_e, sin_e = np.cos(before), np.sin(before)
    x = true.x_m[:1] + np.cumsum(cos_e * step_x - sin_e * step_y + err_x)
    y = true.y_m[:1] + np.cumsum(sin_e * step_x + cos_e * step_y + err_y)
    theta = true.theta_rad + heading_err
    return Poses(true.time_s, x, y, np.arctan2(np.sin(theta), np.cos(theta)))


__all__ = ["MAX_REFLECTIONS", "RAYS_PER_LOBE", "Poses", "Simulation", "simulate"]

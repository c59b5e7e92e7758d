"""World files for ``sonarmap simulate``: walls, surfaces, ground truth and a trajectory.

A world file is YAML; lengths are metres in the world frame (REP 103: x east /
forward, y north / left, angles counter-clockwise).  Every key but ``walls`` /
``obstacles`` (at least one of them) and ``trajectory`` is optional:

``seed``
    integer >= 0 (default 0): seeds the noise; ``sonarmap simulate --seed``
    overrides it.
``surfaces``
    named surface kinds, ``NAME: {kind: diffuse}`` or ``NAME: {kind:
    specular, critical_angle_deg: A}``.  A diffuse surface echoes at any
    incidence; a specular one echoes only when the sound meets it within A of
    its normal and otherwise mirrors it on (§4).  ``smooth`` (specular, 15°) and
    ``rough`` (diffuse) exist unless the file redefines them.
``walls``
    list of polylines ``{points: [[x, y], ...], surface: NAME}``, at least two
    points, no zero-length segment; ``surface`` defaults to ``rough``.
``obstacles``
    list of closed polygons ``{points: [[x, y], ...], surface: NAME}`` (at
    least three points; the closing edge is implied), solid inside.
``doorways``
    list of segments ``[[x0, y0], [x1, y1]]`` across openings: ground truth
    for doorway detection (§5); the simulator ignores them.
``free``
    list of polygons ``[[x, y], ...]``: the free space the robot can reach,
    ground truth for :func:`sonarmap.truth.truth_raster`.
``trajectory``
    ``waypoints: [[x, y], ...]`` driven in straight lines at ``speed_m_s``
    (default 0.2), heading along each segment, one firing round every
    1/``scan_rate_hz`` s (default 2.5); or, instead of waypoints, ``stops:
    [[x, y, theta_deg], ...]``: poses where the robot stands and fires one full
    cycle (both interlaced rounds), driving from stop to stop at ``speed_m_s``
    without firing, as in §6's "scanned from 15 different positions".
``noise``
    ``range_sigma_m`` (Gaussian range error, default 0.01), ``quantum_m``
    (reported ranges are multiples of it; 0 = exact; default 0.01),
    ``dropout`` (probability that a reading returns no echo, default 0),
    ``odometry_xy_sigma_m`` and ``odometry_theta_sigma_deg`` (random-walk
    drift per metre driven, applied to the logged pose only; default 0).

Unknown keys, wrong types and bad values raise :class:`ConfigError` naming the
file, the line (of the nearest mapping key: items of a list report their
list's line), the key path (``walls[2].surface``) and what is valid.
"""

from __future__ import annotations

import difflib
import enum
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from sonarmap.errors import ConfigError
from sonarmap.yaml_tree import check_number, read_yaml_tree, shown, unknown_key_message

Point = tuple[float, float]
Segment = tuple[Point, Point]
KeyPath = tuple[str | int, ...]

# A smooth plane is seen only while its normal lies inside the lobe (Leonard &
# Durrant-Whyte, Directed Sonar Sensing, 1992): half the paper's 30° lobe (§6).
DEFAULT_CRITICAL_ANGLE_DEG = 15.0
DEFAULT_SURFACE = "rough"
# A diffuse surface echoes at every incidence: a critical angle of 90°.
DIFFUSE_CRITICAL_ANGLE_DEG = 90.0
# One interlaced round: 10 transducers fired one after another, each listening
# about 41 ms for an echo from 7 m (14 m at 343 m/s): about 0.4 s a round.
DEFAULT_SCAN_RATE_HZ = 2.5
DEFAULT_SPEED_M_S = 0.2  # a cautious indoor mapping speed (not in the paper)
MAX_SEGMENTS = 10_000  # a building floor; the tracer's cost grows with segments x rays
MAX_POSES = 100_000  # waypoints or stops
MAX_COORDINATE_M = 1_000_000.0  # 1000 km from the origin: beyond it, a unit mistake


class SurfaceKind(enum.StrEnum):
    """How a surface returns sound (§1, §4)."""

    DIFFUSE = "diffuse"
    SPECULAR = "specular"


@dataclass(frozen=True)
class Surface:
    """A named surface kind; a diffuse one has a critical angle of 90°."""

    name: str
    kind: SurfaceKind
    critical_angle_deg: float

    @property
    def critical_angle_rad(self) -> float:
        """Largest incidence (from the normal) that still echoes, radians."""
        return math.radians(self.critical_angle_deg)


DEFAULT_SURFACES = (
    Surface("smooth", SurfaceKind.SPECULAR, DEFAULT_CRITICAL_ANGLE_DEG),
    Surface("rough", SurfaceKind.DIFFUSE, DIFFUSE_CRITICAL_ANGLE_DEG),
)


@dataclass(frozen=True)
class Wall:
    """A polyline (a wall) or a closed polygon (an obstacle), with its surface's name."""

    points_m: tuple[Point, ...]
    surface: str

    def segments(self, closed: bool) -> Iterator[Segment]:
        """Consecutive point pairs, plus last-to-first when ``closed``."""
        points = (*self.points_m, self.points_m[0]) if closed else self.points_m
        yield from zip(points, points[1:], strict=False)


@dataclass(frozen=True)
class Stop:
    """A pose where the robot stands and fires a full cycle."""

    x_m: float
    y_m: float
    theta_rad: float


@dataclass(frozen=True)
class Trajectory:
    """The robot's true motion: ``waypoints_m`` driven in order, or ``stops`` (one is empty)."""

    waypoints_m: tuple[Point, ...] = ()
    stops: tuple[Stop, ...] = ()
    speed_m_s: float = DEFAULT_SPEED_M_S
    scan_rate_hz: float = DEFAULT_SCAN_RATE_HZ


@dataclass(frozen=True)
class Noise:
    """Sensor and odometry errors; see the module docstring."""

    range_sigma_m: float = 0.01  # as samples/square_room.py; the paper gives none
    quantum_m: float = 0.01
    dropout: float = 0.0
    odometry_xy_sigma_m: float = 0.0
    odometry_theta_sigma_deg: float = 0.0

    @property
    def odometry_theta_sigma_rad(self) -> float:
        return math.radians(self.odometry_theta_sigma_deg)


NOISE_BOUNDS: dict[str, dict[str, float]] = {
    "range_sigma_m": {"ge": 0}, "quantum_m": {"ge": 0}, "dropout": {"ge": 0, "lt": 1},
    "odometry_xy_sigma_m": {"ge": 0}, "odometry_theta_sigma_deg": {"ge": 0},
}


@dataclass(frozen=True)
class World:
    """A loaded world file."""

    source: str
    walls: tuple[Wall, ...]
    obstacles: tuple[Wall, ...]
    surfaces: tuple[Surface, ...]
    doorways_m: tuple[Segment, ...]
    free_m: tuple[tuple[Point, ...], ...]
    trajectory: Trajectory
    noise: Noise
    seed: int = 0

    def surface(self, name: str) -> Surface:
        """The surface called ``name`` (every wall's name is checked when loading)."""
        return next(s for s in self.surfaces if s.name == name)

    def segments(self) -> Iterator[tuple[Segment, Surface]]:
        """Every wall segment and obstacle edge with its surface."""
        for walls, closed in ((self.walls, False), (self.obstacles, True)):
            for wall in walls:
                surface = self.surface(wall.surface)
                for segment in wall.segments(closed):
                    yield segment, surface

    def bounds_m(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of walls, obstacles, free space and trajectory."""
        points = [p for wall in (*self.walls, *self.obstacles) for p in wall.points_m]
        points += [p for polygon in self.free_m for p in polygon]
        points += list(self.trajectory.waypoints_m)
        points += [(s.x_m, s.y_m) for s in self.trajectory.stops]
        xs, ys = [p[0] for p in points], [p[1] for p in points]
        return min(xs), max(xs), min(ys), max(ys)


TOP_KEYS = ("seed", "surfaces", "walls", "obstacles", "doorways", "free", "trajectory", "noise")


def load_world(path: str | Path) -> World:
    """Read and check a world file; see the module docstring for its keys.

    Raises
    ------
    ConfigError
        For an unreadable file, unknown keys, wrong types and bad values.
    """
    origin: dict[tuple[str, ...], str] = {}
    tree = read_yaml_tree(Path(path), origin, "world keys (walls:, trajectory:, ...)")
    reader = _Reader(str(path), origin)
    reader.known_keys(tree, (), TOP_KEYS)
    surfaces = _surfaces(reader, tree.get("surfaces", {}))
    names = [s.name for s in surfaces]
    walls = _walls(reader, tree.get("walls", []), ("walls",), names, closed=False)
    obstacles = _walls(reader, tree.get("obstacles", []), ("obstacles",), names, closed=True)
    if not walls and not obstacles:
        raise reader.error((), "a world needs at least one wall or obstacle (walls:, obstacles:)")
    if "trajectory" not in tree:
        raise reader.error((), "a world needs a trajectory: (waypoints: or stops:)")
    world = World(
        source=str(path),
        walls=walls,
        obstacles=obstacles,
        surfaces=surfaces,
        doorways_m=_doorways(reader, tree.get("doorways", [])),
        free_m=tuple(reader.points(p, ("free", k), 3, polygon=True)
                     for k, p in enumerate(reader.listed(tree.get("free", []), ("free",)))),
        trajectory=_trajectory(reader, tree["trajectory"]),
        noise=_noise(reader, tree.get("noise", {})),
        seed=_seed(reader, tree.get("seed", 0)),
    )
    segments = sum(1 for _ in world.segments())
    if segments > MAX_SEGMENTS:
        raise reader.error(("walls",), f"the walls and obstacles have {segments:,} segments, more "
                                       f"than the simulator's {MAX_SEGMENTS:,}")
    _check_path_clear(reader, world)
    return world


class _Reader:
    """Checks values and raises errors that name the file, line and key path."""

    def __init__(self, source: str, origin: dict[tuple[str, ...], str]) -> None:
        self.source = source
        self.origin = origin

    def where(self, at: KeyPath) -> str:
        """The line of ``at``'s nearest ancestor that has one, else the file."""
        for depth in range(len(at), 0, -1):
            found = self.origin.get(tuple(str(part) for part in at[:depth]))
            if found is not None:
                return found
        return self.source

    def error(self, at: KeyPath, problem: str) -> ConfigError:
        return ConfigError(self.where(at), _key_text(at), problem)

    def known_keys(self, raw: Any, at: KeyPath, valid: tuple[str, ...]) -> Mapping[str, Any]:
        if not isinstance(raw, Mapping):
            raise self.error(at, f"expected a mapping of keys ({', '.join(valid)}); got {shown(raw)}")
        for key in raw:
            if key not in valid:
                raise self.error((*at, key), unknown_key_message(key, list(valid)))
        return raw

    def number(self, value: Any, at: KeyPath, bounds: Mapping[str, float] | None = None,
               kind: type = float) -> Any:
        return check_number(value, kind, bounds or {}, self.where(at), _key_text(at))

    def listed(self, raw: Any, at: KeyPath) -> list[Any]:
        if not isinstance(raw, list):
            raise self.error(at, f"expected a list; got {shown(raw)}")
        return raw

    def point(self, raw: Any, at: KeyPath, arity: int = 2) -> tuple[float, ...]:
        if not isinstance(raw, list) or len(raw) != arity:
            what = "[x, y]" if arity == 2 else "[x, y, theta_deg]"
            raise self.error(at, f"expected a point {what}; got {shown(raw)}")
        reach = {"ge": -MAX_COORDINATE_M, "le": MAX_COORDINATE_M}
        return tuple(self.number(v, at, reach if k < 2 else None) for k, v in enumerate(raw))

    def points(self, raw: Any, at: KeyPath, least: int, polygon: bool = False) -> tuple[Point, ...]:
        """A list of at least ``least`` points without repeats in a row (or closing the polygon)."""
        items = self.listed(raw, at)
        points = [_as_point(self.point(p, (*at, k))) for k, p in enumerate(items)]
        if polygon and len(points) > 1 and points[0] == points[-1]:
            points.pop()
        for k in range(1, len(points)):
            if points[k] == points[k - 1]:
                raise self.error((*at, k), f"repeats the point before it, {list(points[k])}: "
                                           f"a segment needs two distinct ends")
        if len(points) < least:
            raise self.error(at, f"expected at least {least} distinct points; got {len(points)}")
        return tuple(points)


def _as_point(values: tuple[float, ...]) -> Point:
    return values[0], values[1]


def _key_text(at: KeyPath) -> str:
    """("walls", 2, "surface") -> "walls[2].surface"."""
    text = ""
    for part in at:
        text += f"[{part}]" if isinstance(part, int) else (f".{part}" if text else part)
    return text


def _surfaces(reader: _Reader, raw: Any) -> tuple[Surface, ...]:
    if not isinstance(raw, Mapping):
        raise reader.error(("surfaces",), f"expected a mapping NAME: {{kind: ...}}; got {shown(raw)}")
    surfaces = {s.name: s for s in DEFAULT_SURFACES}
    for name, spec in raw.items():
        at: KeyPath = ("surfaces", name)
        spec = reader.known_keys(spec, at, ("kind", "critical_angle_deg"))
        kinds = [k.value for k in SurfaceKind]
        kind = spec.get("kind")
        if kind not in kinds:
            raise reader.error((*at, "kind"), f"expected one of {', '.join(kinds)}; got {shown(kind)}")
        if kind == SurfaceKind.DIFFUSE:
            if "critical_angle_deg" in spec:
                raise reader.error((*at, "critical_angle_deg"), "only a specular surface has a "
                                   "critical angle; a diffuse one echoes at any incidence")
            angle = DIFFUSE_CRITICAL_ANGLE_DEG
        else:
            angle = reader.number(spec.get("critical_angle_deg", DEFAULT_CRITICAL_ANGLE_DEG),
                                  (*at, "critical_angle_deg"), {"gt": 0, "lt": 90})
        surfaces[str(name)] = Surface(str(name), SurfaceKind(kind), angle)
    return tuple(surfaces.values())


def _walls(reader: _Reader, raw: Any, at: KeyPath, names: list[str], closed: bool
           ) -> tuple[Wall, ...]:
    walls = []
    for k, item in enumerate(reader.listed(raw, at)):
        here = (*at, k)
        item = reader.known_keys(item, here, ("points", "surface"))
        if "points" not in item:
            raise reader.error(here, "needs points: [[x, y], ...]")
        points = reader.points(item["points"], (*here, "points"), 3 if closed else 2, polygon=closed)
        surface = item.get("surface", DEFAULT_SURFACE)
        if surface not in names:
            close = difflib.get_close_matches(str(surface), names, n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
            raise reader.error((*here, "surface"), f"unknown surface {shown(surface)}{hint}; defined "
                               f"surfaces: {', '.join(names)} (add it under surfaces:)")
        walls.append(Wall(points, str(surface)))
    return tuple(walls)


def _doorways(reader: _Reader, raw: Any) -> tuple[Segment, ...]:
    doorways = []
    for k, item in enumerate(reader.listed(raw, ("doorways",))):
        points = reader.points(item, ("doorways", k), 2)
        if len(points) != 2:
            raise reader.error(("doorways", k), f"expected a segment [[x0, y0], [x1, y1]]; "
                                                f"got {len(points)} points")
        doorways.append((points[0], points[1]))
    return tuple(doorways)


def _trajectory(reader: _Reader, raw: Any) -> Trajectory:
    at: KeyPath = ("trajectory",)
    spec = reader.known_keys(raw, at, ("waypoints", "stops", "speed_m_s", "scan_rate_hz"))
    if ("waypoints" in spec) == ("stops" in spec):
        raise reader.error(at, "give either waypoints: [[x, y], ...] or stops: "
                               "[[x, y, theta_deg], ...], not both and not neither")
    waypoints: tuple[Point, ...] = ()
    stops: tuple[Stop, ...] = ()
    if "waypoints" in spec:
        waypoints = reader.points(spec["waypoints"], (*at, "waypoints"), 2)
    else:
        items = reader.listed(spec["stops"], (*at, "stops"))
        poses = [reader.point(p, (*at, "stops", k), arity=3) for k, p in enumerate(items)]
        if not poses:
            raise reader.error((*at, "stops"), "expected at least one stop [x, y, theta_deg]")
        stops = tuple(Stop(x, y, math.radians(theta)) for x, y, theta in poses)
    return Trajectory(
        waypoints_m=waypoints,
        stops=stops,
        speed_m_s=reader.number(spec.get("speed_m_s", DEFAULT_SPEED_M_S), (*at, "speed_m_s"),
                                {"gt": 0}),
        scan_rate_hz=reader.number(spec.get("scan_rate_hz", DEFAULT_SCAN_RATE_HZ),
                                   (*at, "scan_rate_hz"), {"gt": 0}),
    )


def _noise(reader: _Reader, raw: Any) -> Noise:
    spec = reader.known_keys(raw, ("noise",), tuple(NOISE_BOUNDS))
    values = {key: reader.number(value, ("noise", key), NOISE_BOUNDS[key])
              for key, value in spec.items()}
    return Noise(**values)


def _seed(reader: _Reader, raw: Any) -> int:
    seed: int = reader.number(raw, ("seed",), {"ge": 0}, kind=int)
    return seed


def _check_path_clear(reader: _Reader, world: World) -> None:
    """The robot must not drive through a wall: that is always a typo in the file."""
    traj = world.trajectory
    key = "waypoints" if traj.waypoints_m else "stops"
    path = list(traj.waypoints_m) or [(s.x_m, s.y_m) for s in traj.stops]
    if len(path) > MAX_POSES:
        raise reader.error(("trajectory", key), f"{len(path):,} poses, more than the "
                                                f"simulator's {MAX_POSES:,}")
    walls = [wall for wall, _ in world.segments()]
    q1, q2 = (np.array([w[end] for w in walls], dtype=np.float64).reshape(-1, 2) for end in (0, 1))
    for k, (p1, p2) in enumerate(zip(path, path[1:], strict=False)):
        crossed = np.flatnonzero(_crosses(np.array(p1), np.array(p2), q1, q2))
        if crossed.size:
            wall = walls[int(crossed[0])]
            raise reader.error(
                ("trajectory", key, k + 1),
                f"the leg from {list(p1)} to {list(p2)} crosses the wall segment "
                f"{list(wall[0])}-{list(wall[1])}; the robot cannot drive through walls",
            )


def _crosses(p1: npt.NDArray[np.float64], p2: npt.NDArray[np.float64],
             q1: npt.NDArray[np.float64], q2: npt.NDArray[np.float64]) -> npt.NDArray[np.bool_]:
    """Whether segment p1-p2 shares a point with each segment q1[k]-q2[k] (touching counts)."""
    def side(a: Any, b: Any, c: Any) -> Any:
        return (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - \
               (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0])

    def within(a: Any, b: Any, c: Any) -> Any:
        return np.all((np.minimum(a, b) <= c) & (c <= np.maximum(a, b)), axis=-1)

    d1, d2 = side(q1, q2, p1), side(q1, q2, p2)
    d3, d4 = side(p1, p2, q1), side(p1, p2, q2)
    proper = (d1 * d2 < 0) & (d3 * d4 < 0)
    touching = ((d1 == 0) & within(q1, q2, p1)) | ((d2 == 0) & within(q1, q2, p2)) | \
        ((d3 == 0) & within(p1, p2, q1)) | ((d4 == 0) & within(p1, p2, q2))
    result: npt.NDArray[np.bool_] = proper | touching
    return result


__all__ = ["DEFAULT_SURFACES", "Noise", "Stop", "Surface", "SurfaceKind", "Trajectory", "Wall",
           "World", "load_world"]

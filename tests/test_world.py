"""World files: the shipped worlds, the documented example, defaults, errors naming file, line, key."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

from sonarmap.errors import ConfigError
from sonarmap.world import (
    DEFAULT_CRITICAL_ANGLE_DEG,
    Noise,
    SurfaceKind,
    Trajectory,
    load_world,
)

ROOT = Path(__file__).resolve().parents[1]
WORLDS = sorted((ROOT / "samples" / "worlds").glob("*.yaml"))

ROOM = """\
walls:
  - {points: [[0, 0], [6, 0], [6, 4], [0, 4], [0, 0]], surface: smooth}
trajectory:
  waypoints: [[1, 1], [5, 1]]
"""


def write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "w.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def line_of(text: str, start: str) -> int:
    """1-based number of the first line of ``text`` that starts with ``start`` (after indentation)."""
    return next(n for n, line in enumerate(text.splitlines(), 1) if line.strip().startswith(start))


@pytest.mark.parametrize("path", WORLDS, ids=[p.stem for p in WORLDS])
def test_every_shipped_world_loads_and_has_a_header_and_a_log(path: Path) -> None:
    world = load_world(path)
    assert world.walls or world.obstacles
    assert world.free_m, "shipped worlds carry their ground truth"
    assert path.read_text(encoding="utf-8").startswith("# ")
    assert (ROOT / "samples" / f"{path.stem}.csv").is_file()


def test_the_shipped_worlds_are_the_ones_the_issue_asks_for() -> None:
    assert [p.stem for p in WORLDS] == ["corridor", "laboratory", "office", "specular_room"]
    room = load_world(ROOT / "samples" / "worlds" / "specular_room.yaml")
    assert len(room.trajectory.stops) == 15 and not room.trajectory.waypoints_m
    assert {room.surface(w.surface).kind for w in room.walls} == {SurfaceKind.SPECULAR}
    lab = load_world(ROOT / "samples" / "worlds" / "laboratory.yaml")
    assert len(lab.doorways_m) == 2 and len(lab.obstacles) == 2
    assert {lab.surface(w.surface).kind for w in (*lab.walls, *lab.obstacles)} == {SurfaceKind.DIFFUSE}
    corridor = load_world(ROOT / "samples" / "worlds" / "corridor.yaml")
    assert {corridor.surface(w.surface).kind for w in corridor.walls} == set(SurfaceKind)


def test_the_example_in_the_readme_loads(tmp_path: Path) -> None:
    text = (ROOT / "samples" / "worlds" / "README.md").read_text(encoding="utf-8")
    example = re.search(r"```yaml\n(.*?)```", text, re.S)
    assert example is not None
    world = load_world(write(tmp_path, example.group(1)))
    assert world.seed == 7 and world.surface("glass").critical_angle_deg == 10
    assert world.noise.dropout == 0.02 and len(world.trajectory.waypoints_m) == 3


def test_contents_units_and_defaults(tmp_path: Path) -> None:
    text = ROOM + "obstacles:\n  - points: [[2, 2], [3, 2], [3, 3], [2, 3], [2, 2]]\n" + \
        "doorways:\n  - [[4, 4], [5, 4]]\nfree:\n  - [[0, 0], [6, 0], [6, 4], [0, 4]]\n"
    world = load_world(write(tmp_path, text))
    assert world.walls[0].points_m[1] == (6.0, 0.0) and world.walls[0].surface == "smooth"
    assert world.obstacles[0].points_m == ((2.0, 2.0), (3.0, 2.0), (3.0, 3.0), (2.0, 3.0))
    assert world.obstacles[0].surface == "rough"  # the default surface
    assert world.doorways_m == (((4.0, 4.0), (5.0, 4.0)),)
    assert world.surface("smooth").critical_angle_deg == DEFAULT_CRITICAL_ANGLE_DEG == 15.0
    assert world.surface("rough").kind is SurfaceKind.DIFFUSE
    assert world.surface("rough").critical_angle_rad == pytest.approx(math.pi / 2)
    assert world.noise == Noise() and world.seed == 0
    assert world.trajectory == Trajectory(waypoints_m=((1.0, 1.0), (5.0, 1.0)))
    assert world.bounds_m() == (0.0, 6.0, 0.0, 4.0)
    assert sum(1 for _ in world.segments()) == 4 + 4


def test_stops_are_poses_in_degrees_and_surfaces_can_be_redefined(tmp_path: Path) -> None:
    text = ROOM.replace("waypoints: [[1, 1], [5, 1]]", "stops: [[1, 1, 90], [2, 1, -45]]") + \
        "surfaces:\n  smooth: {kind: specular, critical_angle_deg: 20}\n  felt: {kind: diffuse}\n"
    world = load_world(write(tmp_path, text))
    assert [(s.x_m, s.y_m) for s in world.trajectory.stops] == [(1.0, 1.0), (2.0, 1.0)]
    assert world.trajectory.stops[0].theta_rad == pytest.approx(math.pi / 2)
    assert world.surface("smooth").critical_angle_deg == 20.0
    assert [s.name for s in world.surfaces] == ["smooth", "rough", "felt"]


# Each case: the file, the text of the line the error must name (None: the file itself),
# and fragments of the message.
BAD_WORLDS = [
    (ROOM + "wals: []\n", "wals:", ["wals", "unknown key (did you mean 'walls'?)"]),
    (ROOM + "surfaces:\n  glass: {kind: mirror}\n", "glass:",
     ["surfaces.glass.kind", "expected one of diffuse, specular; got 'mirror'"]),
    (ROOM + "surfaces:\n  glass:\n    kind: specular\n    critical_angle_deg: 95\n",
     "critical_angle_deg", ["surfaces.glass.critical_angle_deg", "< 90", "95"]),
    (ROOM + "surfaces:\n  felt:\n    kind: diffuse\n    critical_angle_deg: 30\n",
     "critical_angle_deg", ["surfaces.felt.critical_angle_deg", "only a specular surface"]),
    (ROOM + "surfaces: [smooth]\n", "surfaces:", ["surfaces", "expected a mapping"]),
    (ROOM.replace("surface: smooth", "surface: smoth"), "walls:",
     ["walls[0].surface", "unknown surface 'smoth' (did you mean 'smooth'?)", "smooth, rough"]),
    (ROOM.replace("{points:", "{pts:"), "walls:", ["walls[0].pts", "did you mean 'points'"]),
    (ROOM.replace("[[0, 0], [6, 0], [6, 4], [0, 4], [0, 0]]", "[[0, 0]]"), "walls:",
     ["walls[0].points", "at least 2 distinct points; got 1"]),
    (ROOM.replace("[6, 0], [6, 4]", "[6, 0], [6, 0]"), "walls:",
     ["walls[0].points[2]", "repeats the point before it"]),
    (ROOM.replace("[6, 4], [0, 4]", "[6, a], [0, 4]"), "walls:",
     ["walls[0].points[2]", "expected a finite number; got 'a'"]),
    (ROOM.replace("[6, 4], [0, 4]", "[6, 4, 1], [0, 4]"), "walls:",
     ["walls[0].points[2]", "expected a point [x, y]"]),
    (ROOM + "obstacles:\n  - points: [[2, 2], [3, 2], [2, 2]]\n", "obstacles:",
     ["obstacles[0].points", "at least 3 distinct points; got 2"]),
    (ROOM + "doorways:\n  - [[1, 1], [2, 2], [3, 3]]\n", "doorways:",
     ["doorways[0]", "expected a segment"]),
    (ROOM + "free: 3\n", "free:", ["free", "expected a list; got 3"]),
    ("walls:\n  - points: [[0, 0], [1, 0]]\n", None, ["needs a trajectory"]),
    ("trajectory:\n  waypoints: [[1, 1], [2, 1]]\n", None, ["at least one wall or obstacle"]),
    (ROOM.replace("  waypoints: [[1, 1], [5, 1]]", "  waypoints: [[1, 1], [5, 1]]\n  stops: []"),
     "trajectory:", ["trajectory", "not both"]),
    (ROOM + "  speed_m_s: 0\n", "speed_m_s", ["trajectory.speed_m_s", "> 0", "got 0"]),
    (ROOM + "  scan_rate_hz: fast\n", "scan_rate_hz", ["trajectory.scan_rate_hz", "'fast'"]),
    (ROOM + "  sped_m_s: 1\n", "sped_m_s", ["trajectory.sped_m_s", "did you mean 'speed_m_s'"]),
    (ROOM.replace("waypoints: [[1, 1], [5, 1]]", "stops: [[1, 1]]"), "stops:",
     ["trajectory.stops[0]", "expected a point [x, y, theta_deg]"]),
    (ROOM.replace("waypoints: [[1, 1], [5, 1]]", "waypoints: [[1, 1], [7, 1]]"), "waypoints:",
     ["trajectory.waypoints[1]", "crosses the wall segment [6.0, 0.0]-[6.0, 4.0]"]),
    (ROOM + "noise:\n  dropout: 1\n", "dropout", ["noise.dropout", "< 1"]),
    (ROOM + "noise:\n  range_sigma_m: -0.1\n", "range_sigma_m", ["noise.range_sigma_m", ">= 0"]),
    (ROOM + "noise:\n  sigma_m: 0.1\n", "sigma_m", ["noise.sigma_m", "unknown key"]),
    (ROOM + "noise: 0.1\n", "noise:", ["noise", "expected a mapping"]),
    (ROOM + "seed: -1\n", "seed:", ["seed", ">= 0"]),
    (ROOM + "seed: 1.5\n", "seed:", ["seed", "expected an integer"]),
    (ROOM + "seed: 1\nseed: 2\n", "seed: 2", ["seed", "given twice"]),
    (ROOM + "noise: [unclosed\n", None, ["not valid YAML"]),
]


@pytest.mark.parametrize(("text", "line_start", "fragments"), BAD_WORLDS)
def test_errors_name_file_line_key_and_what_is_valid(tmp_path: Path, text: str,
                                                     line_start: str | None,
                                                     fragments: list[str]) -> None:
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as caught:
        load_world(path)
    message = str(caught.value)
    if line_start is None:
        assert message.startswith(f"{path}")
    else:
        assert message.startswith(f"{path}:{line_of(text, line_start)}: "), message
    for fragment in fragments:
        assert fragment in message
    assert "\n" not in message


def test_a_missing_file_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read"):
        load_world(tmp_path / "absent.yaml")

"""Configuration: YAML files and ``--set`` overrides -> frozen dataclasses.

Every default is written once, here, with its unit and its source in the paper;
``configs/default.yaml`` mirrors these values (a test checks that they agree).
Keys carry their unit as a suffix (``_m``, ``_deg``); degrees exist only in keys
that say so and are converted to radians by the ``*_rad`` properties.

Files are read and checked by :mod:`sonarmap.yaml_tree`: errors name the file and line (or
the ``--set`` text), the key, what was expected and what is valid.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from sonarmap.errors import ConfigError
from sonarmap.yaml_tree import KeyPath, build_dataclass, read_yaml_tree


class Extent(enum.StrEnum):
    """How the grid's extent is chosen."""

    FIT = "fit"
    FIXED = "fixed"


class Firing(enum.StrEnum):
    """Firing scheme of the ring, used to group readings into scans (§6)."""

    INTERLACED = "interlaced"
    SEQUENTIAL = "sequential"


class NoEcho(enum.StrEnum):
    """What a reading without an echo (REP 117 ``+inf``) contributes."""

    IGNORE = "ignore"
    CLEAR = "clear"


class BeamModelName(enum.StrEnum):
    """The spatial interpretation models of §3."""

    QUADRATIC = "quadratic"
    EXPONENTIAL = "exponential"
    EXPONENTIAL_SIMPLIFIED = "exponential_simplified"


class SafetyBound(enum.StrEnum):
    """What bounds a reading's emptiness under the safety circle."""

    CIRCLE = "circle"
    SURFACES = "surfaces"


class IntegratorName(enum.StrEnum):
    """The integration methods of §2."""

    BAYES = "bayes"
    ADDITION = "addition"


class PoseSource(enum.StrEnum):
    """Where a ROS 2 recording's robot pose comes from."""

    AUTO = "auto"
    ODOMETRY = "odometry"
    TF = "tf"
    POSE_STAMPED = "pose_stamped"


class Infrared(enum.StrEnum):
    """What to do with ``sensor_msgs/Range`` readings of radiation type INFRARED."""

    SKIP = "skip"
    USE = "use"


class DecayKind(enum.StrEnum):
    """Decay toward unknown before each integration (§2.1, §2.2)."""

    NONE = "none"
    CONSTANT = "constant"
    DISTANCE = "distance"


def _key(default: Any, doc: str, **bounds: float) -> Any:
    """A config field: its default, one line of documentation and numeric bounds."""
    return field(default=default, metadata={"doc": doc, **bounds})


@dataclass(frozen=True)
class GridConfig:
    """The certainty grid (§2.1): square cells of side Δ."""

    resolution_m: float = _key(0.1, "cell size Δ; the paper used 0.1 m (§6)", gt=0)
    extent: Extent = _key(Extent.FIT, "fit: grow to cover every beam in the logs; fixed: origin_m, size_m")
    origin_m: tuple[float, float] = _key((0.0, 0.0), "fixed extent: world x, y of the lower-left corner")
    size_m: tuple[float, float] = _key((20.0, 20.0), "fixed extent: width, height", gt=0, le=1e6)
    margin_m: float = _key(0.5, "fit extent: border of unknown cells around the beams", ge=0, le=1e3)
    max_cells: int = _key(100_000_000, "refuse grids whose box (width x height) is larger, a guard "
                          "against wild poses; memory grows with the tiles observed", ge=1)


@dataclass(frozen=True)
class SensorConfig:
    """The transducer ring; defaults are the paper's 20 Polaroid transducers (§6)."""

    count: int = _key(20, "number of transducers in the ring (§6: 20)", ge=1, le=4096)
    first_angle_deg: float = _key(0.0, "direction of transducer 0, CCW from the robot's +x (REP 103)")
    spacing_deg: float = _key(18.0, "angle from transducer k to k+1, CCW (§6: 18); negative if clockwise")
    radius_m: float = _key(0.2, "transducer distance from the robot centre (not given in the paper)",
                           ge=0, le=100)
    beam_width_deg: float = _key(30.0, "ω, full width of the main lobe (§3; §6: about 30)", gt=0, lt=90)
    min_range_m: float = _key(0.2, "shortest measurable range (§6: 0.20 m)", ge=0)
    max_range_m: float = _key(7.0, "longest measurable range; readings >= it mean no echo (§6: 7.0 m)",
                              gt=0, le=1000)
    max_error_m: float = _key(0.1, "ε, maximum range error (§3; not given in the paper)", gt=0)
    firing: Firing = _key(Firing.INTERLACED, "groups readings without a scan column into scans (§6)")
    no_echo: NoEcho = _key(
        NoEcho.IGNORE, "no-echo readings: ignore, or clear the beam to max range (see README)"
    )
    no_echo_weight: float = _key(0.5, "clear: scale of a no-echo reading's emptiness", gt=0, le=1)

    @property
    def first_angle_rad(self) -> float:
        return math.radians(self.first_angle_deg)

    @property
    def spacing_rad(self) -> float:
        return math.radians(self.spacing_deg)

    @property
    def beam_width_rad(self) -> float:
        """ω in radians."""
        return math.radians(self.beam_width_deg)


@dataclass(frozen=True)
class BeamConfig:
    """The spatial interpretation model (§3)."""

    model: BeamModelName = _key(
        BeamModelName.EXPONENTIAL, "quadratic (§3.1), exponential or exponential_simplified (§3.2)"
    )


@dataclass(frozen=True)
class SafetyCircleConfig:
    """The safety circle (§4): emptiness bounded by the minimum range over the half-scan."""

    enabled: bool = _key(True, "replace E_r by e^(-δ/M), M the half-scan's minimum range (§4)")
    window_s: float = _key(
        1.0, "the current scan: each transducer's latest reading at most this old", gt=0, le=1e6
    )
    confine: bool = _key(True, "end emptiness at the circle, δ <= min(R, M) - ε (beyond the paper)")
    bound: SafetyBound = _key(
        SafetyBound.SURFACES, "circle: M the half-scan's nearest echo (§4); surfaces: the nearest "
        "smooth plane of the scan that could mirror the beam (beyond the paper)")
    critical_angle_deg: float = _key(
        10.0, "surfaces: γ, no larger than the smallest critical angle of smooth surfaces",
        gt=0, lt=90)
    known_surfaces: bool = _key(
        True, "fuse twice: an echo whose arc lies on a cell the first pass labels occupied keeps its "
        "emptiness up to the nearest occupied cell of its lobe, beyond M, never past R (beyond the paper)")

    @property
    def critical_angle_rad(self) -> float:
        return math.radians(self.critical_angle_deg)


@dataclass(frozen=True)
class DoorwayConfig:
    """Doorway detection (§5): thresholds, and the doorway exemption from the safety circle."""

    exemption: bool = _key(True, "no safety circle for readings recognised as doorways (§5)")
    clear_opening: bool = _key(
        True, "fuse twice: echoes whose arcs cross a recognised doorway's opening put no occupancy "
        "(beyond the paper)")
    # Learned by `sonarmap detect-doors train` on seeds 0-3 of the laboratory and corridor worlds,
    # as §5 says the constants are obtained, with one window per reading; with the two windows
    # `make bench-doors` learns 42°, 0.16 m (README, Doorway benchmark: why 29° is kept).
    max_angle_deg: float = _key(29.0, "max_angle: |α - 90°| and |β - α| below it (§5; learned, see README)",
                                gt=0, le=90)
    max_dist_m: float = _key(0.16, "max_dist: |d| below it (§5; learned, see README)", gt=0, le=100)
    min_depth_m: float = _key(0.5, "d3 must reach this far beyond the wall (not in the paper)",
                              ge=0, le=100)
    min_sightings: int = _key(2, "a doorway needs this many recognitions (not in the paper)",
                              ge=1, le=1000000)


@dataclass(frozen=True)
class IntegratorConfig:
    """The integration method (§2) and the bound on one reading's evidence."""

    method: IntegratorName = _key(IntegratorName.BAYES, "bayes (§2.2) or addition (§2.1)")
    max_confidence: float = _key(
        0.95, "c: one reading asserts P(R|Oc) in [1-c, c] (bayes), r_E, r_O <= c (addition)",
        gt=0.5, le=0.99,
    )


@dataclass(frozen=True)
class DecayConfig:
    """Decay toward unknown before each integration (§2.1, §2.2)."""

    kind: DecayKind = _key(DecayKind.NONE, "none; constant: multiply by factor; distance: by f(d)")
    factor: float = _key(0.99, "constant decay: the multiplier m", gt=0, le=1)
    sigma_m: float = _key(1.0, "distance decay: σ of f(d) = 1 - exp(-d²/2σ²)/sqrt(2πσ²)",
                          ge=1e-3, le=1e6)


@dataclass(frozen=True)
class DecisionConfig:
    """Decision making (§2): thresholds on P(Oc), or on (1 + p_O - p_E)/2 for addition."""

    occupied_threshold: float = _key(0.65, "label occupied above this (map_server default)", gt=0.5, lt=1)
    empty_threshold: float = _key(0.25, "label empty below this (nav2 default)", gt=0, lt=0.5)


@dataclass(frozen=True)
class OutputConfig:
    """Pictures written by ``fuse``."""

    png_scale: int = _key(4, "pixels per cell side in map.png and probability.png", ge=1, le=64)
    draw_path: bool = _key(True, "draw the robot's path on map.png")


@dataclass(frozen=True)
class InputConfig:
    """Reading logs."""

    allow_unknown_columns: bool = _key(False, "ignore CSV columns outside the log contract")


@dataclass(frozen=True)
class RosConfig:
    """Reading ROS 2 recordings (MCAP): topics, frames and the pose source; empty means auto."""

    range_topics: tuple[str, ...] = _key((), "sensor_msgs/Range topics to read; [] = every one")
    pose_source: PoseSource = _key(
        PoseSource.AUTO, "auto (odometry, else tf, else pose_stamped), odometry, tf or pose_stamped"
    )
    pose_topic: str = _key("", "odometry: nav_msgs/Odometry topic ('' = /odom); pose_stamped: "
                               "geometry_msgs/PoseStamped topic ('' = the only one)")
    base_frame: str = _key("", "the robot's frame ('' = odometry child_frame_id, else base_link "
                               "or base_footprint)")
    fixed_frame: str = _key("", "tf: the frame the pose is in ('' = map if /tf reaches it, else odom)")
    infrared: Infrared = _key(Infrared.SKIP, "INFRARED Range readings: skip (counted), or use "
                                             "them like sonar readings")
    reorder_window_s: float = _key(
        1.0, "Range readings are put in header.stamp order within this window; one stamped "
             "earlier than a reading already given out is skipped (late_stamp)", ge=0, le=3600
    )


@dataclass(frozen=True)
class Config:
    """The whole effective configuration of one run."""

    grid: GridConfig = field(default_factory=GridConfig)
    sensors: SensorConfig = field(default_factory=SensorConfig)
    beam: BeamConfig = field(default_factory=BeamConfig)
    safety_circle: SafetyCircleConfig = field(default_factory=SafetyCircleConfig)
    doorway: DoorwayConfig = field(default_factory=DoorwayConfig)
    integrator: IntegratorConfig = field(default_factory=IntegratorConfig)
    decay: DecayConfig = field(default_factory=DecayConfig)
    decision: DecisionConfig = field(default_factory=DecisionConfig)
    output: OutputConfig = field(default_factory=OutputConfig)
    input: InputConfig = field(default_factory=InputConfig)
    ros: RosConfig = field(default_factory=RosConfig)




def load_config(path: str | Path | None = None, overrides: Sequence[str] = (),
                thresholds: str | Path | None = None) -> Config:
    """Read a YAML file (or start from the defaults) and apply ``key.path=value`` overrides.

    Parameters
    ----------
    path
        A YAML file; keys it omits keep their defaults.  ``None`` means the defaults.
    overrides
        ``--set`` texts such as ``grid.resolution_m=0.05``; values are parsed as YAML.
    thresholds
        A doorway thresholds file (``sonarmap detect-doors train``): a ``doorway:``
        section only, applied over ``path`` and under ``overrides``.

    Raises
    ------
    ConfigError
        For unreadable files, unknown keys, wrong types and out-of-range values.
    """
    tree: dict[str, Any] = {}
    origin: dict[KeyPath, str] = {}
    if path is not None:
        tree = read_yaml_tree(Path(path), origin)
    if thresholds is not None:
        doorway = read_yaml_tree(Path(thresholds), origin, "a doorway: section")
        if set(doorway) != {"doorway"} or not isinstance(doorway["doorway"], dict):
            raise ConfigError(str(thresholds), "", "a thresholds file holds a doorway: section "
                                                   "and nothing else")
        tree.setdefault("doorway", {}).update(doorway["doorway"])
    for text in overrides:
        _merge_override(tree, origin, text)
    config: Config = build_dataclass(Config, tree, (), origin, "")
    _check_consistency(config, origin)
    return config


def _merge_override(tree: dict[str, Any], origin: dict[KeyPath, str], text: str) -> None:
    source = f"--set {text}"
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key or not raw.strip():
        raise ConfigError(source, "", "expected KEY=VALUE, e.g. --set grid.resolution_m=0.05")
    try:
        value = yaml.safe_load(raw)
    except (yaml.YAMLError, ValueError) as err:
        raise ConfigError(source, key, f"value is not valid YAML: {raw!r}") from err
    parts = tuple(key.split("."))
    node = tree
    for depth, part in enumerate(parts[:-1]):
        child = node.setdefault(part, {})
        origin.setdefault(parts[: depth + 1], source)
        if not isinstance(child, dict):
            raise ConfigError(source, ".".join(parts[: depth + 1]), "is a value, not a section")
        node = child
    node[parts[-1]] = value
    origin[parts] = source


def _check_consistency(config: Config, origin: dict[KeyPath, str]) -> None:
    """Checks that involve more than one key."""
    sensors, grid = config.sensors, config.grid
    if sensors.min_range_m >= sensors.max_range_m:
        raise ConfigError(origin.get(("sensors", "min_range_m"), "defaults"), "sensors.min_range_m",
                          f"must be below sensors.max_range_m ({sensors.max_range_m}); "
                          f"got {sensors.min_range_m}")
    if sensors.max_error_m < grid.resolution_m / 2:
        raise ConfigError(
            origin.get(("sensors", "max_error_m"), origin.get(("grid", "resolution_m"), "defaults")),
            "sensors.max_error_m",
            f"must be at least half of grid.resolution_m ({grid.resolution_m / 2:g} m), or the "
            f"occupied arc [R-ε, R+ε] can fall between cell centres; got {sensors.max_error_m}",
        )


def thresholds_to_yaml(doorway: DoorwayConfig, comment: str) -> str:
    """A thresholds file: ``comment`` (lines) and the doorway section's two thresholds."""
    values = {"max_angle_deg": doorway.max_angle_deg, "max_dist_m": doorway.max_dist_m}
    heading = "".join(f"# {line}\n" for line in comment.splitlines())
    return heading + yaml.safe_dump({"doorway": values}, sort_keys=False)


def config_to_dict(config: Any) -> dict[str, Any]:
    """Plain, YAML- and JSON-ready data: enums as their names, tuples as lists."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if dataclasses.is_dataclass(value):
            out[f.name] = config_to_dict(value)
        elif isinstance(value, enum.Enum):
            out[f.name] = value.value
        elif isinstance(value, tuple):
            out[f.name] = list(value)
        else:
            out[f.name] = value
    return out


def config_to_yaml(config: Config, *, comments: bool = True) -> str:
    """The effective configuration as YAML, each key followed by its documentation."""
    if not comments:
        return yaml.safe_dump(config_to_dict(config), sort_keys=False)
    lines: list[str] = []
    for section in dataclasses.fields(config):
        part = getattr(config, section.name)
        lines.append(f"{section.name}:")
        for f in dataclasses.fields(part):
            value = config_to_dict(part)[f.name]
            text = yaml.safe_dump(value, default_flow_style=True).strip()
            text = text.removesuffix("\n...").removesuffix("...").strip()
            lines.append(f"  {f.name}: {text}  # {f.metadata['doc']}")
    return "\n".join(lines) + "\n"


__all__ = [
    "BeamModelName", "Config", "DecayKind", "Extent", "Firing", "Infrared", "IntegratorName",
    "NoEcho", "PoseSource",
    "config_to_dict", "config_to_yaml", "load_config",
]

"""Planar poses from ROS messages: headings, stamped timelines, tf chains and interpolation.

Every transform is projected onto the floor plane before it is used (REP 103: x
forward, y left, z up, angles counter-clockwise): its x, y and the yaw of its
rotation; z, roll and pitch are dropped.  Chains compose these planar
transforms, which is exact for a robot on a level floor with level sensors.

A pose at a time between two stamped poses is interpolated: position linearly,
heading along the shorter arc (so 179° to -179° passes through 180°, not 0°).
A time outside a timeline's first and last stamp has no pose (tf2 refuses to
extrapolate too); a time equal to a stamp gets that pose exactly.
"""

from __future__ import annotations

import math
from array import array
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]
BoolArray = npt.NDArray[np.bool_]
MAX_CHAIN = 64  # frames walked before a chain is taken to be a loop in a damaged tree


def quaternion_yaw(x: float, y: float, z: float, w: float) -> float:
    """The heading (rad, CCW about +z) of the x axis rotated by the quaternion (x, y, z, w)."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def wrap_angle(angle_rad: FloatArray) -> FloatArray:
    """Angles in [-pi, pi]; one already there is returned unchanged, to the last bit."""
    wrapped: FloatArray = np.where(np.abs(angle_rad) <= np.pi, angle_rad,
                                   np.mod(angle_rad + np.pi, 2.0 * np.pi) - np.pi)
    return wrapped


@dataclass(frozen=True)
class Planar:
    """A transform in the plane: the child frame's origin and heading in the parent frame."""

    x_m: float
    y_m: float
    yaw_rad: float

    def then(self, child: Planar) -> Planar:
        """This transform followed by ``child`` (parent <- self <- child)."""
        cos_t, sin_t = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return Planar(self.x_m + cos_t * child.x_m - sin_t * child.y_m,
                      self.y_m + sin_t * child.x_m + cos_t * child.y_m,
                      math.remainder(self.yaw_rad + child.yaw_rad, math.tau))


IDENTITY = Planar(0.0, 0.0, 0.0)


@dataclass
class Timeline:
    """Stamped planar poses in arrival order, kept as compact arrays (not messages)."""

    time_ns: array[int] = field(default_factory=lambda: array("q"))
    x_m: array[float] = field(default_factory=lambda: array("d"))
    y_m: array[float] = field(default_factory=lambda: array("d"))
    yaw_rad: array[float] = field(default_factory=lambda: array("d"))

    def append(self, time_ns: int, pose: Planar) -> None:
        self.time_ns.append(time_ns)
        self.x_m.append(pose.x_m)
        self.y_m.append(pose.y_m)
        self.yaw_rad.append(pose.yaw_rad)

    def __len__(self) -> int:
        return len(self.time_ns)

    def span_ns(self) -> tuple[int, int]:
        return min(self.time_ns), max(self.time_ns)

    def at(self, time_ns: IntArray) -> tuple[FloatArray, FloatArray, FloatArray, BoolArray]:
        """x, y, yaw at each time, and whether the time lies within the timeline."""
        stamps = np.frombuffer(self.time_ns, dtype=np.int64)
        order = np.argsort(stamps, kind="stable")
        stamps = stamps[order]
        xs, ys, yaws = (np.frombuffer(a, dtype=np.float64)[order]
                        for a in (self.x_m, self.y_m, self.yaw_rad))
        inside = (time_ns >= stamps[0]) & (time_ns <= stamps[-1])
        # The last pose at or before t, and the next one: t on a stamp gets f = 0, that pose.
        before = np.clip(np.searchsorted(stamps, time_ns, side="right") - 1, 0, stamps.size - 1)
        after = np.minimum(before + 1, stamps.size - 1)
        gap = (stamps[after] - stamps[before]).astype(np.float64)
        since = (time_ns - stamps[before]).astype(np.float64)
        f = np.divide(since, gap, out=np.zeros_like(since), where=gap > 0)
        f = np.where(inside, f, 0.0)
        x = xs[before] * (1.0 - f) + xs[after] * f
        y = ys[before] * (1.0 - f) + ys[after] * f
        turn = wrap_angle(yaws[after] - yaws[before])
        yaw = np.where(f > 0, wrap_angle(yaws[before] + f * turn), yaws[before])
        return x, y, yaw, inside


def compose(parent: tuple[FloatArray, FloatArray, FloatArray],
            child: tuple[FloatArray, FloatArray, FloatArray]
            ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Element-wise ``parent`` followed by ``child`` (x, y, yaw arrays, or scalars)."""
    px, py, pyaw = parent
    cx, cy, cyaw = child
    cos_t, sin_t = np.cos(pyaw), np.sin(pyaw)
    return px + cos_t * cx - sin_t * cy, py + sin_t * cx + cos_t * cy, wrap_angle(pyaw + cyaw)


class FrameTree:
    """The tf tree: /tf_static transforms and /tf timelines, each frame linked to its parent.

    A frame that a second parent claims keeps its first (tf is a tree); the
    conflict is remembered for a warning.
    """

    def __init__(self) -> None:
        self.static: dict[str, tuple[str, Planar]] = {}
        self.dynamic: dict[str, tuple[str, Timeline]] = {}
        self.conflicts: set[str] = set()

    def add_static(self, parent: str, child: str, transform: Planar) -> None:
        known = self.static.get(child)
        if known is not None and known[0] != parent:
            self.conflicts.add(f"{child} (in /tf_static under {known[0]} and {parent})")
            return
        self.static[child] = (parent, transform)  # a later message replaces an earlier one

    def add_dynamic(self, parent: str, child: str, time_ns: int, transform: Planar) -> None:
        known = self.dynamic.get(child)
        if known is None:
            known = self.dynamic[child] = (parent, Timeline())
        elif known[0] != parent:
            self.conflicts.add(f"{child} (in /tf under {known[0]} and {parent})")
            return
        known[1].append(time_ns, transform)

    def frames(self) -> set[str]:
        names = set(self.static) | set(self.dynamic)
        names.update(parent for parent, _ in self.static.values())
        names.update(parent for parent, _ in self.dynamic.values())
        return names

    def static_chain(self, base: str, frame: str) -> tuple[list[str], Planar] | None:
        """The frames from ``base`` down to ``frame`` through /tf_static, and their transform."""
        names, transform = [frame], IDENTITY
        while names[-1] != base:
            link = self.static.get(names[-1])
            if link is None or len(names) > MAX_CHAIN:
                return None
            parent, step = link
            transform = step.then(transform)
            names.append(parent)
        return names[::-1], transform

    def chain(self, fixed: str, base: str) -> list[str] | None:
        """The frames from ``fixed`` down to ``base`` (a /tf link first, else /tf_static), if any."""
        names = [base]
        while names[-1] != fixed:
            child = names[-1]
            link = self.dynamic.get(child) or self.static.get(child)
            if link is None or len(names) > MAX_CHAIN:
                return None
            names.append(link[0])
        return names[::-1]

    def pose_at(self, names: list[str], time_ns: IntArray
                ) -> tuple[FloatArray, FloatArray, FloatArray, BoolArray]:
        """The pose of the chain's last frame in its first, at each time, and which are known.

        Every /tf link with two or more stamps must cover the time; a link stamped
        once is held (a static transform sent on /tf).
        """
        zeros = np.zeros(time_ns.shape)
        pose: tuple[FloatArray, FloatArray, FloatArray] | None = None
        inside = np.ones(time_ns.shape, dtype=bool)
        for child in names[1:]:
            dynamic = self.dynamic.get(child)
            if dynamic is not None:
                timeline = dynamic[1]
                x, y, yaw, covered = timeline.at(time_ns)
                if len(timeline) > 1:
                    inside &= covered
            else:
                step = self.static[child][1]
                x, y, yaw = zeros + step.x_m, zeros + step.y_m, zeros + step.yaw_rad
            # The first link is the pose itself, not composed with identity: no rounding.
            pose = (x, y, yaw) if pose is None else compose(pose, (x, y, yaw))
        if pose is None:
            return zeros, zeros, zeros, inside
        return pose[0], pose[1], pose[2], inside

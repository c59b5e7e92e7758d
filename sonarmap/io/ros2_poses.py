"""Which robot pose a ROS 2 recording gives, and the pose at any time.

``ros.pose_source``:

odometry
    ``nav_msgs/msg/Odometry`` on ``ros.pose_topic``, by default ``/odom`` (or
    the only Odometry topic when there is no ``/odom``): the pose of its
    ``child_frame_id``, which is the base frame unless ``ros.base_frame`` says.
tf
    the ``/tf`` chain (``/tf_static`` links may take part) from
    ``ros.fixed_frame`` (default: ``map`` when the chain reaches it, else
    ``odom``, REP 105) down to the base frame (default: ``base_link``, else
    ``base_footprint``).
pose_stamped
    ``geometry_msgs/msg/PoseStamped`` on ``ros.pose_topic`` (default: the only
    such topic): the base frame's pose in the message's frame.
auto
    ``ros.pose_topic`` when set, read as what it holds; else the first of
    odometry, tf, pose_stamped that the file has.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

from sonarmap.config import PoseSource, RosConfig
from sonarmap.errors import InputError
from sonarmap.io.ros2_frames import BoolArray, FloatArray, FrameTree, IntArray, Timeline

DEFAULT_ODOMETRY_TOPIC = "/odom"
FIXED_FRAMES = ("map", "odom")
BASE_FRAMES = ("base_link", "base_footprint")


class HasTimeline(Protocol):
    frame: str
    child_frame: str
    timeline: Timeline


@dataclass(frozen=True)
class PoseChoice:
    """The pose source chosen: a timeline of one topic, or a chain of tf frames."""

    description: str
    base_frame: str
    timeline: Timeline | None = None
    frames: FrameTree | None = None
    chain: tuple[str, ...] = ()
    notes: tuple[str, ...] = field(default=())

    def at(self, time_ns: IntArray) -> tuple[FloatArray, FloatArray, FloatArray, BoolArray]:
        """x, y, heading of the base frame at each time, and whether the time has a pose."""
        if self.timeline is not None:
            return self.timeline.at(time_ns)
        assert self.frames is not None
        return self.frames.pose_at(list(self.chain), time_ns)

    def span_ns(self) -> tuple[int, int] | None:
        """The first and last time (ns) that has a pose (start > end: none has); None: all do.

        A time has a pose exactly when :meth:`at` says it is inside: within a
        timeline's first and last stamp, within every moving link's of a chain
        (a link stamped once is held).
        """
        if self.timeline is not None:
            return self.timeline.span_ns()
        assert self.frames is not None
        spans = [self.frames.dynamic[c][1].span_ns() for c in self.chain[1:]
                 if c in self.frames.dynamic and len(self.frames.dynamic[c][1]) > 1]
        if not spans:
            return None
        return max(s[0] for s in spans), min(s[1] for s in spans)

    def span_text(self) -> str:
        """The time span the pose covers, for messages."""
        span = self.span_ns()
        if span is None:
            return "all time (no moving link)"
        return f"{span[0] / 1e9:.9f} s to {span[1] / 1e9:.9f} s"


def choose_pose(path: Path, ros: RosConfig, odometry: Mapping[str, HasTimeline],
                poses: Mapping[str, HasTimeline], frames: FrameTree) -> PoseChoice:
    """The pose source ``ros`` asks for, or the first the file has; InputError if none."""
    source = ros.pose_source
    if source is PoseSource.AUTO and ros.pose_topic:
        if ros.pose_topic in odometry:
            source = PoseSource.ODOMETRY
        elif ros.pose_topic in poses:
            source = PoseSource.POSE_STAMPED
        else:
            raise InputError(f"{path}: ros.pose_topic {ros.pose_topic} has no nav_msgs/msg/Odometry "
                             f"or geometry_msgs/msg/PoseStamped messages{_found(odometry, poses)}")
    choosers = {PoseSource.ODOMETRY: _odometry, PoseSource.TF: _tf,
                PoseSource.POSE_STAMPED: _pose_stamped}
    order = list(choosers) if source is PoseSource.AUTO else [source]
    for kind in order:
        choice = choosers[kind](ros, odometry, poses, frames)
        if choice is not None:
            return choice
    if source is PoseSource.AUTO:
        raise InputError(f"{path}: no robot pose: no nav_msgs/msg/Odometry on "
                         f"{ros.pose_topic or DEFAULT_ODOMETRY_TOPIC}, no /tf chain from "
                         f"{ros.fixed_frame or ' or '.join(FIXED_FRAMES)} to "
                         f"{ros.base_frame or ' or '.join(BASE_FRAMES)}, no "
                         f"geometry_msgs/msg/PoseStamped{_found(odometry, poses)}; "
                         f"set ros.pose_source, ros.pose_topic or the frames")
    raise InputError(f"{path}: ros.pose_source is {source.value}, but {_missing(source, ros)}"
                     f"{_found(odometry, poses)}{_tf_frames(frames)}")


def _odometry(ros: RosConfig, odometry: Mapping[str, HasTimeline],
              poses: Mapping[str, HasTimeline], frames: FrameTree) -> PoseChoice | None:
    topic = ros.pose_topic or (DEFAULT_ODOMETRY_TOPIC if DEFAULT_ODOMETRY_TOPIC in odometry
                               else _only(odometry))
    if topic is None or topic not in odometry:
        return None
    found = odometry[topic]
    base = ros.base_frame or found.child_frame or BASE_FRAMES[0]
    notes: tuple[str, ...] = ()
    if ros.base_frame and found.child_frame and found.child_frame != ros.base_frame:
        notes = (f"{topic}: the odometry is of {found.child_frame}; it is taken as the pose of "
                 f"ros.base_frame {ros.base_frame}",)
    return PoseChoice(f"nav_msgs/msg/Odometry on {topic}, {found.frame or '?'} -> {base}", base,
                      timeline=found.timeline, notes=notes)


def _tf(ros: RosConfig, odometry: Mapping[str, HasTimeline],
        poses: Mapping[str, HasTimeline], frames: FrameTree) -> PoseChoice | None:
    for base in (ros.base_frame,) if ros.base_frame else BASE_FRAMES:
        for fixed in (ros.fixed_frame,) if ros.fixed_frame else FIXED_FRAMES:
            chain = frames.chain(fixed, base)
            if chain is not None and any(c in frames.dynamic for c in chain[1:]):
                return PoseChoice(f"/tf {' -> '.join(chain)}", base, frames=frames,
                                  chain=tuple(chain))
    return None


def _pose_stamped(ros: RosConfig, odometry: Mapping[str, HasTimeline],
                  poses: Mapping[str, HasTimeline], frames: FrameTree) -> PoseChoice | None:
    topic = ros.pose_topic or _only(poses)
    if topic is None or topic not in poses:
        return None
    base = ros.base_frame or next((b for b in BASE_FRAMES if b in frames.frames()), BASE_FRAMES[0])
    return PoseChoice(f"geometry_msgs/msg/PoseStamped on {topic}, {poses[topic].frame or '?'} -> "
                      f"{base}", base, timeline=poses[topic].timeline)


def _only(topics: Mapping[str, HasTimeline]) -> str | None:
    return next(iter(topics)) if len(topics) == 1 else None


def _missing(source: PoseSource, ros: RosConfig) -> str:
    if source is PoseSource.ODOMETRY:
        return (f"there is no nav_msgs/msg/Odometry on {ros.pose_topic or DEFAULT_ODOMETRY_TOPIC}"
                + ("" if ros.pose_topic else " (and not exactly one other Odometry topic)"))
    if source is PoseSource.TF:
        return (f"/tf has no chain from {ros.fixed_frame or ' or '.join(FIXED_FRAMES)} to "
                f"{ros.base_frame or ' or '.join(BASE_FRAMES)}")
    return (f"there is no geometry_msgs/msg/PoseStamped on {ros.pose_topic}" if ros.pose_topic
            else "there is not exactly one geometry_msgs/msg/PoseStamped topic (set ros.pose_topic)")


def _found(odometry: Mapping[str, HasTimeline], poses: Mapping[str, HasTimeline]) -> str:
    parts = [f"Odometry on {', '.join(sorted(odometry))}" if odometry else "",
             f"PoseStamped on {', '.join(sorted(poses))}" if poses else ""]
    found = "; ".join(p for p in parts if p)
    return f" (the file has {found})" if found else ""


def _tf_frames(frames: FrameTree) -> str:
    names = sorted(frames.frames())
    if not names:
        return ""
    shown = ", ".join(names[:12]) + (", ..." if len(names) > 12 else "")
    return f" (tf frames: {shown})"

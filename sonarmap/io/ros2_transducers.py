"""The transducers of a ROS 2 recording: where each is mounted and which index it gets.

A transducer is one ``header.frame_id`` of ``sensor_msgs/Range`` messages (the
topic when the frame is empty).  Its mount, in the robot's base frame, comes
from the ``/tf_static`` chain from the base frame down to its frame (REP 105
frames; the chain is composed, e.g. base_link -> sonar_ring -> sonar_3), else
from the configured ring (``sensors.*``) at the index a trailing number of its
frame or topic names (``sonar_3``, ``sonar3_link``, ``/sonar/3/range``).

Index: the number its frame or topic names when no other transducer names the
same one; the others get the smallest unused indices in the order of their
mount's yaw (counter-clockwise from the robot's +x, REP 103), so that the
firing order and the ring order of §5 follow the ring.
"""

from __future__ import annotations

import math
import re
from collections import Counter
from dataclasses import dataclass

from sonarmap.config import SensorConfig
from sonarmap.io.csv_log import MAX_INDEX
from sonarmap.io.ros2_frames import FrameTree, Planar
from sonarmap.ring import ring_mounts

_NUMBERED = re.compile(r"(\d+)(?:_link|_frame|_range|/range)?$")


@dataclass
class Transducer:
    """One frame of Range readings, as first seen."""

    frame: str
    topic: str
    readings: int = 0


@dataclass(frozen=True)
class Placement:
    """Where a transducer sits: its index, mount in the base frame, and the mount's source."""

    index: int
    mount: Planar
    source: str


def name_number(name: str) -> int | None:
    """The number a frame or topic name ends with (before a _link, _frame or range suffix)."""
    match = _NUMBERED.search(name)
    if match is None or len(match.group(1)) > len(str(MAX_INDEX)) or int(match.group(1)) > MAX_INDEX:
        return None  # no number, or one no index column can hold: placed like an unnumbered frame
    return int(match.group(1))


def place_transducers(transducers: list[Transducer], frames: FrameTree, base_frame: str,
                      sensors: SensorConfig) -> list[Placement | None]:
    """The placement of each transducer (``None``: no mount known, its readings are skipped)."""
    ring_x, ring_y, ring_yaw = ring_mounts(sensors)
    mounts: list[tuple[Planar, str] | None] = []
    numbers: list[int | None] = []
    for transducer in transducers:
        number = name_number(transducer.frame) if transducer.frame else None
        named_by = f"frame {transducer.frame}"
        if number is None:
            number, named_by = name_number(transducer.topic), f"topic {transducer.topic}"
        numbers.append(number)
        chain = frames.static_chain(base_frame, transducer.frame) if transducer.frame else None
        if chain is not None:
            mounts.append((chain[1], "/tf_static " + " -> ".join(chain[0])))
        elif number is not None and number < sensors.count:
            mounts.append((Planar(float(ring_x[number]), float(ring_y[number]),
                                  float(ring_yaw[number])),
                           f"configured ring, transducer {number} (named by its {named_by}; "
                           f"no /tf_static chain from {base_frame})"))
        else:
            mounts.append(None)
    indices = _indices(numbers, mounts)
    return [None if mount is None else Placement(index, *mount)
            for index, mount in zip(indices, mounts, strict=True)]


def _indices(numbers: list[int | None], mounts: list[tuple[Planar, str] | None]) -> list[int]:
    """A named number where unique among the placed transducers, else by mount yaw."""
    yaws = {i: mount[0].yaw_rad for i, mount in enumerate(mounts) if mount is not None}
    named = Counter(numbers[i] for i in yaws)
    indices = [-1] * len(mounts)
    for i in yaws:
        number = numbers[i]
        if number is not None and named[number] == 1:
            indices[i] = number
    taken = set(indices)
    rest = sorted((i for i in yaws if indices[i] < 0),
                  key=lambda i: (math.remainder(yaws[i], math.tau) % math.tau, i))
    free = (k for k in range(len(mounts) + len(taken)) if k not in taken)
    for i, k in zip(rest, free, strict=False):
        indices[i] = k
    return indices


def unplaced_message(transducer: Transducer, base_frame: str, sensors: SensorConfig) -> str:
    """Why a transducer has no mount, and what would give it one."""
    return (f"Range frame {transducer.frame or '(empty)'} on {transducer.topic}: no /tf_static "
            f"chain from {base_frame} and no ring number (0..{sensors.count - 1}) at the end of "
            f"its frame or topic name; its {transducer.readings:,} readings are skipped (record "
            f"/tf_static, or set ros.base_frame)")

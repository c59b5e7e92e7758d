"""Decision making (§2): label every cell occupied, empty or unknown."""

from __future__ import annotations

import enum

import numpy as np
import numpy.typing as npt

from sonarmap.config import DecisionConfig


class Label(enum.IntEnum):
    """Cell labels, valued as in ROS ``nav_msgs/OccupancyGrid``."""

    UNKNOWN = -1
    EMPTY = 0
    OCCUPIED = 100


def label_cells(
    occupancy: npt.NDArray[np.floating], config: DecisionConfig
) -> npt.NDArray[np.int8]:
    """Occupied above ``occupied_threshold``, empty below ``empty_threshold``, else unknown.

    ``occupancy`` is P(Oc) for Bayes and (1 + p_O - p_E)/2 for probability
    addition (see :mod:`sonarmap.integrators`); both put unknown at 0.5.
    """
    labels = np.full(occupancy.shape, Label.UNKNOWN, dtype=np.int8)
    labels[occupancy > config.occupied_threshold] = Label.OCCUPIED
    labels[occupancy < config.empty_threshold] = Label.EMPTY
    return labels

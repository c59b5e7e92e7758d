"""The transducer ring (§6): where each transducer sits on the robot and where it looks."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from sonarmap.config import SensorConfig

FloatArray = npt.NDArray[np.float64]


def ring_mounts(config: SensorConfig) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Mount x, y (metres) and yaw (radians) of each transducer in the robot frame.

    Transducer k looks along first_angle + k·spacing (counter-clockwise, REP 103)
    and sits ``radius_m`` from the robot centre in that direction.
    """
    yaw = config.first_angle_rad + config.spacing_rad * np.arange(config.count, dtype=np.float64)
    x: FloatArray = config.radius_m * np.cos(yaw)
    y: FloatArray = config.radius_m * np.sin(yaw)
    return x, y, yaw

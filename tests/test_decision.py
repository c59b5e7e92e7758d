"""Decision making (§2): thresholds are strict, values as in nav_msgs/OccupancyGrid."""

from __future__ import annotations

import numpy as np

from sonarmap.config import load_config
from sonarmap.decision import Label, label_cells


def test_labels_are_strictly_beyond_the_thresholds() -> None:
    decision = load_config().decision  # 0.25 / 0.65
    occupancy = np.array([0.0, 0.2499, 0.25, 0.5, 0.65, 0.6501, 1.0])
    assert label_cells(occupancy, decision).tolist() == [0, 0, -1, -1, -1, 100, 100]
    assert [label.value for label in Label] == [-1, 0, 100]

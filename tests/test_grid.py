"""Grid geometry: fitted and fixed extents."""

from __future__ import annotations

import pytest

from sonarmap.config import load_config
from sonarmap.errors import InputError
from sonarmap.grid import grid_for


def test_a_fitted_grid_covers_the_bounds_plus_margin_on_multiples_of_the_resolution() -> None:
    config = load_config(None, ["grid.margin_m=0.25"]).grid
    grid = grid_for(config, (0.33, 2.01, -1.07, 0.5))
    assert (grid.origin_x_m, grid.origin_y_m) == (0.0, -1.4)
    assert grid.origin_x_m + grid.width * 0.1 >= 2.26 - 1e-9
    assert grid.origin_y_m + grid.height * 0.1 >= 0.75 - 1e-9
    assert grid.cell_of(0.33, -1.07) == (3, 3)
    assert grid.cell_centre(0, 0) == pytest.approx((0.05, -1.35))


def test_a_fixed_grid_ignores_the_bounds() -> None:
    config = load_config(None, ["grid.extent=fixed", "grid.origin_m=[-5, -5]",
                                "grid.size_m=[10, 4]"]).grid
    grid = grid_for(config, (100.0, 200.0, 100.0, 200.0))
    assert (grid.origin_x_m, grid.origin_y_m, grid.width, grid.height) == (-5, -5, 100, 40)
    assert grid.shape == (40, 100)


def test_wild_poses_do_not_allocate_a_wild_grid() -> None:
    config = load_config().grid
    with pytest.raises(InputError, match=r"grid\.max_cells"):
        grid_for(config, (0.0, 1e6, 0.0, 1e6))

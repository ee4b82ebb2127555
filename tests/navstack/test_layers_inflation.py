"""Inflation layer: costmap_2d's cost formula, unknown handling and incremental updates."""

from __future__ import annotations

import math

import numpy as np
import pytest

from navstack.costmap import (
    FREE_SPACE,
    INSCRIBED_INFLATED_OBSTACLE,
    NO_INFORMATION,
    LayeredCostmap,
)
from navstack.errors import ConfigError
from navstack.grid import GridInfo, OccupancyGrid
from navstack.layers.bumper import BumperLayer, BumperParams
from navstack.layers.inflation import InflationLayer, InflationParams, inflation_cost
from navstack.layers.static import StaticLayer

RES = 0.05
INFO = GridInfo(resolution=RES, width=41, height=41)
ROBOT_RADIUS = 0.2


def _expected(d: float, r_in: float = ROBOT_RADIUS, radius: float = 0.55, k: float = 10.0):
    if d == 0:
        return 254
    if d > radius:
        return 0
    if d <= r_in:
        return 253
    return int(252 * math.exp(-k * (d - r_in)))


def _costmap(data: np.ndarray, params: InflationParams | None = None) -> LayeredCostmap:
    grid = OccupancyGrid(INFO, data)
    lc = LayeredCostmap(
        INFO, [StaticLayer(), InflationLayer(params)], robot_radius=ROBOT_RADIUS, occupancy=grid
    )
    lc.update()
    return lc


def _one_obstacle() -> np.ndarray:
    data = np.zeros(INFO.shape, dtype=np.float32)
    data[20, 20] = 1.0
    return data


@pytest.mark.parametrize(
    ("dr", "dc"), [(0, 0), (0, 1), (0, 4), (3, 3), (0, 5), (2, 5), (0, 7), (6, 6), (0, 11), (0, 12)]
)
def test_inflated_costs_match_the_costmap_2d_formula(dr, dc):
    lc = _costmap(_one_obstacle())
    d = math.hypot(dr, dc) * RES
    assert lc.costs[20 + dr, 20 + dc] == _expected(d)


def test_inflation_cost_function_matches_the_formula_on_a_range_of_distances():
    d = np.linspace(0.0, 0.7, 141)
    got = inflation_cost(d, inscribed_radius=ROBOT_RADIUS)
    assert got.tolist() == [_expected(float(x)) for x in d]


def test_cells_beyond_the_inflation_radius_stay_free():
    lc = _costmap(_one_obstacle(), InflationParams(inflation_radius=0.3))
    rows, cols = np.nonzero(lc.costs)
    assert (np.hypot(rows - 20, cols - 20) * RES <= 0.3 + 1e-9).all()
    assert lc.costs[20, 27] == FREE_SPACE


def test_unknown_cells_only_take_inscribed_or_lethal_costs():
    data = _one_obstacle()
    data[20, 22] = np.nan  # 0.10 m: inscribed
    data[20, 26] = np.nan  # 0.30 m: decaying cost
    lc = _costmap(data)
    assert lc.costs[20, 22] == INSCRIBED_INFLATED_OBSTACLE
    assert lc.costs[20, 26] == NO_INFORMATION


def test_inflate_unknown_gives_unknown_cells_any_inflated_cost():
    data = _one_obstacle()
    data[20, 26] = np.nan
    lc = _costmap(data, InflationParams(inflate_unknown=True))
    assert lc.costs[20, 26] == _expected(6 * RES)


def test_unknown_cells_are_not_inflated_from_by_default():
    data = np.zeros(INFO.shape, dtype=np.float32)
    data[20, 20] = np.nan
    lc = _costmap(data)
    assert lc.costs[20, 20] == NO_INFORMATION
    assert lc.costs[20, 21] == FREE_SPACE


def test_inflate_around_unknown_inflates_from_unknown_cells():
    data = np.zeros(INFO.shape, dtype=np.float32)
    data[20, 20] = np.nan
    lc = _costmap(data, InflationParams(inflate_around_unknown=True))
    assert lc.costs[20, 21] == INSCRIBED_INFLATED_OBSTACLE


def test_an_incremental_update_gives_the_same_costs_as_a_full_one():
    data = _one_obstacle()
    grid = OccupancyGrid(INFO, data)
    bumper = BumperLayer(BumperParams(radius=0.0))
    lc = LayeredCostmap(
        INFO, [StaticLayer(), bumper, InflationLayer()], robot_radius=ROBOT_RADIUS, occupancy=grid
    )
    lc.update()
    bumper.add_point(1.33, 1.12)
    bumper.add_point(0.21, 1.9)
    lc.update()
    assert not lc.last_window.is_empty and lc.last_window.shape != INFO.shape
    lc_full = LayeredCostmap(
        INFO,
        [StaticLayer(), BumperLayer(BumperParams(radius=0.0)), InflationLayer()],
        robot_radius=ROBOT_RADIUS,
        occupancy=grid,
    )
    for x, y in bumper.points:
        lc_full.layer("bumper").add_point(x, y)
    lc_full.update()
    np.testing.assert_array_equal(lc.costs, lc_full.costs)


def test_a_non_positive_inflation_radius_is_refused():
    with pytest.raises(ConfigError, match="inflation_radius must be > 0"):
        InflationParams(inflation_radius=0.0)


def test_inflation_runs_last_even_when_listed_first():
    lc = LayeredCostmap(INFO, [InflationLayer(), StaticLayer()])
    assert [layer.type_name for layer in lc.layers] == ["static", "inflation"]

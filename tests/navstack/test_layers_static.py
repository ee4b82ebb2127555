"""Static layer: the occupancy map as costs, unknown handling and map replacement."""

from __future__ import annotations

import numpy as np

from navstack.costmap import FREE_SPACE, LETHAL_OBSTACLE, NO_INFORMATION, LayeredCostmap
from navstack.grid import GridInfo, OccupancyGrid
from navstack.layers.static import StaticLayer, StaticParams

INFO = GridInfo(resolution=0.1, width=6, height=4)


def _grid(info: GridInfo = INFO) -> OccupancyGrid:
    data = np.zeros(info.shape, dtype=np.float32)
    data[1, 2] = 1.0  # occupied
    data[2, 3] = np.nan  # unknown
    data[3, 4] = 0.4  # between the thresholds: unknown in trinary mode
    return OccupancyGrid(info, data)


def test_occupied_cells_are_lethal_and_free_cells_free():
    lc = LayeredCostmap(INFO, [StaticLayer()], occupancy=_grid())
    lc.update()
    assert lc.costs[1, 2] == LETHAL_OBSTACLE
    assert lc.costs[0, 0] == FREE_SPACE


def test_unknown_cells_have_no_information_when_tracking_unknown_space():
    lc = LayeredCostmap(INFO, [StaticLayer()], occupancy=_grid())
    lc.update()
    assert lc.costs[2, 3] == NO_INFORMATION
    assert lc.costs[3, 4] == NO_INFORMATION


def test_unknown_cells_are_free_when_not_tracking_unknown_space():
    layer = StaticLayer(StaticParams(track_unknown_space=False))
    lc = LayeredCostmap(INFO, [layer], occupancy=_grid())
    lc.update()
    assert lc.costs[2, 3] == FREE_SPACE
    assert lc.costs[3, 4] == FREE_SPACE


def test_the_master_takes_the_grid_of_the_map_it_is_given():
    big = GridInfo(resolution=0.05, width=10, height=8, origin_x=-1.0, origin_y=2.0)
    lc = LayeredCostmap(INFO, [StaticLayer()], occupancy=_grid(big))
    assert lc.info == big
    lc.update()
    assert lc.costs.shape == (8, 10)
    assert lc.costs[1, 2] == LETHAL_OBSTACLE


def test_unknown_map_cells_overwrite_what_a_layer_before_it_wrote():
    from navstack.layers.bumper import BumperLayer

    bumper = BumperLayer()
    lc = LayeredCostmap(INFO, [bumper, StaticLayer()], occupancy=_grid())
    bumper.add_point(0.35, 0.25)  # the unknown cell (2, 3)
    lc.update()
    assert lc.costs[2, 3] == NO_INFORMATION  # true_overwrite: the map's unknown wins


def test_with_plain_overwrite_unknown_map_cells_keep_what_was_there():
    from navstack.layers.bumper import BumperLayer

    bumper = BumperLayer()
    lc = LayeredCostmap(INFO, [bumper, StaticLayer(combination="overwrite")], occupancy=_grid())
    bumper.add_point(0.35, 0.25)
    lc.update()
    assert lc.costs[2, 3] == LETHAL_OBSTACLE
    assert lc.costs[1, 2] == LETHAL_OBSTACLE and lc.costs[0, 0] == FREE_SPACE


def test_replacing_the_map_recomputes_the_whole_costmap():
    layer = StaticLayer()
    lc = LayeredCostmap(INFO, [layer], occupancy=_grid())
    lc.update()
    lc.update()  # nothing pending
    emptier = _grid()
    emptier.data[1, 2] = 0.0
    lc.set_map(emptier)
    lc.update()
    assert lc.last_window.shape == INFO.shape
    assert lc.costs[1, 2] == FREE_SPACE
    assert layer.grid is emptier


def test_replacing_the_map_with_another_grid_resizes_the_master():
    layer = StaticLayer()
    lc = LayeredCostmap(INFO, [layer], occupancy=_grid())
    other = GridInfo(resolution=0.1, width=9, height=7)
    lc.set_map(_grid(other))
    lc.update()
    assert lc.info == other and lc.costs.shape == (7, 9)
    assert lc.occupancy is layer.grid

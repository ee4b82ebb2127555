"""Obstacle layer: laser marking, ray-trace clearing, ranges, recovery clearing and bounds."""

from __future__ import annotations

import numpy as np
import pytest

from navstack.costmap import (
    FREE_SPACE,
    LETHAL_OBSTACLE,
    NO_INFORMATION,
    LayeredCostmap,
    bounds_to_window,
)
from navstack.grid import GridInfo, OccupancyGrid
from navstack.layers.obstacle import ObstacleLayer, ObstacleParams
from navstack.layers.static import StaticLayer

INFO = GridInfo(resolution=0.1, width=60, height=20)
POSE = (0.55, 1.05, 0.0)  # centre of cell (10, 5), looking along +x


def _obstacle(params: ObstacleParams | None = None) -> tuple[LayeredCostmap, ObstacleLayer]:
    layer = ObstacleLayer(params)
    lc = LayeredCostmap(INFO, [layer])
    lc.update()
    return lc, layer


def test_a_return_within_range_is_marked_lethal():
    lc, layer = _obstacle()
    layer.mark(POSE, np.array([0.0]), np.array([1.0]))
    lc.update()
    assert lc.costs[10, 15] == LETHAL_OBSTACLE
    assert layer.costs[10, 15] == LETHAL_OBSTACLE


def test_cells_between_the_sensor_and_the_return_are_cleared():
    _lc, layer = _obstacle()
    layer.mark(POSE, np.array([0.0]), np.array([1.0]))
    assert (layer.costs[10, 5:15] == FREE_SPACE).all()
    assert layer.costs[10, 16] == NO_INFORMATION
    assert layer.costs[11, 10] == NO_INFORMATION


def test_a_return_beyond_obstacle_max_range_is_not_marked_but_clears():
    _lc, layer = _obstacle()
    layer.mark(POSE, np.array([0.0]), np.array([2.7]))
    assert not (layer.costs == LETHAL_OBSTACLE).any()
    assert (layer.costs[10, 5:32] == FREE_SPACE).all()


def test_a_beam_without_return_clears_up_to_the_raytrace_range():
    _lc, layer = _obstacle()
    layer.mark(POSE, np.array([0.0]), np.array([np.inf]))
    assert (layer.costs[10, 5:35] == FREE_SPACE).all()
    assert layer.costs[10, 35] == NO_INFORMATION


def test_a_later_scan_clears_an_earlier_mark_it_sees_through():
    lc, layer = _obstacle()
    layer.mark(POSE, np.array([0.0]), np.array([1.0]))
    lc.update()
    layer.mark(POSE, np.array([0.0]), np.array([2.0]))
    lc.update()
    assert lc.costs[10, 15] == FREE_SPACE
    assert lc.costs[10, 25] == LETHAL_OBSTACLE


def test_marks_of_a_scan_survive_the_clearing_of_its_other_beams():
    _lc, layer = _obstacle()
    # beam 0 ends at (1.55, 1.05); beam 1 passes through the same cell on its way further
    layer.mark(POSE, np.array([0.0, 0.0]), np.array([1.0, 2.0]))
    assert layer.costs[10, 15] == LETHAL_OBSTACLE


def test_raytrace_min_range_keeps_cells_near_the_sensor():
    _lc, layer = _obstacle(ObstacleParams(raytrace_min_range=0.5))
    layer.mark(POSE, np.array([0.0]), np.array([1.0]))
    assert (layer.costs[10, 5:10] == NO_INFORMATION).all()
    assert (layer.costs[10, 10:15] == FREE_SPACE).all()


def test_the_obstacle_layer_can_clear_unknown_static_cells_with_max():
    data = np.full(INFO.shape, np.nan, dtype=np.float32)
    lc = LayeredCostmap(INFO, [StaticLayer(), ObstacleLayer()], occupancy=OccupancyGrid(INFO, data))
    lc.update()
    lc.layer("obstacle").mark(POSE, np.array([0.0]), np.array([1.0]))
    lc.update()
    assert lc.costs[10, 10] == FREE_SPACE
    assert lc.costs[10, 15] == LETHAL_OBSTACLE


def test_max_skip_unknown_leaves_unknown_static_cells_unknown():
    data = np.full(INFO.shape, np.nan, dtype=np.float32)
    layers = [StaticLayer(), ObstacleLayer(combination="max_skip_unknown")]
    lc = LayeredCostmap(INFO, layers, occupancy=OccupancyGrid(INFO, data))
    lc.layer("obstacle").mark(POSE, np.array([0.0]), np.array([1.0]))
    lc.update()
    assert lc.costs[10, 10] == NO_INFORMATION
    assert lc.costs[10, 15] == NO_INFORMATION


def test_clearing_the_layer_forgets_every_mark():
    lc, layer = _obstacle()
    layer.mark(POSE, np.linspace(-1, 1, 9), np.full(9, 1.0))
    lc.update()
    lc.clear()
    lc.update()
    assert (lc.costs == FREE_SPACE).all()
    assert (layer.costs == NO_INFORMATION).all()


def test_a_scan_reports_and_updates_only_the_area_it_touched():
    lc, layer = _obstacle()
    bounds = layer.mark(POSE, np.array([0.0, np.pi / 2]), np.array([1.0, 0.5]))
    win = bounds_to_window(INFO, bounds)
    assert (win.row0, win.row1, win.col0, win.col1) == (10, 16, 5, 16)
    lc.update()
    assert lc.last_window == win


def test_beams_leaving_the_map_are_clipped_to_it():
    _lc, layer = _obstacle()
    layer.mark((0.05, 0.05, np.pi), np.array([0.0, 0.3]), np.array([1.0, np.inf]))
    assert layer.costs[0, 0] == FREE_SPACE


def test_nan_ranges_are_ignored():
    _lc, layer = _obstacle()
    assert layer.mark(POSE, np.array([0.0]), np.array([np.nan])).is_empty


def test_mismatched_angles_and_ranges_are_refused():
    _lc, layer = _obstacle()
    with pytest.raises(ValueError, match="differ"):
        layer.mark(POSE, np.zeros(3), np.zeros(2))

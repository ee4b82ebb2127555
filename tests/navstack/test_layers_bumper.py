"""Bumper layer: persistent impact marks, recovery clearing, forgetting and memory."""

from __future__ import annotations

import numpy as np
import pytest

from navstack.costmap import FREE_SPACE, LETHAL_OBSTACLE, LayeredCostmap, bounds_to_window
from navstack.errors import ConfigError, FieldError
from navstack.grid import GridInfo
from navstack.layers.bumper import BumperLayer, BumperParams
from navstack.layers.obstacle import ObstacleLayer
from navstack.memory import LayerMemory, Memory, load_memory, save_memory
from navstack.observations import Bump

INFO = GridInfo(resolution=0.05, width=40, height=40)


def _bumper(radius: float = 0.05) -> tuple[LayeredCostmap, BumperLayer]:
    layer = BumperLayer(BumperParams(radius=radius))
    lc = LayeredCostmap(INFO, [ObstacleLayer(), layer])
    lc.update()
    return lc, layer


def test_an_impact_marks_a_lethal_disc_of_the_configured_radius():
    lc, layer = _bumper(radius=0.1)
    layer.add_point(1.025, 1.025)  # centre of cell (20, 20)
    lc.update()
    lethal = np.argwhere(lc.costs == LETHAL_OBSTACLE)
    dist = np.hypot(*(lethal - 20).T) * INFO.resolution
    assert (dist <= 0.1 + 1e-9).all()
    assert len(lethal) == 13  # the cells within two cells' distance


def test_the_cell_of_an_impact_is_marked_even_with_zero_radius():
    lc, layer = _bumper(radius=0.0)
    layer.add_point(0.51, 0.73)
    lc.update()
    assert np.argwhere(lc.costs == LETHAL_OBSTACLE).tolist() == [[14, 10]]


def test_add_point_returns_the_bounds_that_changed():
    lc, layer = _bumper()
    bounds = layer.add_point(1.025, 1.025)
    win = bounds_to_window(INFO, bounds)
    assert win.row0 <= 19 and win.row1 >= 22 and win.col0 <= 19 and win.col1 >= 22
    lc.update()
    assert lc.last_window == win


def test_bumper_marks_survive_a_recovery_clearing():
    lc, layer = _bumper()
    layer.add_point(1.0, 1.0)
    lc.update()
    assert not layer.clearable
    lc.clear()
    lc.update()
    assert (lc.costs == LETHAL_OBSTACLE).any()
    assert len(layer.points) == 1


def test_a_bump_seen_through_the_contract_marks_its_impact_point():
    lc, layer = _bumper()
    layer.on_bump(Bump(time=1.0, point=(1.025, 1.025), direction=(1.0, 0.0)), (0.8, 1.0, 0.0))
    lc.update()
    assert lc.costs[20, 20] == LETHAL_OBSTACLE
    np.testing.assert_array_equal(layer.points, [[1.025, 1.025]])


def test_forget_removes_every_mark():
    lc, layer = _bumper()
    layer.add_point(1.0, 1.0)
    layer.add_point(0.3, 1.5)
    lc.update()
    layer.forget()
    lc.update()
    assert (lc.costs == FREE_SPACE).all()
    assert layer.points.shape == (0, 2)


def test_remembered_marks_restore_into_a_new_layer_with_the_same_costs(tmp_path):
    lc, layer = _bumper(radius=0.08)
    layer.add_point(1.0, 1.0)
    layer.add_point(0.3, 1.5)
    lc.update()
    path = save_memory(tmp_path / "memory.npz", Memory({"b": LayerMemory("bumper", layer.state())}))
    lc2, fresh = _bumper(radius=0.08)
    fresh.restore(load_memory(path).layers["b"].state)
    lc2.update()
    np.testing.assert_array_equal(fresh.points, layer.points)
    np.testing.assert_array_equal(lc2.costs, lc.costs)


def test_a_layer_without_marks_has_nothing_to_remember():
    _, layer = _bumper()
    assert layer.state() is None


def test_restoring_replaces_the_marks_a_layer_had():
    lc, layer = _bumper()
    layer.add_point(0.325, 1.525)  # cell (30, 6)
    layer.restore({"points": [[1.025, 1.025]]})
    np.testing.assert_array_equal(layer.points, [[1.025, 1.025]])
    lc.update()
    assert lc.costs[30, 6] != LETHAL_OBSTACLE and lc.costs[20, 20] == LETHAL_OBSTACLE


@pytest.mark.parametrize(
    "state", [{}, {"points": [[1.0]]}, {"points": "x"}, {"points": [[1.0, float("nan")]]}]
)
def test_a_malformed_memory_is_refused_and_keeps_the_marks(state):
    _, layer = _bumper()
    layer.add_point(1.0, 2.0)
    with pytest.raises(ValueError, match="bumper memory"):
        layer.restore(state)
    np.testing.assert_array_equal(layer.points, [[1.0, 2.0]])


def test_marks_are_redrawn_when_the_map_changes_grid():
    _, layer = _bumper()
    lc = layer.layered
    layer.add_point(1.025, 1.025)
    finer = GridInfo(resolution=0.025, width=80, height=80)
    lc.resize(finer)
    lc.update()
    assert lc.costs[41, 41] == LETHAL_OBSTACLE


def _faced(face: float = 0.2) -> tuple[LayeredCostmap, BumperLayer]:
    layer = BumperLayer(BumperParams(radius=0.0, face=face))
    lc = LayeredCostmap(INFO, [ObstacleLayer(), layer])
    lc.update()
    return lc, layer


def test_a_bump_with_a_face_marks_the_line_square_to_its_direction():
    lc, layer = _faced()
    layer.on_bump(Bump(time=0.0, point=(1.025, 1.025), direction=(2.0, 0.0)), (0.7, 1.0, 0.0))
    lc.update()
    lethal = np.argwhere(lc.costs == LETHAL_OBSTACLE)
    # the face runs along y through the impact cell (20, 20): 0.2 m either side
    assert lethal[:, 1].tolist() == [20] * 9 and lethal[:, 0].tolist() == list(range(16, 25))


def test_a_point_without_a_direction_marks_no_face():
    lc, layer = _faced()
    layer.add_point(1.025, 1.025)
    lc.update()
    assert np.argwhere(lc.costs == LETHAL_OBSTACLE).tolist() == [[20, 20]]


def test_relaxing_softens_the_faces_but_not_the_points_also_for_later_bumps():
    lc, layer = _faced()
    layer.add_point(1.025, 1.025, direction=(1.0, 0.0))
    assert layer.relax() and not layer.relax()  # once
    layer.add_point(0.525, 1.025, direction=(0.0, 1.0))  # face along x through (20, 10)
    lc.update()
    assert np.argwhere(lc.costs == LETHAL_OBSTACLE).tolist() == [[20, 10], [20, 20]]
    assert (lc.costs[16:25, 20] >= 252).all() and (lc.costs[20, 6:15] >= 252).all()
    assert lc.costs[18, 20] == lc.costs[20, 8] == 252


def test_relaxing_changes_nothing_without_faces():
    _, layer = _bumper()
    layer.add_point(1.0, 1.0, direction=(1.0, 0.0))
    assert not layer.relax()


def test_faces_are_remembered_and_an_older_memory_without_directions_still_loads(tmp_path):
    lc, layer = _faced()
    layer.add_point(1.025, 1.025, direction=(0.0, -1.0))
    layer.add_point(0.3, 1.5)
    lc.update()
    path = save_memory(tmp_path / "memory.npz", Memory({"b": LayerMemory("bumper", layer.state())}))
    lc2, fresh = _faced()
    fresh.restore(load_memory(path).layers["b"].state)
    lc2.update()
    np.testing.assert_array_equal(lc2.costs, lc.costs)
    lc3, old = _faced()
    old.restore({"points": [[1.025, 1.025]]})  # a memory from before directions were kept
    lc3.update()
    assert np.argwhere(lc3.costs == LETHAL_OBSTACLE).tolist() == [[20, 20]]


@pytest.mark.parametrize(
    "state",
    [
        {"points": [[1.0, 2.0]], "directions": [[1.0, 0.0], [0.0, 1.0]]},
        {"points": [[1.0, 2.0]], "directions": [[float("inf"), 0.0]]},
        {"points": [[1.0, 2.0]], "directions": [[1.0]]},
        {"points": [[1.0, 2.0]], "directions": [[1.0, 0.0, 7.0]]},
        {"points": [[1.0, 2.0]], "directions": ["10"]},
        {"points": [[1.0, 2.0]], "directions": [[True, False]]},
        {"points": [[1.0, 2.0]], "directions": []},
    ],
)
def test_a_memory_with_bad_directions_is_refused_and_keeps_the_marks(state):
    _, layer = _faced()
    layer.add_point(0.5, 0.5)
    with pytest.raises(ValueError, match="bumper memory"):
        layer.restore(state)
    np.testing.assert_array_equal(layer.points, [[0.5, 0.5]])


def test_a_negative_face_is_refused_naming_the_key():
    with pytest.raises(FieldError, match="face"):
        BumperParams(face=-0.1)


def test_faces_are_refused_with_an_overwriting_combination():
    with pytest.raises(ConfigError, match="face"):
        BumperLayer(BumperParams(face=0.2), combination="overwrite")
    BumperLayer(BumperParams(face=0.0), combination="overwrite")  # points alone: as before


def test_relaxing_reports_no_change_when_the_faces_add_no_cell():
    _, layer = _faced(face=0.01)  # within the impact cell
    layer.add_point(1.025, 1.025, direction=(1.0, 0.0))
    assert not layer.relax()

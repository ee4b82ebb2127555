"""Bumper layer: persistent impact marks, recovery clearing, forgetting and save/load."""

from __future__ import annotations

import json

import numpy as np
import pytest

from navstack.costmap import FREE_SPACE, LETHAL_OBSTACLE, LayeredCostmap, bounds_to_window
from navstack.errors import MapFormatError
from navstack.grid import GridInfo
from navstack.layers.bumper import BumperLayer, BumperParams
from navstack.layers.obstacle import ObstacleLayer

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
    lc.clear()
    layer.clear()
    lc.update()
    assert (lc.costs == LETHAL_OBSTACLE).any()
    assert len(layer.points) == 1


def test_forget_removes_every_mark():
    lc, layer = _bumper()
    layer.add_point(1.0, 1.0)
    layer.add_point(0.3, 1.5)
    lc.update()
    layer.forget()
    lc.update()
    assert (lc.costs == FREE_SPACE).all()
    assert layer.points.shape == (0, 2)


def test_saved_marks_load_into_a_new_layer_with_the_same_costs(tmp_path):
    lc, layer = _bumper(radius=0.08)
    layer.add_point(1.0, 1.0)
    layer.add_point(0.3, 1.5)
    lc.update()
    path = tmp_path / "map.bumper.json"
    layer.save(path)
    lc2, fresh = _bumper(radius=0.05)
    fresh.load(path)
    lc2.update()
    assert fresh.radius == 0.08
    np.testing.assert_array_equal(fresh.points, layer.points)
    np.testing.assert_array_equal(lc2.costs, lc.costs)


def test_save_writes_plain_json_and_leaves_no_temporary_file(tmp_path):
    _, layer = _bumper()
    layer.add_point(1.0, 2.0)
    path = tmp_path / "bumps.json"
    layer.save(path)
    layer.save(path)  # replacing an existing file
    assert json.loads(path.read_text()) == {"version": 1, "radius": 0.05, "points": [[1.0, 2.0]]}
    assert [p.name for p in tmp_path.iterdir()] == ["bumps.json"]


def test_loading_a_missing_file_fails_unless_allowed(tmp_path):
    _, layer = _bumper()
    with pytest.raises(MapFormatError, match="no such bumper file"):
        layer.load(tmp_path / "none.json")
    assert layer.load(tmp_path / "none.json", missing_ok=True).is_empty


def test_loading_a_malformed_file_names_it(tmp_path):
    _, layer = _bumper()
    path = tmp_path / "bad.json"
    path.write_text('{"radius": 0.05, "points": [[1.0]]}')
    with pytest.raises(MapFormatError, match=r"bad\.json: not a bumper file"):
        layer.load(path)


def test_marks_are_redrawn_when_the_map_changes_grid():
    _, layer = _bumper()
    lc = layer.layered
    layer.add_point(1.025, 1.025)
    finer = GridInfo(resolution=0.025, width=80, height=80)
    lc.resize(finer)
    lc.update()
    assert lc.costs[41, 41] == LETHAL_OBSTACLE

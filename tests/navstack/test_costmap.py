"""Layered costmap core: bounds, windows, combination, update windows and the layer registry."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from navstack.costmap import (
    FREE_SPACE,
    INSCRIBED_INFLATED_OBSTACLE,
    LETHAL_OBSTACLE,
    NO_INFORMATION,
    Bounds,
    CellWindow,
    Costmap,
    Layer,
    LayeredCostmap,
    bounds_to_window,
    combine,
    create_layer,
    layer_class,
    layer_registry,
    window_to_bounds,
)
from navstack.errors import ConfigError
from navstack.grid import GridInfo

INFO = GridInfo(resolution=0.1, width=20, height=10)


@dataclass(frozen=True)
class _FillParams:
    value: int = LETHAL_OBSTACLE


class FillLayer(Layer):
    """Writes one value over a fixed world rectangle and records the bounds it was asked for."""

    type_name = "fill"
    Params = _FillParams

    def __init__(self, area: Bounds, value: int = LETHAL_OBSTACLE, **kwargs) -> None:
        super().__init__(_FillParams(value), **kwargs)
        self.area = area
        self.asked: list[Bounds] = []

    def initialize(self, layered: LayeredCostmap) -> None:
        super().initialize(layered)
        self.own = np.full(layered.info.shape, NO_INFORMATION, dtype=np.uint8)
        self.own[bounds_to_window(layered.info, self.area).slices] = self.params.value

    def update_costs(self, master: Costmap, bounds: Bounds) -> None:
        self.asked.append(bounds)
        self.combine_into(master, bounds, self.own)


class RunsLastLayer(Layer):
    type_name = "last"
    runs_last = True


def test_empty_bounds_are_ignored_by_union():
    b = Bounds(0.0, 1.0, 2.0, 3.0)
    assert Bounds.empty().is_empty
    assert b.union(Bounds.empty()) == b
    assert Bounds.empty().union(b) == b
    assert b.union(Bounds(-1.0, 2.0, 1.0, 5.0)) == Bounds(-1.0, 1.0, 2.0, 5.0)


def test_a_point_bounds_covers_the_cell_it_lies_in():
    win = bounds_to_window(INFO, Bounds(0.35, 0.25, 0.35, 0.25))
    assert win == CellWindow(2, 3, 3, 4)


def test_window_to_bounds_and_back_gives_the_same_cells():
    win = CellWindow(2, 7, 3, 11)
    assert bounds_to_window(INFO, window_to_bounds(INFO, win)) == win


def test_windows_are_clipped_to_the_grid():
    assert bounds_to_window(INFO, Bounds(-5.0, -5.0, 50.0, 50.0)) == CellWindow(0, 10, 0, 20)
    assert bounds_to_window(INFO, Bounds(5.0, 5.0, 6.0, 6.0)).is_empty


def test_cost_off_the_grid_reads_no_information():
    cm = Costmap.filled(INFO, FREE_SPACE)
    cm.costs[0, 0] = LETHAL_OBSTACLE
    got = cm.cost_at(np.array([[0.05, 0.05], [-1.0, 0.5], [0.55, 0.55]]))
    assert got.tolist() == [LETHAL_OBSTACLE, NO_INFORMATION, FREE_SPACE]


def test_max_takes_the_larger_cost_and_fills_unknown_but_skips_the_layers_unknown():
    master = np.array([10, 200, NO_INFORMATION, 50], dtype=np.uint8)
    layer = np.array([100, 100, FREE_SPACE, NO_INFORMATION], dtype=np.uint8)
    combine("max", master, layer)
    assert master.tolist() == [100, 200, FREE_SPACE, 50]


def test_max_skip_unknown_keeps_master_unknown():
    master = np.array([10, NO_INFORMATION], dtype=np.uint8)
    layer = np.array([100, LETHAL_OBSTACLE], dtype=np.uint8)
    combine("max_skip_unknown", master, layer)
    assert master.tolist() == [100, NO_INFORMATION]


def test_overwrite_replaces_even_higher_costs_where_the_layer_knows():
    master = np.array([LETHAL_OBSTACLE, 200, 7], dtype=np.uint8)
    layer = np.array([FREE_SPACE, 30, NO_INFORMATION], dtype=np.uint8)
    combine("overwrite", master, layer)
    assert master.tolist() == [FREE_SPACE, 30, 7]


def test_overwrite_layer_lowers_what_an_earlier_layer_wrote_and_max_does_not():
    area = Bounds(0.0, 0.0, 0.45, 0.45)
    for method, expected in (("overwrite", 40), ("max", LETHAL_OBSTACLE)):
        first = FillLayer(area, LETHAL_OBSTACLE, name="first")
        second = FillLayer(area, 40, name="second", combination=method)
        lc = LayeredCostmap(INFO, [first, second])
        lc.update()
        assert lc.costs[2, 2] == expected


def test_update_recomputes_only_the_union_of_the_layers_bounds():
    a = FillLayer(Bounds(0.0, 0.0, 0.25, 0.25), name="a")
    b = FillLayer(Bounds(1.0, 0.5, 1.25, 0.75), name="b")
    lc = LayeredCostmap(INFO, [a, b])
    lc.update()  # first update is the whole grid
    assert lc.last_window == CellWindow(0, 10, 0, 20)
    lc.master.costs[:] = 77  # anything outside the next window must stay
    a.touch(Bounds(0.1, 0.1, 0.1, 0.1))
    b.touch(Bounds(0.95, 0.35, 0.95, 0.35))
    lc.update()
    assert lc.last_window == CellWindow(1, 4, 1, 10)
    assert a.asked[-1] == b.asked[-1]
    assert bounds_to_window(INFO, a.asked[-1]) == lc.last_window
    inside = np.zeros(INFO.shape, dtype=bool)
    inside[lc.last_window.slices] = True
    assert (lc.costs[~inside] == 77).all()
    assert lc.costs[1, 1] == LETHAL_OBSTACLE  # layer a's cell, recomputed
    assert lc.costs[3, 9] == FREE_SPACE  # cleared to FREE, no layer writes there


def test_nothing_changed_means_no_update():
    lc = LayeredCostmap(INFO, [FillLayer(Bounds(0.0, 0.0, 0.2, 0.2))])
    lc.update()
    revision = lc.revision
    assert lc.update().is_empty
    assert lc.last_window.is_empty
    assert lc.revision == revision


def test_runs_last_layers_combine_after_the_others_whatever_the_order_given():
    lc = LayeredCostmap(INFO, [RunsLastLayer(), FillLayer(Bounds(0, 0, 1, 1), name="fill")])
    assert [layer.name for layer in lc.layers] == ["fill", "last"]


def test_switching_a_layer_off_removes_its_costs_on_the_next_update():
    fill = FillLayer(Bounds(0.0, 0.0, 0.2, 0.2))
    lc = LayeredCostmap(INFO, [fill])
    lc.update()
    fill.enabled = False
    lc.update()
    assert (lc.costs == FREE_SPACE).all()


def test_layers_are_found_by_name_and_two_with_one_name_are_refused():
    fill = FillLayer(Bounds(0, 0, 1, 1), name="bumps")
    assert LayeredCostmap(INFO, [fill]).layer("bumps") is fill
    with pytest.raises(KeyError, match="bumps"):
        LayeredCostmap(INFO, [fill]).layer("nope")
    with pytest.raises(ConfigError, match="two layers"):
        LayeredCostmap(INFO, [FillLayer(Bounds(0, 0, 1, 1)), FillLayer(Bounds(0, 0, 1, 1))])


def test_the_builtin_layers_are_registered_by_entry_point():
    assert {"static", "inflation", "obstacle", "bumper"} <= set(layer_registry())
    assert layer_class("inflation").type_name == "inflation"


def test_unknown_layer_type_lists_the_known_names():
    with pytest.raises(ConfigError) as err:
        create_layer("inflatoin", "x", None, "configs/x.yaml")
    msg = str(err.value)
    assert msg.startswith("configs/x.yaml: unknown layer type 'inflatoin'")
    for name in ("bumper", "inflation", "obstacle", "static"):
        assert name in msg


def test_create_layer_validates_mapping_params_against_the_layer_params():
    layer = create_layer("inflation", "infl", {"inflation_radius": 1}, "c.yaml")
    assert layer.params.inflation_radius == 1.0 and layer.name == "infl"
    with pytest.raises(ConfigError, match=r"c.yaml: infl.inflation_radiuss: unknown key"):
        create_layer("inflation", "infl", {"inflation_radiuss": 1.0}, "c.yaml")


def test_combination_must_be_a_known_method():
    with pytest.raises(ConfigError, match="combination"):
        FillLayer(Bounds(0, 0, 1, 1), combination="min")


def test_a_layer_from_a_separately_installed_package_is_found_by_entry_point(installed_plugin):
    assert "hello" in layer_registry()
    layer = create_layer("hello", "greeter", {"x": 0.55, "y": 0.25}, "plugin.yaml")
    assert type(layer).__module__ == "navstack_hello_layer"
    lc = LayeredCostmap(INFO, [layer])
    lc.update()
    assert np.argwhere(lc.costs == LETHAL_OBSTACLE).tolist() == [[2, 5]]


def test_cost_values_are_those_of_costmap_2d():
    assert (FREE_SPACE, INSCRIBED_INFLATED_OBSTACLE, LETHAL_OBSTACLE, NO_INFORMATION) == (
        0,
        253,
        254,
        255,
    )


def test_a_window_around_cells_is_their_bounding_box():
    from navstack.costmap import CellWindow

    cells = np.array([[4, 7], [2, 9], [5, 3]])
    win = CellWindow.around(cells)
    assert win == CellWindow(2, 6, 3, 10)
    assert win.shape == (4, 7)
    assert CellWindow.around(np.array([[1, 1]])) == CellWindow(1, 2, 1, 2)

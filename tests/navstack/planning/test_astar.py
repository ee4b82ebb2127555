"""A* planner: Dijkstra's optimal answers (cost, goal choice, reasons) from fewer cells."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage

from navstack.config import config_from_dict
from navstack.errors import ConfigError
from navstack.grid import GridInfo
from navstack.planning.astar import AStarPlanner, kernels, make_planner, warm_up
from navstack.planning.dijkstra import DijkstraPlanner, PlannerParams

RES = 0.05


def random_costs(rng: np.random.Generator, rows: int, cols: int) -> np.ndarray:
    """Blobby obstacles, inflated, with patches of unknown and of random cost."""
    occ = ndimage.binary_dilation(rng.random((rows, cols)) < 0.02, iterations=2)
    d = ndimage.distance_transform_edt(~occ) * RES
    costs = np.where(d <= 0.3, 252.0 * np.exp(-8.0 * (d - 0.1)), 0.0)
    costs = np.where(d <= 0.1, 253, np.minimum(costs, 252)).astype(np.uint8)
    costs[occ] = 254
    unknown = ndimage.binary_dilation(rng.random((rows, cols)) < 0.005, iterations=3)
    costs[unknown & (costs < 253)] = 255
    noisy = rng.random((rows, cols)) < 0.1
    costs[noisy & (costs == 0)] = rng.integers(1, 200, size=int((noisy & (costs == 0)).sum()))
    return costs


def priced(planner: DijkstraPlanner, costs: np.ndarray, info: GridInfo, path: np.ndarray) -> float:
    """Cost (m) of a raw world path under navstack's model, checking it is 8-connected."""
    cells = info.world_to_cell(path)
    steps = np.diff(cells, axis=0)
    assert len(steps) == 0 or np.abs(steps).max() <= 1
    w = planner.cell_weights(costs)
    w[~np.isfinite(w)] = planner.escape_weight  # escape cells; blocked ones never on a path
    return float((np.hypot(*steps.T) * w[cells[1:, 0], cells[1:, 1]]).sum()) * info.resolution


@pytest.mark.parametrize("seed", range(12))
def test_astar_finds_dijkstras_cost_goal_and_reason_on_random_maps(seed: int) -> None:
    rng = np.random.default_rng(seed)
    rows, cols = int(rng.integers(20, 70)), int(rng.integers(20, 70))
    info = GridInfo(resolution=RES, width=cols, height=rows)
    costs = random_costs(rng, rows, cols)
    params = PlannerParams(
        tolerance=float(rng.choice([0.0, 0.1, 0.3])),
        cost_travel_multiplier=float(rng.choice([0.0, 1.0, 3.0])),
        allow_unknown=bool(seed % 3),
        unknown_cost=float(rng.choice([0.0, 255.0])),
        smooth_path=False,
    )
    dij, ast = DijkstraPlanner(params=params), AStarPlanner(params=params)
    for _ in range(6):
        s, g = rng.random(2) * info.size_m, rng.random(2) * info.size_m
        a, d = ast.plan((costs, info), s, g), dij.plan((costs, info), s, g)
        assert a.reason == d.reason
        if not d.ok:
            continue
        assert a.cost == pytest.approx(d.cost, rel=1e-12)
        np.testing.assert_allclose(a.goal_xy, d.goal_xy)
        assert priced(dij, costs, info, a.raw_path) == pytest.approx(a.cost, rel=1e-12)


def test_astar_settles_far_fewer_cells_than_dijkstra_on_an_open_floor() -> None:
    info = GridInfo(resolution=RES, width=200, height=200)
    costs = np.zeros(info.shape, np.uint8)
    costs[40:160, 100] = 254
    s, g = info.cell_to_world(np.array([[100, 20], [100, 180]]))
    a = AStarPlanner().plan((costs, info), s, g)
    d = DijkstraPlanner().plan((costs, info), s, g)
    assert a.ok and a.cost == pytest.approx(d.cost, rel=1e-12)
    assert a.expanded < d.expanded / 3


def test_goal_ring_ties_go_to_the_cheaper_candidate() -> None:
    # The goal cell is lethal; its four neighbours are equally near, and only the west one
    # is cheap to reach from a start in the west.
    info = GridInfo(resolution=RES, width=40, height=21)
    costs = np.zeros(info.shape, np.uint8)
    costs[10, 30] = 254
    s, g = info.cell_to_world(np.array([[10, 2], [10, 30]]))
    res = AStarPlanner(params=PlannerParams(tolerance=0.06)).plan((costs, info), s, g)
    assert res.ok
    np.testing.assert_array_equal(info.world_to_cell(res.goal_xy), [10, 29])


def test_unreachable_nearest_candidates_fall_back_to_the_nearest_reachable_one() -> None:
    # A wall splits the goal's tolerance disc: the goal side is sealed off from the start.
    info = GridInfo(resolution=RES, width=40, height=40)
    costs = np.zeros(info.shape, np.uint8)
    costs[:, 25] = 254
    costs[20, 26:] = 254
    s, g = info.cell_to_world(np.array([[30, 5], [18, 27]]))
    params = PlannerParams(tolerance=0.2, smooth_path=False)
    a = AStarPlanner(params=params).plan((costs, info), s, g)
    d = DijkstraPlanner(params=params).plan((costs, info), s, g)
    assert a.ok and d.ok
    np.testing.assert_allclose(a.goal_xy, d.goal_xy)
    assert info.world_to_cell(a.goal_xy)[1] < 25
    assert a.cost == pytest.approx(d.cost, rel=1e-12)


def test_the_stack_plans_with_astar_unless_the_config_names_dijkstra() -> None:
    assert isinstance(make_planner(), AStarPlanner)
    config = config_from_dict({"planner": {"algorithm": "dijkstra"}})
    planner = make_planner(config.planner)
    assert type(planner) is DijkstraPlanner


def test_an_unknown_algorithm_is_a_config_error_naming_the_key() -> None:
    with pytest.raises(ConfigError, match="algorithm"):
        config_from_dict({"planner": {"algorithm": "a_star"}}, source="stack.yaml")


def test_kernels_are_built_once_and_warm_up_runs_them() -> None:
    first = kernels()
    assert first is not None and kernels() is first
    assert warm_up() >= 0.0
    assert first[0].signatures  # compiled for the planner's argument types


def test_equal_cost_goal_candidates_resolve_as_dijkstras_do() -> None:
    # The goal cell is lethal; two of its neighbours are equally near and equally cheap from
    # a start on its diagonal: both planners take the first in row-major order.
    info = GridInfo(resolution=RES, width=4, height=4)
    costs = np.zeros((4, 4), np.uint8)
    costs[3, 3] = 254
    s, g = info.cell_to_world(np.array([[1, 1], [3, 3]]))
    params = PlannerParams(tolerance=0.08, smooth_path=False)
    a = AStarPlanner(params=params).plan((costs, info), s, g)
    d = DijkstraPlanner(params=params).plan((costs, info), s, g)
    assert a.cost == d.cost
    np.testing.assert_array_equal(info.world_to_cell(a.goal_xy), [2, 3])
    np.testing.assert_allclose(a.goal_xy, d.goal_xy)


@pytest.mark.parametrize("tolerance", [0.0, 2.0])
def test_a_cost_that_overflows_to_infinity_is_unreachable_as_for_dijkstra(
    tolerance: float,
) -> None:
    info = GridInfo(resolution=RES, width=300, height=1)
    costs = np.full((1, 300), 17, np.uint8)
    params = PlannerParams(cost_travel_multiplier=1e307, tolerance=tolerance, smooth_path=False)
    s, g = info.cell_to_world(np.array([[0, 0], [0, 299]]))
    a = AStarPlanner(params=params).plan((costs, info), s, g)
    d = DijkstraPlanner(params=params).plan((costs, info), s, g)
    assert a.reason == d.reason
    if tolerance == 0.0:
        assert a.reason == "no_path"
    else:
        assert a.ok and math.isfinite(a.cost) and a.cost == pytest.approx(d.cost, rel=1e-12)
        np.testing.assert_allclose(a.goal_xy, d.goal_xy)


def test_without_numba_the_planner_warns_and_gives_dijkstras_answer(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    import navstack.planning.astar as astar

    info = GridInfo(resolution=RES, width=40, height=30)
    costs = random_costs(np.random.default_rng(5), 30, 40)
    costs[2, 2] = costs[27, 37] = 0
    s, g = info.cell_to_world(np.array([[2, 2], [27, 37]]))
    want = DijkstraPlanner().plan((costs, info), s, g)
    monkeypatch.setattr(astar, "kernels", lambda: None)
    with pytest.warns(UserWarning, match="numba"):
        got = AStarPlanner().plan((costs, info), s, g)
    assert got.reason == want.reason and got.cost == want.cost

"""Global planners (Dijkstra and A*, each test run on both): optimal cost-aware paths,
obstacles, tolerance, smoothing."""

from __future__ import annotations

import heapq
import math

import numpy as np
import pytest
from scipy import ndimage

from navstack.costmap import Costmap
from navstack.errors import ConfigError
from navstack.grid import GridInfo
from navstack.planning.astar import AStarPlanner
from navstack.planning.dijkstra import DijkstraPlanner, GridPlanner, PlannerParams
from navstack.planning.paths import path_blocked

RES = 0.05


@pytest.fixture(params=[DijkstraPlanner, AStarPlanner], ids=["dijkstra", "astar"])
def planner_cls(request: pytest.FixtureRequest) -> type[GridPlanner]:
    return request.param


def inflate(occupied: np.ndarray, *, inscribed: float = 0.275, radius: float = 0.55) -> np.ndarray:
    """costmap_2d inflation of a bool obstacle grid (uint8 costs)."""
    d = ndimage.distance_transform_edt(~occupied) * RES
    cost = np.where(d <= radius, 252.0 * np.exp(-10.0 * (d - inscribed)), 0.0)
    cost = np.where(d <= inscribed, 253, np.minimum(cost, 252)).astype(np.uint8)
    cost[occupied] = 254
    return cost


def grid(rows: int, cols: int) -> GridInfo:
    return GridInfo(resolution=RES, width=cols, height=rows)


def xy(info: GridInfo, row: int, col: int) -> np.ndarray:
    return info.cell_to_world(np.array([row, col]))


def wall_with_gap(info: GridInfo, gap: float = 0.9) -> np.ndarray:
    """Costs of a vertical wall across the middle with a centred gap, inflated."""
    xs, ys = info.cell_centres()
    mid_x, mid_y = info.size_m[0] / 2, info.size_m[1] / 2
    occ = (np.abs(xs - mid_x) <= 0.1) & (np.abs(ys - mid_y) >= gap / 2)
    return inflate(occ)


def reference_cost(costs: np.ndarray, s: tuple[int, int], g: tuple[int, int], m: float) -> float:
    """Plain heapq Dijkstra with the Smac 2D step cost (cells); inf when unreachable."""
    rows, cols = costs.shape
    dist = {s: 0.0}
    heap = [(0.0, s)]
    while heap:
        d, (r, c) = heapq.heappop(heap)
        if (r, c) == g:
            return d
        if d > dist[(r, c)]:
            continue
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                nr, nc = r + dr, c + dc
                if (dr, dc) == (0, 0) or not (0 <= nr < rows and 0 <= nc < cols):
                    continue
                cost = int(costs[nr, nc])
                if cost in (253, 254):
                    continue
                nd = d + math.hypot(dr, dc) * (1.0 + m * cost / 252.0)
                if nd < dist.get((nr, nc), math.inf):
                    dist[(nr, nc)] = nd
                    heapq.heappush(heap, (nd, (nr, nc)))
    return math.inf


def test_free_grid_path_costs_the_octile_distance_and_joins_start_to_goal(
    planner_cls: type[GridPlanner],
) -> None:
    info = grid(40, 60)
    costs = np.zeros(info.shape, np.uint8)
    start, goal = xy(info, 5, 5), xy(info, 30, 50)
    res = planner_cls().plan((costs, info), start, goal)
    assert res.ok and res.reason == "ok"
    assert res.cost == pytest.approx((45 + (math.sqrt(2) - 1) * 25) * RES)
    np.testing.assert_allclose(res.path[0], start)
    np.testing.assert_allclose(res.path[-1], goal)


def test_path_cost_equals_a_reference_dijkstra_on_random_costs(
    planner_cls: type[GridPlanner],
) -> None:
    rng = np.random.default_rng(3)
    info = grid(30, 30)
    costs = rng.integers(0, 253, size=info.shape).astype(np.uint8)
    costs[rng.random(info.shape) < 0.15] = 254
    costs[2, 2] = costs[27, 25] = 0
    planner = planner_cls(params=PlannerParams(tolerance=0.0, smooth_path=False))
    res = planner.plan((costs, info), xy(info, 2, 2), xy(info, 27, 25))
    expected = reference_cost(costs, (2, 2), (27, 25), 2.0)
    assert res.ok
    assert res.cost == pytest.approx(expected * RES, rel=1e-9)


def test_raw_and_smoothed_paths_never_touch_lethal_or_inscribed_cells(
    planner_cls: type[GridPlanner],
) -> None:
    info = grid(80, 120)
    costs = wall_with_gap(info)
    res = planner_cls().plan((costs, info), (1.0, 0.8), (5.0, 3.2))
    assert res.ok
    for path in (res.raw_path, res.path):
        assert not path_blocked((costs, info), path)


def test_smoothed_path_is_no_longer_than_the_raw_path_and_evenly_spaced(
    planner_cls: type[GridPlanner],
) -> None:
    info = grid(80, 120)
    costs = wall_with_gap(info)
    res = planner_cls().plan((costs, info), (1.0, 0.8), (5.0, 3.2))
    length = lambda p: float(np.hypot(*np.diff(p, axis=0).T).sum())  # noqa: E731
    assert length(res.path) < length(res.raw_path)
    assert np.hypot(*np.diff(res.path, axis=0).T).max() <= RES * 1.05


def test_high_cost_region_is_skirted_when_a_cheap_detour_exists(
    planner_cls: type[GridPlanner],
) -> None:
    info = grid(40, 60)
    costs = np.zeros(info.shape, np.uint8)
    costs[5:35, 25:35] = 200
    res = planner_cls(params=PlannerParams(cost_travel_multiplier=3.0)).plan(
        (costs, info), xy(info, 20, 5), xy(info, 20, 55)
    )
    rc = info.world_to_cell(res.raw_path)
    assert res.ok
    assert costs[rc[:, 0], rc[:, 1]].max() == 0


def test_unknown_cells_are_crossed_only_when_allowed(planner_cls: type[GridPlanner]) -> None:
    info = grid(30, 30)
    costs = np.zeros(info.shape, np.uint8)
    costs[:, 14:16] = 255
    start, goal = xy(info, 15, 3), xy(info, 15, 27)
    assert planner_cls().plan((costs, info), start, goal).ok
    res = planner_cls(params=PlannerParams(allow_unknown=False)).plan((costs, info), start, goal)
    assert not res.ok and res.reason == "no_path"


def test_occupied_goal_is_replaced_by_the_nearest_free_cell_within_tolerance(
    planner_cls: type[GridPlanner],
) -> None:
    info = grid(30, 30)
    costs = np.zeros(info.shape, np.uint8)
    costs[10:20, 20:24] = 254
    goal = xy(info, 15, 21)
    res = planner_cls(params=PlannerParams(tolerance=0.25)).plan(
        (costs, info), xy(info, 15, 3), goal
    )
    assert res.ok
    assert res.goal_xy is not None
    np.testing.assert_allclose(res.goal_xy, xy(info, 15, 19))
    np.testing.assert_allclose(res.path[-1], res.goal_xy)


def test_occupied_goal_without_free_cell_in_tolerance_fails_with_goal_occupied(
    planner_cls: type[GridPlanner],
) -> None:
    info = grid(30, 30)
    costs = np.zeros(info.shape, np.uint8)
    costs[5:25, 12:28] = 254
    res = planner_cls(params=PlannerParams(tolerance=0.1)).plan(
        (costs, info), xy(info, 15, 3), xy(info, 15, 20)
    )
    assert not res.ok and res.reason == "goal_occupied" and len(res.path) == 0


def test_start_on_a_lethal_cell_fails_with_start_occupied(planner_cls: type[GridPlanner]) -> None:
    info = grid(20, 20)
    costs = np.zeros(info.shape, np.uint8)
    costs[5, 5] = 254
    res = planner_cls().plan((costs, info), xy(info, 5, 5), xy(info, 15, 15))
    assert not res.ok and res.reason == "start_occupied"


def test_robot_standing_in_inscribed_space_can_still_plan_out_of_it(
    planner_cls: type[GridPlanner],
) -> None:
    info = grid(40, 40)
    occ = np.zeros(info.shape, bool)
    occ[:, :3] = True
    costs = inflate(occ)
    start = xy(info, 20, 5)
    assert costs[20, 5] == 253
    res = planner_cls().plan((costs, info), start, xy(info, 20, 30))
    assert res.ok


def test_enclosed_goal_fails_with_no_path(planner_cls: type[GridPlanner]) -> None:
    info = grid(30, 30)
    costs = np.zeros(info.shape, np.uint8)
    costs[10:21, 10] = costs[10:21, 20] = costs[10, 10:21] = costs[20, 10:21] = 254
    res = planner_cls().plan((costs, info), xy(info, 3, 3), xy(info, 15, 15))
    assert not res.ok and res.reason == "no_path"


def test_start_or_goal_off_the_grid_fails_with_out_of_bounds(
    planner_cls: type[GridPlanner],
) -> None:
    info = grid(20, 20)
    costs = np.zeros(info.shape, np.uint8)
    res = planner_cls().plan((costs, info), (0.5, 0.5), (5.0, 0.5))
    assert not res.ok and res.reason == "out_of_bounds"


def test_costmap_objects_with_info_and_costs_are_accepted(planner_cls: type[GridPlanner]) -> None:
    info = grid(20, 20)
    cm = Costmap(info, np.zeros(info.shape, np.uint8))
    assert planner_cls().plan(cm, (0.1, 0.1), (0.9, 0.9)).ok


def test_final_approach_orientation_is_the_direction_of_the_last_segment(
    planner_cls: type[GridPlanner],
) -> None:
    info = grid(20, 40)
    costs = np.zeros(info.shape, np.uint8)
    planner = planner_cls(params=PlannerParams(use_final_approach_orientation=True))
    res = planner.plan((costs, info), xy(info, 10, 2), xy(info, 10, 35), goal_yaw=1.0)
    assert res.goal_yaw == pytest.approx(0.0, abs=1e-9)
    plain = planner_cls().plan((costs, info), xy(info, 10, 2), xy(info, 10, 35), goal_yaw=1.0)
    assert plain.goal_yaw == 1.0


def test_path_blocked_reports_a_new_obstacle_on_the_path_but_not_behind_skip_distance(
    planner_cls: type[GridPlanner],
) -> None:
    info = grid(20, 60)
    costs = np.zeros(info.shape, np.uint8)
    res = planner_cls().plan((costs, info), xy(info, 10, 2), xy(info, 10, 55))
    assert not path_blocked((costs, info), res.path)
    costs[8:13, 30] = 254
    assert path_blocked((costs, info), res.path)
    costs[:] = 0
    costs[10, 3] = 253
    assert path_blocked((costs, info), res.path)
    assert not path_blocked((costs, info), res.path, skip_distance=0.3)


@pytest.mark.parametrize(
    ("key", "value"),
    [("tolerance", -0.1), ("cost_travel_multiplier", -1.0), ("replan_rate_hz", 0.0)],
)
def test_invalid_planner_parameters_raise_config_error_naming_the_key(
    key: str, value: float
) -> None:
    with pytest.raises(ConfigError, match=key):
        PlannerParams(**{key: value})


def test_a_robot_outside_inscribed_space_is_never_planned_through_it(
    planner_cls: type[GridPlanner],
) -> None:
    # The robot stands on a free cell; a post's inscribed ring lies within the escape radius
    # on the straight line to the goal. Skimming through the ring would be shorter, but the
    # controller enters no inscribed cell from outside, so the path goes round it.
    info = grid(40, 40)
    occ = np.zeros(info.shape, bool)
    occ[20, 12] = True
    costs = inflate(occ, inscribed=0.1, radius=0.2)
    assert costs[20, 5] == 0 and costs[20, 10] == 253
    params = PlannerParams(start_escape_radius=0.5, cost_travel_multiplier=0.0, smooth_path=False)
    res = planner_cls(params=params).plan((costs, info), xy(info, 20, 5), xy(info, 20, 30))
    assert res.ok
    rc = info.world_to_cell(res.raw_path)
    assert (costs[rc[:, 0], rc[:, 1]] >= 253).sum() == 0


def test_leaving_inscribed_space_crosses_only_the_inscribed_cells_joined_to_the_start(
    planner_cls: type[GridPlanner],
) -> None:
    # The robot stands in a wall's inscribed band; a post's separate ring lies within the
    # escape radius on the way to the goal: the path leaves the band, then goes round the ring.
    info = grid(40, 40)
    occ = np.zeros(info.shape, bool)
    occ[:, 2] = True
    occ[20, 9] = True
    costs = inflate(occ, inscribed=0.1, radius=0.2)
    assert costs[20, 4] == 253 and costs[20, 5] < 253 and costs[20, 7] == 253
    params = PlannerParams(start_escape_radius=0.5, cost_travel_multiplier=0.0, smooth_path=False)
    res = planner_cls(params=params).plan((costs, info), xy(info, 20, 4), xy(info, 20, 30))
    assert res.ok
    rc = info.world_to_cell(res.raw_path)
    blocked = costs[rc[:, 0], rc[:, 1]] >= 253
    assert blocked[0] and not blocked[rc[:, 1] >= 5].any()

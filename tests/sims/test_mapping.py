"""Mapping: the counting model, and the map a 2D laser builds: table legs yes, table top no."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.ndimage as ndi

from navstack.grid import GridInfo
from sims.geometry import box, cylinder, rasterize
from sims.ground_truth import COLLISION, collision_labels, obstacle_cells, reachable_free
from sims.mapping import CountingMap, ExplorationParams, exploration_poses, explore_world
from sims.physics import Simulator
from sims.render import missed_cells
from sims.robot import RobotSpec
from sims.world import Item, World
from sims.worlds import generate_world

ROBOT = RobotSpec()
T = 0.1
SMALL_ROOMS = {"office": 101, "kitchen": 0, "living_room": 200, "bedroom": 0, "bathroom": 0}
TABLE_X, TABLE_Y, TABLE_W, TABLE_D, LEG_R = 2.5, 1.5, 1.2, 0.8, 0.025


def _walls(w: float, h: float) -> list:
    return [
        box("wall_south", w / 2, T / 2, w, T, 0, 2.5),
        box("wall_north", w / 2, h - T / 2, w, T, 0, 2.5),
        box("wall_west", T / 2, h / 2, T, h - 2 * T, 0, 2.5),
        box("wall_east", w - T / 2, h / 2, T, h - 2 * T, 0, 2.5),
    ]


def _table_room() -> World:
    """4 x 3 m room, one 1.2 x 0.8 m table at (2.5, 1.5): four 5 cm legs, top at 0.72 m."""
    hx, hy = TABLE_W / 2 - 0.04 - LEG_R, TABLE_D / 2 - 0.04 - LEG_R
    legs = [
        cylinder(f"leg_{i}", TABLE_X + sx * hx, TABLE_Y + sy * hy, LEG_R, 0.0, 0.72)
        for i, (sx, sy) in enumerate(((-1, -1), (1, -1), (1, 1), (-1, 1)))
    ]
    top = box("top", TABLE_X, TABLE_Y, TABLE_W, TABLE_D, 0.72, 0.75)
    table = Item("table", (TABLE_X, TABLE_Y, 0.0), [*legs, top])
    return World("table_room", "office", 0, 4.0, 3.0, _walls(4.0, 3.0), [table], (1.0, 1.5))


@pytest.fixture(scope="module")
def table_room():
    world = _table_room()
    grid = explore_world(world, seed=0)
    return world, grid


@pytest.fixture(scope="module")
def small_rooms():
    """One small split room per category (the smallest office and living room), explored once."""
    out = {}
    for cat, seed in SMALL_ROOMS.items():
        w = generate_world(cat, seed)
        out[cat] = (w, explore_world(w, seed=0))
    return out


def _parts(world: World, prefix: str) -> list:
    return [p for p in world.items[0].parts if p.name.startswith(prefix)]


# -- the whole story of the issue -------------------------------------------------------------


def test_map_shows_the_table_legs_not_its_top_and_the_robot_is_stopped_by_the_top(
    table_room,
) -> None:
    world, grid = table_room
    info = grid.info
    legs, (top,) = _parts(world, "leg"), _parts(world, "top")
    # 1. Every leg shows in the map.
    for leg in legs:
        assert grid.occupied[rasterize([leg], info)].any(), leg.name
    # 2. The top does not: its cells away from the legs are free or unknown, never occupied.
    top_cells = rasterize([top], info)
    near_legs = ndi.binary_dilation(rasterize(legs, info), iterations=2)
    inner = top_cells & ~near_legs
    assert inner.sum() > 250
    assert not grid.occupied[inner].any()
    assert grid.free[inner].mean() > 0.9  # the laser looked under it
    # ... while the ground truth has the top's whole border as COLLISION.
    labels = collision_labels(world, info, ROBOT)
    border = top_cells & ~ndi.binary_erosion(top_cells)
    assert np.all(labels[border] == COLLISION)
    assert missed_cells(labels, grid)[border & ~near_legs].all()
    # 3. Driven at the table between its front legs, the robot bumps into the top.
    sim = Simulator(world=world, robot=ROBOT)
    sim.set_pose(TABLE_X, 0.5, math.pi / 2)
    front_edge = TABLE_Y - TABLE_D / 2
    bumps = []
    for _ in range(40):
        bumps += sim.step(0.4, 0.0, 0.1)
    assert [b.part for b in bumps] == ["top"]
    (bump,) = bumps
    assert bump.point[1] == pytest.approx(front_edge, abs=0.01)
    assert bump.point[0] == pytest.approx(TABLE_X, abs=0.02)
    assert bump.direction[1] == pytest.approx(1.0, abs=0.02)
    _, y, _ = sim.pose
    assert y == pytest.approx(front_edge - ROBOT.radius, abs=0.01)  # stopped at the edge
    assert sim.touching == ["top"]


# -- explore_world ----------------------------------------------------------------------------


def test_cells_no_beam_reached_are_unknown(table_room) -> None:
    world, grid = table_room
    xs, ys = grid.info.cell_centres()
    outside = (xs < -0.05) | (ys < -0.05) | (xs > world.width + 0.05) | (ys > world.height + 0.05)
    assert grid.unknown[outside].all()
    assert np.isnan(grid.data[outside]).all()
    inside = (xs > T) & (xs < world.width - T) & (ys > T) & (ys < world.height - T)
    assert not grid.unknown[inside].any()  # an empty-ish room is seen everywhere


def test_walls_are_occupied_where_they_face_the_room(table_room) -> None:
    _, grid = table_room
    r, c = grid.info.world_to_cell(np.array([[0.075, 1.5], [2.0, 2.925]])).T
    assert grid.occupied[r, c].all()


def test_map_uses_karto_thresholds_and_keeps_hit_ratios(table_room) -> None:
    _, grid = table_room
    assert (grid.occupied_thresh, grid.free_thresh) == (0.25, 0.1)
    known = grid.data[~grid.unknown]
    assert known.min() >= 0.0 and known.max() <= 1.0
    assert ((known > 0.0) & (known < 1.0)).any()  # ratios, not a trinary map
    assert grid.meta["world"] == "table_room" and grid.meta["exploration_poses"] > 10


def test_same_seed_gives_the_identical_map(table_room) -> None:
    world, grid = table_room
    again = explore_world(world, seed=0)
    assert np.array_equal(grid.data, again.data, equal_nan=True)
    other = explore_world(world, seed=1)
    assert not np.array_equal(grid.data, other.data, equal_nan=True)


def test_exploration_poses_lie_on_reachable_cells_clear_of_obstacles(table_room) -> None:
    """Reachability is judged per cell, so a jittered pose may come within ~2 cells' width."""
    world, grid = table_room
    info = grid.info
    reach = reachable_free(world, info, obstacle_cells(world, info, ROBOT), ROBOT)
    poses = exploration_poses(reach, info, np.random.default_rng(3), ExplorationParams())
    assert poses.shape[1] == 3 and len(poses) > 10
    rc = info.world_to_cell(poses[:, :2])
    assert reach[rc[:, 0], rc[:, 1]].all()
    sim = Simulator(world=world)
    assert not any(sim.pose_collides(x, y, margin=-2 * info.resolution) for x, y, _ in poses)


@pytest.mark.parametrize("category", sorted(SMALL_ROOMS))
def test_laser_misses_at_least_15_percent_of_collision_cells(small_rooms, category: str) -> None:
    """The part the network must learn (issue requirement; all rooms: experiments/laser_gap.py)."""
    world, grid = small_rooms[category]
    labels = collision_labels(world, grid.info, ROBOT)
    missed = missed_cells(labels, grid).sum() / (labels == COLLISION).sum()
    assert missed >= 0.15, f"{world.name}: {100 * missed:.1f}%"


# -- the counting model -----------------------------------------------------------------------


@pytest.fixture
def strip() -> CountingMap:
    """20 x 10 cells of 0.1 m at the origin, no miss margin."""
    return CountingMap(GridInfo(0.1, 20, 10))


def _row(cmap: CountingMap, arr: np.ndarray, row: int = 5) -> np.ndarray:
    return arr.reshape(cmap.info.shape)[row]


def test_a_beam_hits_its_end_cell_and_misses_every_cell_before_it(strip: CountingMap) -> None:
    strip.integrate(np.array([[0.05, 0.55, 0.0]]), np.array([0.0]), np.array([[1.0]]), 5.0)
    hits, misses = _row(strip, strip.hits), _row(strip, strip.misses)
    assert hits.tolist() == [0] * 10 + [1] + [0] * 9
    assert misses.tolist() == [1] * 10 + [0] * 10
    assert strip.hits.sum() == 1 and strip.misses.sum() == 10  # nothing off the beam's row


def test_a_beam_without_return_misses_up_to_range_max(strip: CountingMap) -> None:
    strip.integrate(np.array([[0.05, 0.55, 0.0]]), np.array([0.0]), np.array([[np.inf]]), 1.52)
    assert strip.hits.sum() == 0
    assert _row(strip, strip.misses).tolist() == [1] * 16 + [0] * 4


def test_miss_margin_spares_the_cells_just_before_a_return() -> None:
    cmap = CountingMap(GridInfo(0.1, 20, 10), miss_margin=0.16)
    cmap.integrate(np.array([[0.05, 0.55, 0.0]]), np.array([0.0]), np.array([[1.0]]), 5.0)
    assert _row(cmap, cmap.misses).tolist() == [1] * 9 + [0] * 11
    assert _row(cmap, cmap.hits)[10] == 1


def test_each_cell_is_counted_at_most_once_per_beam() -> None:
    info = GridInfo(0.05, 60, 60)
    angles = np.linspace(-math.pi, math.pi, 73)
    for a in angles:
        cmap = CountingMap(info)
        ranges = np.array([[1.2 if a > 0 else np.inf]])
        cmap.integrate(np.array([[1.5, 1.5, 0.3]]), np.array([a]), ranges, 1.4)
        assert cmap.misses.max() == 1 and cmap.hits.max() <= 1
        assert not ((cmap.hits > 0) & (cmap.misses > 0)).any()
        # A straight beam of length L crosses at least L / (sqrt 2 * res) cells.
        assert cmap.misses.sum() >= (1.2 if a > 0 else 1.4) / (math.sqrt(2) * 0.05) - 1


def test_batched_scans_count_like_scans_one_by_one() -> None:
    info = GridInfo(0.05, 80, 60)
    rng = np.random.default_rng(0)
    poses = np.column_stack(
        [rng.uniform(0.5, 3.5, 5), rng.uniform(0.5, 2.5, 5), rng.uniform(-3, 3, 5)]
    )
    angles = np.linspace(-2.3, 2.3, 31)
    ranges = rng.uniform(0.2, 3.0, (5, 31))
    ranges[rng.random((5, 31)) < 0.2] = np.inf
    batched, single = CountingMap(info), CountingMap(info)
    batched.integrate(poses, angles, ranges, 4.0)
    for p, r in zip(poses, ranges, strict=True):
        single.integrate(p[None], angles, r[None], 4.0)
    assert np.array_equal(batched.hits, single.hits)
    assert np.array_equal(batched.misses, single.misses)


def test_beams_leaving_the_grid_count_only_their_cells_on_it(strip: CountingMap) -> None:
    strip.integrate(np.array([[1.55, 0.55, 0.0]]), np.array([0.0]), np.array([[2.0]]), 5.0)
    assert strip.hits.sum() == 0
    assert _row(strip, strip.misses).tolist() == [0] * 15 + [1] * 5


def test_occupancy_is_the_hit_ratio_and_nan_where_never_observed(strip: CountingMap) -> None:
    pose = np.array([[0.05, 0.55, 0.0]])
    strip.integrate(pose, np.array([0.0]), np.array([[1.0]]), 5.0)
    strip.integrate(pose, np.array([0.0]), np.array([[1.0]]), 5.0)
    strip.integrate(pose, np.array([0.0]), np.array([[1.5]]), 5.0)  # passes through col 10
    grid = strip.occupancy()
    row = grid.data[5]
    assert row[10] == pytest.approx(2 / 3)
    assert row[15] == pytest.approx(1.0) and row[0] == 0.0
    assert np.isnan(row[16:]).all() and np.isnan(grid.data[4]).all()
    assert grid.occupied[5, 10] and grid.free[5, 0] and grid.unknown[5, 19]
    assert CountingMap(GridInfo(0.1, 4, 3)).occupancy().unknown.all()

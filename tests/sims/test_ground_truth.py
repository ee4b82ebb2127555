"""Ground truth: the wavefront keeps object borders the robot can reach, ignores the rest."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import scipy.ndimage as ndi

from navstack.mapio import load_map, save_map
from sims.geometry import Part, box, cylinder, rasterize, transform
from sims.ground_truth import (
    COLLISION,
    FREE,
    IGNORE,
    collision_labels,
    grid_to_labels,
    labels_to_grid,
    obstacle_cells,
    reachable_free,
    world_grid,
)
from sims.robot import RobotSpec
from sims.world import Item, World

ROBOT = RobotSpec()
T = 0.1  # wall thickness; walls stand inside [0, W] x [0, H] like the generator's


def _walls(w: float, h: float) -> list[Part]:
    return [
        box("wall_south", w / 2, T / 2, w, T, 0, 2.5),
        box("wall_north", w / 2, h - T / 2, w, T, 0, 2.5),
        box("wall_west", T / 2, h / 2, T, h - 2 * T, 0, 2.5),
        box("wall_east", w - T / 2, h / 2, T, h - 2 * T, 0, 2.5),
    ]


def _world(items: list[Item], *, w: float = 4.0, h: float = 3.0, walls=None, free=(1.0, 1.5)):
    return World("gt", "office", 0, w, h, walls if walls is not None else _walls(w, h), items, free)


def _item(name: str, parts: list[Part]) -> Item:
    return Item(name, (0.0, 0.0, 0.0), parts)


def _at(labels: np.ndarray, info, x: float, y: float) -> int:
    r, c = info.world_to_cell(np.array([[x, y]]))[0]
    return int(labels[r, c])


@pytest.fixture(scope="module")
def cabinet_room():
    """4 x 3 m room with a 0.6 x 0.6 m cabinet at (2.5, 1.5), edges on cell boundaries."""
    world = _world([_item("cabinet", [box("cabinet", 2.5, 1.5, 0.6, 0.6, 0.0, 1.0)])])
    info = world_grid(world, 0.05)
    return world, info, collision_labels(world, info, ROBOT)


def test_object_border_next_to_reachable_space_is_collision(cabinet_room) -> None:
    _, info, lab = cabinet_room
    for x, y in ((2.225, 1.5), (2.775, 1.5), (2.5, 1.225), (2.5, 1.775), (2.225, 1.225)):
        assert _at(lab, info, x, y) == COLLISION, (x, y)


def test_object_interior_is_ignored(cabinet_room) -> None:
    _, info, lab = cabinet_room
    for x, y in ((2.5, 1.5), (2.275, 1.5), (2.725, 1.725)):
        assert _at(lab, info, x, y) == IGNORE, (x, y)


def test_reachable_free_space_is_free_right_up_to_the_object(cabinet_room) -> None:
    world, info, lab = cabinet_room
    obstacles = obstacle_cells(world, info, ROBOT)
    reach = reachable_free(world, info, obstacles, ROBOT)
    assert reach.any() and np.all(lab[reach] == FREE)
    assert _at(lab, info, 2.175, 1.5) == FREE  # the cell touching the cabinet's face
    assert _at(lab, info, 0.125, 0.125) == FREE  # a corner the robot's centre never reaches


def test_outside_the_walls_is_ignored_and_only_the_inner_wall_face_is_collision(
    cabinet_room,
) -> None:
    world, info, lab = cabinet_room
    assert _at(lab, info, -0.3, 1.5) == IGNORE
    assert _at(lab, info, -0.025, 1.5) == IGNORE  # obstacle-free, but outside
    assert _at(lab, info, 0.025, 1.5) == IGNORE  # outer half of the wall
    assert _at(lab, info, 0.075, 1.5) == COLLISION  # inner face
    assert _at(lab, info, world.width - 0.075, 1.5) == COLLISION


def test_labels_follow_the_wavefront_rule_on_every_cell(cabinet_room) -> None:
    world, info, lab = cabinet_room
    obstacles = obstacle_cells(world, info, ROBOT)
    assert lab.dtype == np.int8 and set(np.unique(lab)) == {IGNORE, FREE, COLLISION}
    free = lab == FREE
    assert not (free & obstacles).any()
    assert np.array_equal(lab == COLLISION, obstacles & ndi.binary_dilation(free, np.ones((3, 3))))


@pytest.mark.parametrize(
    ("dx", "dy"), [(0.025, 0.025), (0.0, 0.0), (0.0, 0.013), (0.049, 0.001), (0.0121, 0.0377)]
)
def test_a_thin_leg_is_never_lost_by_rasterisation(dx: float, dy: float) -> None:
    """A 2 cm leg anywhere in a cell claims exactly the cells its disc touches."""
    cx, cy, r = 2.5 + dx, 1.5 + dy, 0.01
    world = _world([_item("stool", [cylinder("leg", cx, cy, r, 0.0, 0.7)])])
    info = world_grid(world, 0.05)
    got = rasterize(world.items[0].parts, info)
    # Exact reference: the closest point of each cell square to the disc centre.
    xs, ys = info.cell_centres()
    h = info.resolution / 2
    qx = np.clip(cx, xs - h, xs + h)
    qy = np.clip(cy, ys - h, ys + h)
    d = np.hypot(qx - cx, qy - cy)
    assert np.all(got[d < r - 1e-5]) and not np.any(got[d > r + 1e-5])
    assert 1 <= got.sum() <= 4
    lab = collision_labels(world, info, ROBOT)
    assert np.all(lab[got] == COLLISION)


def test_a_thin_rotated_post_is_never_lost_by_rasterisation() -> None:
    post = transform(box("post", 0, 0, 0.02, 0.02, 0.0, 0.7), 2.5121, 1.5377, math.radians(30))
    world = _world([_item("post", [post])])
    info = world_grid(world, 0.05)
    got = rasterize([post], info)
    # Dense samples of the post all fall in claimed cells.
    u = np.linspace(-0.0099, 0.0099, 41)
    lx, ly = np.meshgrid(u, u)
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    pts = np.stack([2.5121 + c * lx - s * ly, 1.5377 + s * lx + c * ly], -1).reshape(-1, 2)
    rc = info.world_to_cell(pts)
    assert np.all(got[rc[:, 0], rc[:, 1]])
    assert got.sum() <= 4
    assert np.all(collision_labels(world, info, ROBOT)[got] == COLLISION)


def test_a_closed_box_the_robot_cannot_enter_keeps_only_its_outer_face() -> None:
    """A sealed 1 m enclosure with a stool inside: only the outside face can be hit."""
    x0, y0, s = 2.0, 1.0, 1.0
    shell = [
        box("box_s", x0 + s / 2, y0 + T / 2, s, T, 0, 1.0),
        box("box_n", x0 + s / 2, y0 + s - T / 2, s, T, 0, 1.0),
        box("box_w", x0 + T / 2, y0 + s / 2, T, s - 2 * T, 0, 1.0),
        box("box_e", x0 + s - T / 2, y0 + s / 2, T, s - 2 * T, 0, 1.0),
    ]
    stool = cylinder("stool", x0 + s / 2, y0 + s / 2, 0.1, 0.0, 0.6)
    world = _world([_item("crate", shell), _item("stool", [stool])])
    info = world_grid(world, 0.05)
    lab = collision_labels(world, info, ROBOT)
    assert _at(lab, info, x0 + 0.025, 1.5) == COLLISION  # outer face
    assert _at(lab, info, x0 + 0.075, 1.5) == IGNORE  # inner face
    assert _at(lab, info, x0 + 0.3, 1.5) == IGNORE  # the box's free interior
    assert np.all(lab[rasterize([stool], info)] == IGNORE)  # the stool nobody can reach


def test_a_sealed_second_room_is_ignored_entirely() -> None:
    w, h = 6.0, 3.0
    walls = [*_walls(w, h), box("partition_0", 3.0, h / 2, T, h - 2 * T, 0, 2.5)]
    cabinet = box("cabinet", 4.5, 1.5, 0.6, 0.6, 0.0, 1.0)
    world = _world([_item("cabinet", [cabinet])], w=w, h=h, walls=walls, free=(1.5, 1.5))
    info = world_grid(world, 0.05)
    lab = collision_labels(world, info, ROBOT)
    xs, _ = info.cell_centres()
    assert np.all(lab[xs > 3.05] == IGNORE)  # the far room, its walls and its cabinet
    assert _at(lab, info, 2.975, 1.5) == COLLISION  # the partition's near face
    assert (lab[xs < 2.95] == FREE).any()


def test_a_free_point_inside_furniture_leaves_nothing_reachable() -> None:
    world = _world([_item("cabinet", [box("cabinet", 1.0, 1.5, 0.6, 0.6, 0.0, 1.0)])])
    info = world_grid(world, 0.05)
    assert not reachable_free(world, info, obstacle_cells(world, info, ROBOT), ROBOT).any()
    assert np.all(collision_labels(world, info, ROBOT) == IGNORE)


def test_parts_above_the_robot_body_are_not_obstacles() -> None:
    lamp = box("lamp", 2.5, 1.5, 0.6, 0.6, 1.5, 2.0)  # hangs above the 1.1 m body
    world = _world([_item("lamp", [lamp])])
    info = world_grid(world, 0.05)
    assert np.all(collision_labels(world, info, ROBOT)[rasterize([lamp], info)] == FREE)


def test_world_grid_spans_the_world_plus_its_margin() -> None:
    info = world_grid(_world([], w=4.03, h=3.0), 0.05, margin=0.5)
    assert (info.origin_x, info.origin_y) == (-0.5, -0.5)
    assert info.width == 101 and info.height == 80  # ceil(5.03 / 0.05), 4.0 / 0.05


def test_labels_survive_a_ros_map_round_trip(cabinet_room, tmp_path: Path) -> None:
    _, info, lab = cabinet_room
    grid = labels_to_grid(lab, info)
    assert np.array_equal(grid_to_labels(grid), lab)
    save_map(grid, tmp_path / "collision.yaml")
    assert np.array_equal(grid_to_labels(load_map(tmp_path / "collision.yaml")), lab)

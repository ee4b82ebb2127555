"""Procedural worlds: reproducible, split by documented seeds, and physically sensible rooms."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import scipy.ndimage as ndi

from navstack.errors import ScenarioError
from sims.geometry import Part, box, convex_overlap
from sims.ground_truth import obstacle_cells, reachable_free, world_grid
from sims.laser import Laser
from sims.physics import Simulator
from sims.robot import LaserSpec, RobotSpec
from sims.world import World
from sims.worlds import (
    CATEGORIES,
    SPLIT_COUNTS,
    SPLIT_SEED_START,
    WALL_THICKNESS,
    fig1_office,
    generate_world,
    split_worlds,
)

ROBOT = RobotSpec()
SPLITS = ("train", "val", "test", "new")
ALL_WORLD_IDS = [pair for split in SPLITS for pair in split_worlds(split)] + [("fig1_office", 0)]


@pytest.fixture(scope="module")
def all_worlds() -> dict[str, World]:
    """Every split world plus the Fig. 1 office, generated once (~0.1 s each)."""
    out = {}
    for cat, seed in ALL_WORLD_IDS:
        w = generate_world(cat, seed)
        out[w.name] = w
    return out


def _world_names() -> list[str]:
    return [f"{c}_{s}" if c != "fig1_office" else c for c, s in ALL_WORLD_IDS]


@pytest.fixture(params=_world_names())
def world(request, all_worlds: dict[str, World]) -> World:
    return all_worlds[request.param]


@pytest.fixture(params=[n for n in _world_names() if n != "fig1_office"])
def generated_world(request, all_worlds: dict[str, World]) -> World:
    """The procedural split worlds (the Fig. 1 office is one open room, hand-placed)."""
    return all_worlds[request.param]


def _collidable(p: Part) -> bool:
    return p.robot_collidable(ROBOT.body_z_min, ROBOT.body_z_max)


def _inside(world: World, info) -> np.ndarray:
    xs, ys = info.cell_centres()
    t = WALL_THICKNESS
    return (xs > t) & (xs < world.width - t) & (ys > t) & (ys < world.height - t)


# -- reproducibility --------------------------------------------------------------------------


def test_same_category_and_seed_give_byte_identical_world_files(tmp_path: Path) -> None:
    w = generate_world("kitchen", 5)
    w.save(tmp_path / "a.json")
    w.save(tmp_path / "b.json")
    generate_world("kitchen", 5).save(tmp_path / "c.json")
    a = (tmp_path / "a.json").read_bytes()
    assert a == (tmp_path / "b.json").read_bytes() == (tmp_path / "c.json").read_bytes()


def test_different_seeds_give_different_worlds() -> None:
    dicts = [json.dumps(generate_world("bathroom", s).to_dict()["items"]) for s in range(4)]
    assert len(set(dicts)) == 4
    assert generate_world("kitchen", 0).to_dict() != generate_world("bedroom", 0).to_dict()


def test_unknown_category_is_a_scenario_error_listing_the_known_ones() -> None:
    with pytest.raises(ScenarioError, match="'garage'.*office.*fig1_office"):
        generate_world("garage", 0)


# -- splits -----------------------------------------------------------------------------------


def test_splits_have_34_9_9_rooms_as_in_the_paper() -> None:
    assert [len(split_worlds(s)) for s in ("train", "val", "test")] == [34, 9, 9]
    assert len(split_worlds("new")) >= len(CATEGORIES)
    for s in SPLITS:
        assert {c for c, _ in split_worlds(s)} == set(CATEGORIES)
        assert sum(SPLIT_COUNTS[s].values()) == len(split_worlds(s))


def test_splits_are_disjoint_and_inside_their_documented_seed_ranges() -> None:
    seen: set[tuple[str, int]] = set()
    for s in SPLITS:
        pairs = split_worlds(s)
        assert len(set(pairs)) == len(pairs)
        assert not seen & set(pairs)
        seen |= set(pairs)
        lo = SPLIT_SEED_START[s]
        assert all(lo <= seed < lo + 100 for _, seed in pairs)


def test_unknown_split_is_a_scenario_error() -> None:
    with pytest.raises(ScenarioError, match="unknown split 'dev'"):
        split_worlds("dev")


# -- every generated room ---------------------------------------------------------------------


def test_furniture_parts_of_different_items_never_overlap(world: World) -> None:
    # Walls count as one more item: furniture must not stand in a wall or a partition.
    groups = [list(world.walls)] + [it.parts for it in world.items]
    parts = [(g, p) for g, ps in enumerate(groups) for p in ps if _collidable(p)]
    bb = np.array([p.bbox() for _, p in parts])
    z = np.array([(p.z_min, p.z_max) for _, p in parts])
    gid = np.array([g for g, _ in parts])
    eps = 1e-6
    cand = (
        (bb[:, None, 0] < bb[None, :, 2] - eps)
        & (bb[None, :, 0] < bb[:, None, 2] - eps)
        & (bb[:, None, 1] < bb[None, :, 3] - eps)
        & (bb[None, :, 1] < bb[:, None, 3] - eps)
        & (z[:, None, 0] < z[None, :, 1])
        & (z[None, :, 0] < z[:, None, 1])
        & (gid[:, None] < gid[None, :])
    )
    clashes = [
        (parts[i][1].name, parts[j][1].name)
        for i, j in zip(*np.nonzero(cand), strict=True)
        if convex_overlap(parts[i][1], parts[j][1])
    ]
    assert not clashes, clashes


def test_every_item_stands_inside_the_outer_walls(world: World) -> None:
    t, tol = WALL_THICKNESS, 1e-6
    for item in world.items:
        for p in item.parts:
            x0, y0, x1, y1 = p.bbox()
            assert x0 >= t - tol and y0 >= t - tol, (item.type, p.name)
            assert x1 <= world.width - t + tol and y1 <= world.height - t + tol, (item.type, p.name)


def test_reachable_free_space_is_connected_and_covers_most_of_the_floor(world: World) -> None:
    info = world_grid(world, 0.05)
    obstacles = obstacle_cells(world, info, ROBOT)
    reach = reachable_free(world, info, obstacles, ROBOT)
    inside = _inside(world, info)
    assert not (reach & ~inside).any()  # one region, inside the room
    assert ndi.label(reach, structure=np.ones((3, 3)))[1] == 1
    # The robot centre can stand on a good share of the room ...
    interior_area = (world.width - 2 * WALL_THICKNESS) * (world.height - 2 * WALL_THICKNESS)
    assert reach.sum() * info.resolution**2 >= 0.15 * interior_area
    # ... and its body sweeps most of the obstacle-free floor (corners excepted).
    sweep = ndi.distance_transform_edt(~reach) * info.resolution <= ROBOT.radius + info.resolution
    floor = inside & ~obstacles
    assert sweep[floor].mean() >= 0.6


def test_free_point_is_reachable_and_clear_of_obstacles(world: World) -> None:
    info = world_grid(world, 0.05)
    reach = reachable_free(world, info, obstacle_cells(world, info, ROBOT), ROBOT)
    r, c = info.world_to_cell(np.array([world.free_point]))[0]
    assert reach[r, c]
    assert not Simulator(world=world).pose_collides(*world.free_point, margin=0.02)


def test_generated_room_has_a_partition_with_a_doorway_between_both_sides(
    generated_world: World,
) -> None:
    world = generated_world
    partitions = [p for p in world.walls if p.name.startswith("partition_")]
    assert partitions
    # The pieces of one partition share the line they stand on, one wall thickness wide.
    boxes = np.array([p.bbox() for p in partitions])
    horizontal = (
        np.allclose(boxes[:, 3] - boxes[:, 1], WALL_THICKNESS) and np.ptp(boxes[:, 1]) < 1e-9
    )
    axis = 1 if horizontal else 0
    assert np.ptp(boxes[:, axis]) < 1e-9
    line = float(boxes[0, axis] + boxes[0, axis + 2]) / 2
    info = world_grid(world, 0.05)
    reach = reachable_free(world, info, obstacle_cells(world, info, ROBOT), ROBOT)
    xs, ys = info.cell_centres()
    coord = ys if horizontal else xs
    # The robot reaches both sides of the partition: a doorway is open to it.
    assert (reach & (coord < line)).any() and (reach & (coord > line)).any()


# -- the Fig. 1 office ------------------------------------------------------------------------


def test_fig1_office_has_a_row_of_tables_whose_tops_block_the_straight_line_unseen() -> None:
    w = fig1_office()
    assert sum(it.type == "table" for it in w.items) >= 3
    (x0, y), (x1, _) = (1.5, 4.2), (7.5, 4.2)
    segment = box("segment", (x0 + x1) / 2, y, x1 - x0, 1e-3, 0.0, 1.0)
    tops = [p for it in w.items if it.type == "table" for p in it.parts if p.name == "top"]
    assert any(convex_overlap(segment, top) for top in tops)
    visible = [p for p in w.parts() if p.laser_visible(ROBOT.laser.height)]
    assert not [p.name for p in visible if convex_overlap(segment, p)]
    # The laser agrees: a beam along the line from the start sees past the goal.
    laser = Laser(spec=LaserSpec(noise_std=0.0), rng=np.random.default_rng(0))
    ranges = laser.exact_ranges(Simulator(world=w), (x0, y, 0.0))
    assert ranges[np.argmin(np.abs(laser.angles))] > x1 - x0


def test_fig1_office_is_the_same_every_time() -> None:
    assert fig1_office().to_dict() == generate_world("fig1_office", 0).to_dict()

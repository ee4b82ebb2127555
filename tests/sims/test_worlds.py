"""Procedural worlds: reproducible, split by documented seeds, and physically sensible rooms."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
import scipy.ndimage as ndi

from navstack.errors import ScenarioError
from sims.furniture import CATALOGUE
from sims.geometry import Part, box, convex_overlap, transform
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
    Layout,
    fig1_office,
    generate_world,
    split_worlds,
    world_layout,
)

ROBOT = RobotSpec()
SPLITS = ("train", "val", "test", "new")
ALL_WORLD_IDS = [pair for split in SPLITS for pair in split_worlds(split)] + [("fig1_office", 0)]


@pytest.fixture(scope="module")
def all_worlds() -> dict[str, World]:
    """Every split world plus the Fig. 1 office, generated once (~0.05 s each)."""
    out = {}
    for cat, seed in ALL_WORLD_IDS:
        w = generate_world(cat, seed)
        out[w.name] = w
    return out


#: sha256 of the Fig. 1 office's world.json as the original generator wrote it (commit
#: 74e82a6): the demo and its scenario depend on this exact world.
FIG1_SHA256 = "850939d4aadb6c729cbb0bbb5cdb6843d03bedf8050a6542d1f85b59dda8b1f5"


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


def test_the_global_numpy_random_state_does_not_change_a_world() -> None:
    np.random.seed(1)
    a = generate_world("office", 7).to_dict()
    np.random.seed(2)
    np.random.random(10)
    assert generate_world("office", 7).to_dict() == a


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


def test_per_category_k_gives_the_first_k_seeds_of_every_categorys_range() -> None:
    for split, start in SPLIT_SEED_START.items():
        pairs = split_worlds(split, per_category=20)
        assert len(pairs) == 20 * len(CATEGORIES)
        for cat in CATEGORIES:
            assert [s for c, s in pairs if c == cat] == list(range(start, start + 20))


def test_per_category_none_gives_the_splits_own_counts() -> None:
    for s in SPLITS:
        assert split_worlds(s, per_category=None) == split_worlds(s)
    assert len(split_worlds("train", None)) == 34


def test_splits_of_100_per_category_fill_their_seed_ranges_without_overlap() -> None:
    full = {s: set(split_worlds(s, per_category=100)) for s in SPLITS}
    assert all(len(pairs) == 500 for pairs in full.values())
    for i, a in enumerate(SPLITS):
        for b in SPLITS[i + 1 :]:
            assert not full[a] & full[b], (a, b)
    for s in SPLITS:
        assert set(split_worlds(s)) <= full[s]


@pytest.mark.parametrize("k", [0, 101, -3, 2.5, True, "7"])
def test_per_category_outside_1_to_100_is_a_scenario_error(k) -> None:
    with pytest.raises(ScenarioError, match="worlds per category"):
        split_worlds("train", per_category=k)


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


def _layout(world: World) -> Layout:
    return world_layout(world.category, world.seed)


def _reach(world: World):
    info = world_grid(world, 0.05)
    return info, reachable_free(world, info, obstacle_cells(world, info, ROBOT), ROBOT)


def _gap(a: Part, b: Part) -> float:
    """Distance between the bounding boxes of two parts (0 when they touch or overlap)."""
    ax0, ay0, ax1, ay1 = a.bbox()
    bx0, by0, bx1, by1 = b.bbox()
    return float(np.hypot(max(ax0 - bx1, bx0 - ax1, 0.0), max(ay0 - by1, by0 - ay1, 0.0)))


def _footprint(item, pad: float = 0.0) -> Part:
    w = item.params["width"]
    d = item.params.get("depth", item.params.get("length"))
    return transform(box("fp", 0, 0, w + 2 * pad, d + 2 * pad, 0.0, 1.0), *item.pose)


def _generated(all_worlds: dict[str, World]) -> list[World]:
    return [w for name, w in all_worlds.items() if name != "fig1_office"]


def test_generated_world_has_two_to_four_rooms_and_the_robot_reaches_every_one(
    generated_world: World,
) -> None:
    world = generated_world
    layout = _layout(world)
    assert 2 <= len(layout.rooms) <= 4
    info, reach = _reach(world)
    xs, ys = info.cell_centres()
    for room in layout.rooms:
        assert (reach & room.contains(xs, ys)).any(), room.name


def test_every_doorway_joins_two_rooms_and_the_robot_fits_through_it(
    generated_world: World,
) -> None:
    world = generated_world
    layout = _layout(world)
    assert len(layout.doorways) >= len(layout.rooms) - 1
    info, reach = _reach(world)
    sim = Simulator(world=world)
    step = WALL_THICKNESS / 2 + 0.3
    for door in layout.doorways:
        assert door.width >= 0.85 - 1e-9
        x, y = door.centre
        r, c = info.world_to_cell(np.array([[x, y]]))[0]
        assert reach[r, c], door
        # The robot stands in the doorway with 5 cm to spare, an open leaf included ...
        assert not sim.pose_collides(x, y, margin=0.05), door
        # ... which has a room on either side.
        nx, ny = (0.0, 1.0) if door.along == "x" else (1.0, 0.0)
        a, b = (layout.rooms[i] for i in door.rooms)
        sides = [(x - nx * step, y - ny * step), (x + nx * step, y + ny * step)]
        assert {bool(a.contains(*p)) for p in sides} == {True, False}
        assert {bool(b.contains(*p)) for p in sides} == {True, False}


def test_world_layout_gives_the_walls_of_the_generated_world() -> None:
    for cat in CATEGORIES:
        assert list(world_layout(cat, 3).walls) == generate_world(cat, 3).walls


def test_splits_hold_corridor_suite_and_partition_layouts(all_worlds) -> None:
    kinds = {_layout(w).kind for w in _generated(all_worlds)}
    assert kinds == {"corridor", "suite", "partition"}
    assert any(r.use == "corridor" for w in _generated(all_worlds) for r in _layout(w).rooms)


def test_glass_walls_are_transparent_panes_between_posts_the_laser_sees(all_worlds) -> None:
    worlds = [w for w in _generated(all_worlds) if any("glass_wall" in p.name for p in w.walls)]
    assert len(worlds) >= 3
    for w in worlds:
        panes = [p for p in w.walls if p.name.startswith("glass_wall")]
        posts = [p for p in w.walls if p.name.startswith("glass_post")]
        for pane in panes:
            assert pane.transparent and not pane.laser_visible(ROBOT.laser.height)
            assert _collidable(pane)
            x0, y0, x1, y1 = pane.bbox()
            assert max(x1 - x0, y1 - y0) <= 1.2 + 1e-9
            # A post at either end: the laser sees the wall only there.
            assert sum(_gap(pane, p) < 1e-6 for p in posts) >= 2
        assert all(p.laser_visible(ROBOT.laser.height) for p in posts)


def test_open_doors_and_glass_doors_hang_in_their_doorways(all_worlds) -> None:
    counts = {"door": 0, "glass_door": 0}
    for w in _generated(all_worlds):
        doorways = _layout(w).doorways
        for item in w.items:
            if item.type not in counts:
                continue
            counts[item.type] += 1
            (leaf,) = [p for p in item.parts if p.name == "leaf"]
            assert leaf.transparent == (item.type == "glass_door")
            width = item.params["width"]
            near = [
                d
                for d in doorways
                if d.leaf == item.type
                and abs(d.width - 0.02 - width) < 1e-6
                and np.hypot(*np.subtract(d.centre, item.pose[:2])) <= 1.05 * width + 0.1
            ]
            assert near, (w.name, item.pose)
    assert counts["door"] >= 10 and counts["glass_door"] >= 5, counts


def test_a_table_against_a_wall_has_its_back_legs_within_a_centimetre_of_the_wall(
    all_worlds,
) -> None:
    tables = 0
    for w in _generated(all_worlds):
        for item in w.items:
            if item.type != "wall_table":
                continue
            x, y, th = item.pose
            legs = [p for p in item.parts if p.name.startswith("leg_")]

            def local_y(p: Part, x=x, y=y, th=th) -> float:
                cx, cy = p.centre
                return -np.sin(th) * (cx - x) + np.cos(th) * (cy - y)

            back = sorted(legs, key=local_y)[:2]
            for leg in back:
                assert min(_gap(leg, wall) for wall in w.walls) <= 0.01, (w.name, leg.name)
            tables += 1
    assert tables >= 10


def test_tables_and_desks_stand_in_rows_touching_their_neighbours(all_worlds) -> None:
    pairs, worlds = 0, set()
    for w in _generated(all_worlds):
        tops = [it for it in w.items if it.type in ("table", "dining_table", "desk", "leg_desk")]
        for i, a in enumerate(tops):
            for b in tops[i + 1 :]:
                # Within a centimetre: a's footprint grown by 1 cm overlaps b's.
                if convex_overlap(_footprint(a, 0.01), _footprint(b)):
                    pairs += 1
                    worlds.add(w.name)
    assert pairs >= 20 and len(worlds) >= 10, (pairs, len(worlds))


def test_corner_desks_and_showers_touch_both_walls_of_their_corner(all_worlds) -> None:
    placed = 0
    for w in _generated(all_worlds):
        for item in w.items:
            if item.type not in ("corner_desk", "shower"):
                continue
            (room,) = [r for r in _layout(w).rooms if r.contains(*item.pose[:2])]
            pts = np.concatenate([p.vertices() for p in item.parts])
            (x0, y0), (x1, y1) = pts.min(0), pts.max(0)
            assert min(x0 - room.x0, room.x1 - x1) <= 0.01, (w.name, item.type)
            assert min(y0 - room.y0, room.y1 - y1) <= 0.01, (w.name, item.type)
            placed += 1
    assert placed >= 5


def test_nightstands_stand_beside_their_bed_within_5_cm(all_worlds) -> None:
    stands = 0
    for w in _generated(all_worlds):
        beds = [_footprint(it) for it in w.items if it.type in ("bed", "low_bed")]
        for item in w.items:
            if item.type == "nightstand":
                assert min(_gap(_footprint(item), b) for b in beds) <= 0.05, w.name
                stands += 1
    assert stands >= 10


def test_every_catalogue_type_stands_in_some_split_world(all_worlds) -> None:
    used = {it.type for w in _generated(all_worlds) for it in w.items}
    assert used == set(CATALOGUE)


def test_a_low_platform_in_a_world_stops_the_robot_but_the_laser_never_sees_it(
    all_worlds,
) -> None:
    lows = [
        (w, it)
        for w in _generated(all_worlds)
        for it in w.items
        if it.type in ("low_platform", "ottoman", "low_bed")
    ]
    assert len(lows) >= 5
    for world, item in lows[:5]:
        sim = Simulator(world=world)
        for p in item.parts:
            assert p in sim.collidable_parts and p not in sim.visible_parts
        assert sim.pose_collides(*item.pose[:2])  # standing on it is a collision
        # A laser at its centre sees nothing nearer than the item's own edge: it looks over it.
        laser = Laser(spec=LaserSpec(noise_std=0.0), rng=np.random.default_rng(0))
        ranges = laser.exact_ranges(sim, (*item.pose[:2], 0.0))
        inner = (
            min(
                item.params.get("width", 2 * item.params.get("radius", 0.0)),
                item.params.get("depth", item.params.get("length", 1e9)),
                2 * item.params.get("radius", 1e9),
            )
            / 2
        )
        assert ranges.min() >= inner - 1e-6, (world.name, item.type)


def test_every_split_world_is_at_most_94_square_metres_so_mapping_it_takes_seconds(
    all_worlds,
) -> None:
    # explore_world's cost grows with the reachable area (one scan per 0.5 m lattice point).
    for w in _generated(all_worlds):
        assert w.width * w.height <= 94.0, w.name


# -- the Fig. 1 office ------------------------------------------------------------------------


def test_fig1_office_has_a_row_of_tables_whose_tops_block_the_straight_line_unseen() -> None:
    w = fig1_office()
    assert sum(it.type == "table" for it in w.items) >= 3
    (x0, y), (x1, _) = (1.5, 3.2), (7.5, 3.2)
    segment = box("segment", (x0 + x1) / 2, y, x1 - x0, 1e-3, 0.0, 1.0)
    tops = [p for it in w.items if it.type == "table" for p in it.parts if p.name == "top"]
    assert any(convex_overlap(segment, top) for top in tops)
    visible = [p for p in w.parts() if p.laser_visible(ROBOT.laser.height)]
    assert not [p.name for p in visible if convex_overlap(segment, p)]
    # The laser agrees: a beam along the line from the start sees past the goal.
    laser = Laser(spec=LaserSpec(noise_std=0.0), rng=np.random.default_rng(0))
    ranges = laser.exact_ranges(Simulator(world=w), (x0, y, 0.0))
    assert ranges[np.argmin(np.abs(laser.angles))] > x1 - x0


def test_fig1_office_world_file_is_pinned(tmp_path: Path) -> None:
    generate_world("fig1_office", 0).save(tmp_path / "world.json")
    assert hashlib.sha256((tmp_path / "world.json").read_bytes()).hexdigest() == FIG1_SHA256


def test_fig1_office_is_the_same_every_time() -> None:
    assert fig1_office().to_dict() == generate_world("fig1_office", 0).to_dict()

"""Furniture catalogue: the types exist, show the laser what real ones show, have real sizes."""

from __future__ import annotations

import numpy as np
import pytest

from sims.furniture import CATALOGUE, Built, build
from sims.geometry import Part
from sims.robot import RobotSpec
from sims.worlds import CATEGORIES

ROBOT = RobotSpec()
LASER_H = ROBOT.laser.height
SEEDS = range(40)

MUST_HAVE = (
    "table", "pedestal_table", "chair", "office_chair", "desk", "coffee_table", "sofa", "bed",
    "wardrobe", "shelf", "kitchen_counter", "bar_stool", "sink", "glass_partition",
    "wall_table", "console", "bench", "side_table", "stool", "low_platform", "ottoman",
    "low_bed", "open_rack", "kitchen_island", "counter", "wall_cabinet", "corner_desk",
    "high_table", "leg_desk", "shower", "door", "glass_door",
)  # fmt: skip
#: Everything one sits at or puts things on: together they span 0.4 to 2.4 m.
TABLES_AND_DESKS = (
    "table", "dining_table", "pedestal_table", "side_table", "wall_table", "console",
    "coffee_table", "desk", "leg_desk", "corner_desk", "high_table",
)  # fmt: skip

#: Realistic (width, depth, overall height) ranges in metres per type, wide enough for any
#: real product, narrow enough to catch a unit or sign slip.
SIZES: dict[str, tuple[tuple[float, float], tuple[float, float], tuple[float, float]]] = {
    "table": ((0.6, 2.4), (0.6, 1.0), (0.70, 0.80)),
    "dining_table": ((0.7, 1.3), (0.7, 1.3), (0.70, 0.80)),
    "pedestal_table": ((0.6, 1.1), (0.6, 1.1), (0.70, 0.80)),
    "chair": ((0.38, 0.55), (0.38, 0.55), (0.75, 1.0)),
    "office_chair": ((0.55, 0.75), (0.55, 0.75), (0.9, 1.2)),
    "desk": ((1.0, 1.8), (0.5, 0.9), (0.70, 0.80)),
    "coffee_table": ((0.8, 1.4), (0.4, 0.8), (0.33, 0.50)),
    "sofa": ((1.4, 2.5), (0.8, 1.0), (0.7, 1.0)),
    "armchair": ((0.65, 1.0), (0.65, 1.0), (0.75, 1.1)),
    "bed": ((0.85, 2.0), (1.9, 2.2), (0.8, 1.3)),
    "nightstand": ((0.35, 0.6), (0.3, 0.5), (0.45, 0.7)),
    "wardrobe": ((0.6, 2.2), (0.5, 0.7), (1.7, 2.3)),
    "shelf": ((0.6, 1.8), (0.25, 0.5), (1.2, 2.2)),
    "kitchen_counter": ((1.0, 3.0), (0.55, 0.7), (0.85, 0.95)),
    "bar_stool": ((0.3, 0.5), (0.3, 0.5), (0.6, 0.85)),
    "sink": ((0.4, 0.7), (0.3, 0.55), (0.75, 0.95)),
    "toilet": ((0.33, 0.45), (0.55, 0.75), (0.7, 0.9)),
    "bathtub": ((1.4, 1.9), (0.65, 0.85), (0.5, 0.65)),
    "glass_partition": ((0.8, 2.0), (0.005, 0.05), (1.8, 2.5)),
    "sideboard": ((0.9, 2.0), (0.35, 0.55), (0.5, 0.9)),
    "fridge": ((0.55, 0.8), (0.55, 0.75), (1.5, 2.0)),
    "wall_table": ((0.6, 2.4), (0.4, 0.5), (0.70, 0.80)),
    "console": ((0.7, 1.7), (0.25, 0.4), (0.74, 0.9)),
    "bench": ((0.9, 2.1), (0.28, 0.5), (0.4, 0.5)),
    "side_table": ((0.38, 0.62), (0.3, 0.62), (0.4, 0.7)),
    "stool": ((0.28, 0.42), (0.28, 0.42), (0.43, 0.7)),
    "low_platform": ((0.5, 2.2), (0.4, 1.6), (0.05, 0.29)),
    "ottoman": ((0.35, 0.75), (0.35, 0.75), (0.1, 0.29)),
    "low_bed": ((0.85, 2.0), (1.9, 2.2), (0.15, 0.29)),
    "open_rack": ((0.5, 1.5), (0.25, 0.5), (0.75, 2.0)),
    "kitchen_island": ((1.0, 2.5), (0.85, 1.3), (0.85, 0.95)),
    "counter": ((1.0, 2.5), (0.6, 1.05), (0.95, 1.1)),
    "wall_cabinet": ((0.35, 1.3), (0.15, 0.45), (0.65, 1.15)),
    "corner_desk": ((1.1, 1.9), (0.9, 1.7), (0.70, 0.80)),
    "high_table": ((0.55, 0.85), (0.55, 0.85), (0.95, 1.1)),
    "leg_desk": ((0.7, 1.9), (0.55, 0.85), (0.70, 0.80)),
    "shower": ((0.75, 1.05), (0.75, 1.05), (1.8, 2.2)),
    "door": ((0.75, 1.3), (0.02, 0.06), (1.9, 2.1)),
    "glass_door": ((0.75, 1.3), (0.01, 0.05), (1.9, 2.2)),
}


def _instances(type_name: str) -> list[Built]:
    return [build(type_name, np.random.default_rng(s)) for s in SEEDS]


def _named(built: Built, prefix: str) -> list[Part]:
    parts = [p for p in built.parts if p.name.startswith(prefix)]
    assert parts, f"no part named {prefix}* in {[p.name for p in built.parts]}"
    return parts


def _visible(p: Part) -> bool:
    return p.laser_visible(LASER_H)


def _collidable(p: Part) -> bool:
    return p.robot_collidable(ROBOT.body_z_min, ROBOT.body_z_max)


def _width(p: Part) -> float:
    x0, _, x1, _ = p.bbox()
    return x1 - x0


def _depth(p: Part) -> float:
    _, y0, _, y1 = p.bbox()
    return y1 - y0


def test_catalogue_has_at_least_15_types_covering_every_room_category() -> None:
    assert len(CATALOGUE) >= 15
    covered = {c for t in CATALOGUE.values() for c in t.categories}
    assert covered == set(CATEGORIES)
    for cat in CATEGORIES:
        assert sum(cat in t.categories for t in CATALOGUE.values()) >= 3, cat


@pytest.mark.parametrize("type_name", MUST_HAVE)
def test_required_furniture_type_is_in_the_catalogue(type_name: str) -> None:
    assert type_name in CATALOGUE
    assert CATALOGUE[type_name].name == type_name


def test_unknown_type_is_a_key_error_listing_the_known_ones() -> None:
    with pytest.raises(KeyError, match="unknown furniture type 'throne'.*table"):
        build("throne", np.random.default_rng(0))


def test_table_legs_are_seen_and_its_top_is_unseen_but_hit() -> None:
    for b in _instances("table"):
        assert all(_visible(p) for p in _named(b, "leg"))
        (top,) = _named(b, "top")
        assert not _visible(top) and _collidable(top)
        assert len(_named(b, "leg")) == 4


def test_pedestal_table_shows_only_its_column() -> None:
    for b in _instances("pedestal_table"):
        assert [p.name for p in b.parts if _visible(p)] == ["column"]
        (top,) = _named(b, "top")
        assert _collidable(top) and top.radius > 5 * _named(b, "column")[0].radius


def test_chair_legs_are_seen_and_seat_and_back_are_unseen_but_hit() -> None:
    for b in _instances("chair"):
        assert all(_visible(p) for p in _named(b, "leg"))
        for p in _named(b, "seat") + _named(b, "back"):
            assert not _visible(p) and _collidable(p)


def test_office_chair_base_is_below_the_laser_and_seat_above_but_both_are_hit() -> None:
    for b in _instances("office_chair"):
        arms = _named(b, "base_arm")
        assert len(arms) == 5
        for p in arms + _named(b, "caster"):
            assert not _visible(p) and _collidable(p) and p.z_max < LASER_H
        (seat,) = _named(b, "seat")
        assert seat.z_min > LASER_H and _collidable(seat)
        assert all(_visible(p) for p in _named(b, "column"))


def test_desk_shows_its_side_panels_and_hides_its_top() -> None:
    for b in _instances("desk"):
        assert all(_visible(p) for p in _named(b, "panel"))
        (top,) = _named(b, "top")
        assert not _visible(top) and _collidable(top)


def test_coffee_table_top_sits_just_above_the_laser() -> None:
    for b in _instances("coffee_table"):
        (top,) = _named(b, "top")
        assert LASER_H < top.z_min < 0.5 and _collidable(top)
        assert all(_visible(p) for p in _named(b, "leg"))


@pytest.mark.parametrize("type_name", ["sink"])
def test_wall_hung_sink_is_hit_but_never_seen(type_name: str) -> None:
    for b in _instances(type_name):
        assert not any(_visible(p) for p in b.parts)
        assert any(_collidable(p) for p in b.parts)


def test_glass_partition_is_transparent_full_height_and_hit() -> None:
    for b in _instances("glass_partition"):
        for p in b.parts:
            assert p.transparent and not _visible(p) and _collidable(p)
            assert p.z_min <= LASER_H <= p.z_max  # the laser plane cuts it, and still misses it


def test_shelf_overhangs_its_plinth() -> None:
    for b in _instances("shelf"):
        (plinth,) = _named(b, "plinth")
        (shelves,) = _named(b, "shelves")
        assert _visible(plinth) and not _visible(shelves) and _collidable(shelves)
        assert _width(shelves) > _width(plinth)
        # Flush at the back (against the wall), overhanging at the front.
        assert shelves.bbox()[1] == pytest.approx(plinth.bbox()[1])
        assert shelves.bbox()[3] >= plinth.bbox()[3] + 0.05


def test_kitchen_counter_worktop_is_deeper_than_its_cabinets() -> None:
    for b in _instances("kitchen_counter"):
        (cab,) = _named(b, "cabinets")
        (top,) = _named(b, "worktop")
        (kick,) = _named(b, "toe_kick")
        assert _visible(cab) and not _visible(top) and _collidable(top)
        assert _depth(top) > _depth(cab) > _depth(kick)
        assert top.bbox()[3] > cab.bbox()[3] > kick.bbox()[3]  # front edges step back


def test_bar_stool_shows_only_a_thin_column() -> None:
    for b in _instances("bar_stool"):
        assert [p.name for p in b.parts if _visible(p)] == ["column"]
        assert _named(b, "column")[0].radius <= 0.04
        assert all(_collidable(p) for p in b.parts)


@pytest.mark.parametrize("type_name", ["sofa", "bed", "wardrobe", "armchair", "fridge", "bathtub"])
def test_solid_furniture_is_seen_whole(type_name: str) -> None:
    for b in _instances(type_name):
        for p in b.parts:
            assert _visible(p) and _collidable(p), (type_name, p.name)


@pytest.mark.parametrize("type_name", sorted(SIZES))
def test_sizes_are_realistic_over_many_seeds(type_name: str) -> None:
    (w0, w1), (d0, d1), (h0, h1) = SIZES[type_name]
    for b in _instances(type_name):
        height = max(p.z_max for p in b.parts)
        assert w0 <= b.width <= w1 and d0 <= b.depth <= d1 and h0 <= height <= h1, (
            type_name, b.width, b.depth, height,
        )  # fmt: skip
        for p in b.parts:
            assert 0.0 <= p.z_min < p.z_max


def test_every_catalogue_type_has_a_realistic_size_range() -> None:
    assert set(SIZES) == set(CATALOGUE)


@pytest.mark.parametrize("type_name", sorted(CATALOGUE))
def test_parts_lie_inside_the_items_footprint(type_name: str) -> None:
    for b in _instances(type_name):
        for p in b.parts:
            x0, y0, x1, y1 = p.bbox()
            tol = 1e-9
            assert -b.width / 2 - tol <= x0 and x1 <= b.width / 2 + tol, (type_name, p.name)
            assert -b.depth / 2 - tol <= y0 and y1 <= b.depth / 2 + tol, (type_name, p.name)


@pytest.mark.parametrize("type_name", sorted(CATALOGUE))
def test_polygons_are_convex_and_counter_clockwise(type_name: str) -> None:
    for b in _instances(type_name):
        for p in b.parts:
            if p.kind == "circle":
                assert len(p.points) == 1 and p.radius > 0
                continue
            pts = np.asarray(p.points)
            assert len(pts) >= 3
            e = np.roll(pts, -1, axis=0) - pts
            cross = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
            assert np.all(cross > 0), (type_name, p.name)


@pytest.mark.parametrize("type_name", sorted(CATALOGUE))
def test_same_generator_state_builds_the_same_item(type_name: str) -> None:
    a = build(type_name, np.random.default_rng(7))
    b = build(type_name, np.random.default_rng(7))
    assert a == b


# -- the types that make the worlds like real buildings ---------------------------------------


def _local_y(p: Part) -> float:
    return p.centre[1]


def test_tables_and_desks_span_0_4_to_2_4_metres_across_the_catalogue() -> None:
    widths = [b.width for t in TABLES_AND_DESKS for b in _instances(t)]
    assert min(widths) <= 0.45 and max(widths) >= 2.3
    assert min(widths) >= 0.4 - 1e-9 and max(widths) <= 2.4 + 1e-9


def test_wall_table_is_shallow_and_its_back_legs_are_flush_with_its_back_edge() -> None:
    for b in _instances("wall_table"):
        assert 0.4 <= b.depth <= 0.5
        legs = sorted(_named(b, "leg"), key=_local_y)
        assert len(legs) == 4 and all(_visible(p) for p in legs)
        for leg in legs[:2]:  # against a wall these merge with it in the map
            assert leg.bbox()[1] == pytest.approx(-b.depth / 2, abs=1e-9)
        for leg in legs[2:]:
            assert leg.bbox()[3] < b.depth / 2 - 0.01
        (top,) = _named(b, "top")
        assert not _visible(top) and _collidable(top)


def test_console_is_a_narrow_wall_table_on_thin_legs() -> None:
    legs_seen = set()
    for b in _instances("console"):
        assert b.depth <= 0.4
        legs = _named(b, "leg")
        legs_seen.add(len(legs))
        for leg in legs:
            assert _visible(leg) and leg.radius <= 0.02
        if len(legs) == 2:  # no back legs: a rail on the wall, above the laser, carries it
            (rail,) = _named(b, "rail")
            assert not _visible(rail) and _collidable(rail)
            assert rail.bbox()[1] == pytest.approx(-b.depth / 2)
        (top,) = _named(b, "top")
        assert not _visible(top) and _collidable(top)
    assert legs_seen == {2, 4}


def test_bench_seat_is_unseen_over_supports_the_laser_sees() -> None:
    kinds = set()
    for b in _instances("bench"):
        (seat,) = _named(b, "seat")
        assert not _visible(seat) and _collidable(seat) and LASER_H < seat.z_min < 0.5
        supports = [p for p in b.parts if p.name.startswith(("leg", "panel"))]
        assert supports and all(_visible(p) for p in supports)
        kinds.add(supports[0].name.split("_")[0])
        for p in b.parts:
            if p.name == "shoe_shelf":  # some have one, below the laser
                assert p.z_max < LASER_H and _collidable(p)
    assert kinds == {"leg", "panel"}


def test_stool_shows_only_thin_legs_and_hides_its_seat_and_footrest() -> None:
    for b in _instances("stool"):
        visible = [p for p in b.parts if _visible(p)]
        assert visible and all(p.name.startswith("leg") and p.radius <= 0.015 for p in visible)
        for p in b.parts:
            assert _collidable(p)
            if p.name.startswith("footrest"):
                assert p.z_max < LASER_H


@pytest.mark.parametrize("type_name", ["low_platform", "ottoman", "low_bed"])
def test_low_furniture_is_hit_but_lies_entirely_below_the_laser(type_name: str) -> None:
    for b in _instances(type_name):
        for p in b.parts:
            assert p.z_max < LASER_H and not _visible(p) and _collidable(p), p.name


def test_open_rack_has_a_gap_at_laser_height_where_only_thin_posts_stand() -> None:
    for b in _instances("open_rack"):
        visible = [p for p in b.parts if _visible(p)]
        assert [p.name for p in visible] == [f"post_{i}" for i in range(4)]
        assert all(_width(p) <= 0.03 for p in visible)
        boards = _named(b, "board")
        below = [p for p in boards if p.z_max < LASER_H]
        above = [p for p in boards if p.z_min > LASER_H]
        assert len(below) == 1 and above and len(below) + len(above) == len(boards)
        # The robot hits the bottom shelf and the first one over the laser plane.
        assert _collidable(below[0]) and _collidable(min(above, key=lambda p: p.z_min))


def test_kitchen_island_worktop_overhangs_the_bar_side_over_cabinets_it_sees() -> None:
    for b in _instances("kitchen_island"):
        (cab,) = _named(b, "cabinets")
        (top,) = _named(b, "worktop")
        assert _visible(cab) and not _visible(top) and _collidable(top)
        assert top.bbox()[3] - cab.bbox()[3] >= 0.25  # knee space at the front
        assert cab.bbox()[1] - top.bbox()[1] <= 0.05


def test_counter_top_overhangs_its_body_at_the_front_just_below_the_robots_top() -> None:
    for b in _instances("counter"):
        (body,) = _named(b, "body")
        (top,) = _named(b, "top")
        assert _visible(body) and not _visible(top) and _collidable(top)
        assert top.z_max <= ROBOT.body_z_max
        assert top.bbox()[3] - body.bbox()[3] >= 0.2


def test_wall_cabinet_is_hit_but_never_seen() -> None:
    for b in _instances("wall_cabinet"):
        (body,) = b.parts
        assert not _visible(body) and _collidable(body) and body.z_min > LASER_H


def test_corner_desk_is_an_l_of_unseen_tops_on_supports_the_laser_sees() -> None:
    sides = set()
    for b in _instances("corner_desk"):
        (main,) = _named(b, "top_main")
        (ret,) = _named(b, "top_return")
        for top in (main, ret):
            assert not _visible(top) and _collidable(top)
        assert _width(main) == pytest.approx(b.width)
        # The return runs along one side from the main top to the front of the footprint.
        side = b.params["return_side"]
        sides.add(side)
        assert (ret.bbox()[0] if side < 0 else ret.bbox()[2]) == pytest.approx(side * b.width / 2)
        assert ret.bbox()[1] == pytest.approx(main.bbox()[3])
        assert ret.bbox()[3] == pytest.approx(b.depth / 2)
        supports = [p for p in b.parts if _visible(p)]
        assert {p.name for p in supports} == {"panel_end", "panel_return", "leg_corner"}
    assert sides == {-1.0, 1.0}


def test_high_table_top_sits_above_the_laser_on_one_column() -> None:
    for b in _instances("high_table"):
        assert [p.name for p in b.parts if _visible(p)] == ["column"]
        (top,) = _named(b, "top")
        assert top.z_min > 0.9 and _collidable(top)


def test_leg_desk_shows_four_thin_legs_and_hides_its_top_and_modesty_panel() -> None:
    for b in _instances("leg_desk"):
        assert [p.name for p in b.parts if _visible(p)] == [f"leg_{i}" for i in range(4)]
        assert all(_width(p) <= 0.06 for p in _named(b, "leg"))
        for p in _named(b, "top") + _named(b, "modesty_panel"):
            assert not _visible(p) and _collidable(p)


def test_shower_tray_is_below_the_laser_and_its_screen_is_glass() -> None:
    for b in _instances("shower"):
        (tray,) = _named(b, "tray")
        (screen,) = _named(b, "screen")
        assert tray.z_max < LASER_H and _collidable(tray)
        assert screen.transparent and _collidable(screen) and not _visible(screen)
        # The screen starts at the side that goes against a wall and leaves an entrance.
        x0, _, x1, _ = screen.bbox()
        side = b.params["screen_side"]
        assert (x0 if side < 0 else x1) == pytest.approx(side * b.width / 2)
        assert x1 - x0 < 0.75 * b.width


def test_door_leaf_is_seen_whole_and_a_glass_door_only_by_its_frame() -> None:
    for b in _instances("door"):
        assert all(_visible(p) and _collidable(p) for p in b.parts)
    framed = set()
    for b in _instances("glass_door"):
        (leaf,) = _named(b, "leaf")
        assert leaf.transparent and _collidable(leaf)
        visible = [p.name for p in b.parts if _visible(p)]
        framed.add(bool(visible))
        assert visible in ([], ["stile_0", "stile_1"])
    assert framed == {True, False}


@pytest.mark.parametrize("type_name", ["door", "glass_door"])
def test_door_leaves_are_built_to_the_doorways_width(type_name: str) -> None:
    b = CATALOGUE[type_name].build(np.random.default_rng(0), width=0.93)
    assert b.width == pytest.approx(0.93)
    assert max(p.bbox()[2] for p in b.parts) == pytest.approx(0.93 / 2)

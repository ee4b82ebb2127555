"""Teleport-and-drive labelling: exact drives against the physics, and the examples they give."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from sims.driving import CollectionParams, StraightDriver, collect_world, distance_at
from sims.geometry import box, cylinder, transform
from sims.physics import Simulator
from sims.robot import RobotSpec
from sims.world import Item, World
from sims.worlds import generate_world

R = RobotSpec().radius
V, A = RobotSpec().max_v, RobotSpec().max_acc


def _room(items: list[Item], w: float = 6.0, h: float = 4.0) -> World:
    walls = [
        box("wall_s", w / 2, -0.05, w + 0.2, 0.1, 0.0, 2.5),
        box("wall_n", w / 2, h + 0.05, w + 0.2, 0.1, 0.0, 2.5),
        box("wall_w", -0.05, h / 2, 0.1, h, 0.0, 2.5),
        box("wall_e", w + 0.05, h / 2, 0.1, h, 0.0, 2.5),
    ]
    return World("room", "office", 0, w, h, walls, items, (1.0, 2.0))


def _table(x: float, y: float) -> Item:
    legs = [
        cylinder(f"leg{i}", sx * 0.55, sy * 0.35, 0.02, 0.0, 0.72)
        for i, (sx, sy) in enumerate([(-1, -1), (1, -1), (1, 1), (-1, 1)])
    ]
    parts = [*legs, box("top", 0, 0, 1.2, 0.8, 0.72, 0.75)]
    return Item("table", (x, y, 0.0), [transform(p, x, y, 0.0) for p in parts])


def _physics_bump(sim: Simulator, x: float, y: float, theta: float):
    sim.set_pose(x, y, theta)
    for _ in range(400):
        events = sim.step(V, 0.0, 0.1)
        if events:
            return events[0]
    raise AssertionError("the simulated robot never bumped")


@pytest.fixture(scope="module")
def office() -> World:
    return generate_world("office", 0)


def test_swept_circle_cast_matches_the_physics_bump_within_a_centimetre(office):
    sim = Simulator(world=office)
    driver = StraightDriver(sim)
    rng = np.random.default_rng(7)
    x0, y0 = office.free_point
    checked = 0
    while checked < 6:
        x, y = x0 + rng.uniform(-1.0, 1.0), y0 + rng.uniform(-1.0, 1.0)
        theta = float(rng.uniform(-math.pi, math.pi))
        if sim.pose_collides(x, y, margin=0.01):
            continue
        contact = driver.cast(x, y, theta, 10.0)
        bump = _physics_bump(sim, x, y, theta)
        assert math.dist(contact.point, bump.point) < 0.01
        assert np.dot(contact.direction, bump.direction) > 0.99
        assert contact.part == bump.part
        checked += 1


def test_drive_profile_matches_the_simulated_robot_every_second(office):
    sim = Simulator(world=office)
    x, y = office.free_point
    theta = 1.0
    clear = StraightDriver(sim).cast(x, y, theta, 10.0).distance
    sim.set_pose(x, y, theta)
    for k in range(1, 20):
        if distance_at(k + 0.5, V, A) > clear:
            break
        sim.step(V, 0.0, 1.0)
        px, py, _ = sim.pose
        assert abs(math.hypot(px - x, py - y) - distance_at(k, V, A)) < 0.01


def test_cast_hits_the_invisible_table_top_between_the_legs():
    driver = StraightDriver(Simulator(world=_room([_table(4.0, 2.0)])))
    contact = driver.cast(1.0, 2.0, 0.0, 10.0)
    assert contact.part == "top"
    assert contact.point[0] == pytest.approx(3.4, abs=1e-6)
    assert contact.direction == pytest.approx((1.0, 0.0), abs=1e-9)


def test_cast_finds_nothing_beyond_its_reach():
    driver = StraightDriver(Simulator(world=_room([])))
    assert driver.cast(1.0, 2.0, 0.0, 1.0) is None


def test_collect_world_gives_exactly_the_requested_number_of_examples():
    ex = collect_world(_room([_table(4.0, 2.0)]), 333, np.random.default_rng(0))
    assert ex.poses.shape == (333, 3) and ex.labels.shape == (333,)
    assert set(np.unique(ex.labels)) == {0, 1}


def test_collision_examples_touch_an_obstacle_and_face_into_it():
    world = _room([_table(4.0, 2.0)])
    sim = Simulator(world=world)
    ex = collect_world(world, 400, np.random.default_rng(1))
    for x, y, theta in ex.poses[ex.labels == 1]:
        cx, cy = x - R * math.cos(theta), y - R * math.sin(theta)  # robot centre at impact
        assert sim.pose_collides(cx, cy, margin=0.002)
        assert not sim.pose_collides(cx, cy, margin=-0.002)


def test_free_examples_are_front_point_and_footprint_point_of_a_clear_pose():
    world = _room([_table(4.0, 2.0)])
    sim = Simulator(world=world)
    ex = collect_world(world, 600, np.random.default_rng(2))
    checked = 0
    i = 0
    while i < len(ex.labels) - 1:
        if ex.labels[i] == 0:
            (fx, fy, th), (px, py, th2) = ex.poses[i], ex.poses[i + 1]
            cx, cy = fx - R * math.cos(th), fy - R * math.sin(th)
            assert th2 == th
            assert math.hypot(px - cx, py - cy) <= R + 1e-9
            assert not sim.pose_collides(cx, cy)
            checked += 1
            i += 2
        else:
            i += 1
    assert checked > 20


def test_free_examples_of_one_drive_are_half_a_metre_apart():
    ex = collect_world(_room([], w=10.0, h=8.0), 300, np.random.default_rng(3))
    fronts, i = [], 0
    while i < len(ex.labels) - 1:  # a drive: (front, footprint) pairs, then its bump
        if ex.labels[i] == 0:
            fronts.append(i)
            i += 2
        else:
            i += 1
    steps = [
        math.dist(ex.poses[a, :2], ex.poses[b, :2])
        for a, b in itertools.pairwise(fronts)
        if b == a + 2  # consecutive seconds of the same drive
    ]
    assert len(steps) > 10
    assert np.allclose(steps, V * 1.0, atol=1e-9)


def test_a_drive_without_a_bump_ends_at_the_time_cap():
    params = CollectionParams(time_cap=2.0)
    ex = collect_world(_room([], w=10.0, h=8.0), 200, np.random.default_rng(4), params)
    assert ex.timeouts > 0
    assert ex.driving_time <= ex.drives * 2.0 + 1e-9
    # Every drive bumps once unless capped (the last drive may be cut before its bump).
    bumps = np.count_nonzero(ex.labels == 1)
    assert ex.drives - ex.timeouts - 1 <= bumps <= ex.drives - ex.timeouts


def test_collect_world_is_reproducible_for_a_seed_and_varies_between_seeds():
    world = _room([_table(4.0, 2.0)])
    a = collect_world(world, 100, np.random.default_rng(5))
    b = collect_world(world, 100, np.random.default_rng(5))
    c = collect_world(world, 100, np.random.default_rng(6))
    assert np.array_equal(a.poses, b.poses) and np.array_equal(a.labels, b.labels)
    assert not np.array_equal(a.poses, c.poses)


def _approach_and_bump(ex):
    """(approach examples, their bump) per bump: the free examples just before it that share
    its orientation exactly."""
    out = []
    for i in np.flatnonzero(ex.labels == 1):
        j = i - 1
        before = []
        while j >= 0 and ex.labels[j] == 0 and ex.poses[j, 2] == ex.poses[i, 2]:
            before.append(ex.poses[j])
            j -= 1
        out.append((np.array(before).reshape(-1, 3), ex.poses[i]))
    return out


def test_approach_examples_are_the_impact_point_moments_before_the_bump_and_clear():
    world = _room([_table(4.0, 2.0)])
    sim = Simulator(world=world)
    driver = StraightDriver(sim)
    params = CollectionParams(approach_free=2, approach_range=(0.03, 0.2))
    ex = collect_world(world, 800, np.random.default_rng(4), params)
    pairs = _approach_and_bump(ex)
    assert sum(len(b) for b, _ in pairs) > len(pairs)  # most bumps bring two
    for before, bump in pairs:
        assert len(before) <= 2
        for x, y, _ in before:
            d = math.hypot(x - bump[0], y - bump[1])
            assert 0.03 - 1e-9 <= d <= 0.2 + 1e-9
            assert driver.clearance(x, y, 0.5) > 0.0  # not touching anything yet


def test_grazing_examples_lie_on_the_shell_facing_out_and_keep_their_clearance():
    world = _room([_table(4.0, 2.0)])
    driver = StraightDriver(Simulator(world=world))
    params = CollectionParams(shell_free=3, shell_clearance=0.02)
    paper = collect_world(world, 600, np.random.default_rng(5))
    ex = collect_world(world, 600, np.random.default_rng(5), params)
    assert (ex.labels == 0).mean() > (paper.labels == 0).mean()  # more free examples
    grazing = 0
    for x, y, _ in ex.poses[ex.labels == 0]:
        if driver.clearance(x, y, 0.3) < 0.3:  # near something: must still be clear
            assert driver.clearance(x, y, 0.3) >= 0.02 - 1e-9
            grazing += 1
    assert grazing > 0


def test_without_the_extra_examples_the_labels_are_the_paper_s():
    world = _room([_table(4.0, 2.0)])
    a = collect_world(world, 300, np.random.default_rng(6))
    b = collect_world(
        world, 300, np.random.default_rng(6), CollectionParams(approach_free=0, shell_free=0)
    )
    np.testing.assert_array_equal(a.poses, b.poses)
    np.testing.assert_array_equal(a.labels, b.labels)


@pytest.mark.parametrize(
    ("key", "value"),
    [
        ("approach_free", -1),
        ("shell_free", 1.5),
        ("approach_range", (0.3, 0.1)),
        ("shell_clearance", -1),
    ],
)
def test_extra_example_settings_out_of_range_are_refused_by_name(key, value):
    from navstack.errors import ConfigError

    with pytest.raises(ConfigError, match=key):
        CollectionParams(**{key: value})

"""Physics: static parts by height, a robot stopped by contacts, bumps reported once."""

from __future__ import annotations

import math

import pymunk
import pytest
from world_helpers import place, room_walls, table

from navstack.errors import ConfigError
from sims.geometry import box, cylinder
from sims.physics import (
    LASER_VISIBLE,
    ROBOT_COLLIDABLE,
    BumpEvent,
    Simulator,
)
from sims.robot import RobotSpec
from sims.world import Item, World

W, H = 6.0, 4.0
R = RobotSpec().radius


def _world(items: list[Item]) -> World:
    return World("test", "office", 0, W, H, room_walls(W, H), items, (1.0, 2.0))


@pytest.fixture
def table_room() -> Simulator:
    return Simulator(world=_world([table(4.0, 2.0)]))


@pytest.fixture
def empty_room() -> Simulator:
    return Simulator(world=_world([]))


def _drive(sim: Simulator, v: float, omega: float, seconds: float) -> list[BumpEvent]:
    events: list[BumpEvent] = []
    for _ in range(round(seconds / 0.1)):
        events += sim.step(v, omega, 0.1)
    return events


def _filters(sim: Simulator) -> dict[str, int]:
    out = {}
    for shape in sim.space.shapes:
        if shape.body.body_type == pymunk.Body.STATIC:
            out[sim._part_of[shape].name] = shape.filter.categories
    return out


def test_parts_get_laser_and_collision_categories_from_their_height_range() -> None:
    glass = box("glass", 1.0, 1.0, 1.0, 0.02, 0.0, 2.0, transparent=True)
    lamp = box("lamp", 3.0, 3.0, 0.3, 0.3, 1.8, 2.0)  # above the body: neither
    sim = Simulator(world=_world([table(4.0, 2.0), place("misc", (0, 0, 0), [glass, lamp])]))
    cats = _filters(sim)
    assert cats["table/top"] == ROBOT_COLLIDABLE
    assert cats["table/leg0"] == ROBOT_COLLIDABLE | LASER_VISIBLE
    assert cats["glass"] == ROBOT_COLLIDABLE
    assert cats["wall_e"] == ROBOT_COLLIDABLE | LASER_VISIBLE
    assert "lamp" not in cats


def test_table_top_stops_the_robot_driven_between_the_legs_with_a_bump_into_the_top(
    table_room: Simulator,
) -> None:
    table_room.set_pose(2.0, 2.0, 0.0)
    events = _drive(table_room, 0.5, 0.0, 6.0)
    x, y, _ = table_room.pose
    assert 3.4 - R - 0.01 < x <= 3.4 - R + 0.005  # top edge at x = 3.4
    assert abs(y - 2.0) < 1e-6
    assert [e.part for e in events] == ["table/top"]
    (bump,) = events
    assert bump.direction == pytest.approx((1.0, 0.0), abs=1e-6)
    assert bump.point == pytest.approx((3.4, 2.0), abs=0.01)
    assert math.hypot(bump.point[0] - bump.pose[0], bump.point[1] - bump.pose[1]) == (
        pytest.approx(R)
    )
    assert 0.0 < bump.time <= table_room.time


@pytest.mark.parametrize("leg_radius", [0.01, 0.02])
def test_robot_at_max_speed_never_passes_through_a_thin_leg(leg_radius: float) -> None:
    leg = cylinder("leg", 3.0, 2.0, leg_radius, 0.0, 0.72)
    sim = Simulator(world=_world([place("stool", (0, 0, 0), [leg])]))
    sim.set_pose(1.0, 2.0, 0.0)
    closest = math.inf
    events: list[BumpEvent] = []
    for _ in range(600):
        events += sim.step(0.5, 0.0, 0.01)
        x, y, _ = sim.pose
        closest = min(closest, math.hypot(x - 3.0, y - 2.0))
    assert closest > R + leg_radius - 0.01
    assert sim.pose[0] < 3.0
    assert [e.part for e in events] == ["leg"]


def test_continuous_push_against_a_wall_is_reported_as_one_bump(empty_room: Simulator) -> None:
    empty_room.set_pose(W - 1.0, 2.0, 0.0)
    first = _drive(empty_room, 0.5, 0.0, 2.5)
    later = _drive(empty_room, 0.5, 0.0, 5.0)
    assert [e.part for e in first] == ["wall_e"]
    assert later == []
    assert empty_room.in_contact


def test_robot_pushing_a_wall_for_seconds_penetrates_it_by_at_most_a_centimetre(
    empty_room: Simulator,
) -> None:
    empty_room.set_pose(W - 1.0, 2.0, 0.3)
    deepest = 0.0
    for _ in range(80):
        empty_room.step(0.5, 0.0, 0.1)
        deepest = max(deepest, empty_room.pose[0] + R - W)
    assert deepest <= 0.01


def test_static_furniture_does_not_move_when_the_robot_pushes_it(table_room: Simulator) -> None:
    static = table_room.space.static_body.shapes
    before = {s: s.bb for s in static}
    table_room.set_pose(2.0, 2.0, 0.0)
    _drive(table_room, 0.5, 0.0, 6.0)
    table_room.space.reindex_static()
    assert {s: s.bb for s in static} == before
    assert table_room.space.static_body.position == (0.0, 0.0)


def test_backing_up_after_a_bump_frees_the_robot(table_room: Simulator) -> None:
    table_room.set_pose(2.0, 2.0, 0.0)
    _drive(table_room, 0.5, 0.0, 6.0)
    assert table_room.in_contact
    x_stuck = table_room.pose[0]
    events = _drive(table_room, -0.3, 0.0, 1.0)
    assert not table_room.in_contact
    assert events == []
    assert table_room.pose[0] < x_stuck - 0.2
    assert table_room.velocity[0] == pytest.approx(-0.3, abs=1e-6)


def test_set_pose_teleports_at_rest_and_forgets_contacts(table_room: Simulator) -> None:
    table_room.set_pose(2.0, 2.0, 0.0)
    _drive(table_room, 0.5, 0.0, 6.0)
    table_room.set_pose(1.0, 1.0, 1.0)
    assert table_room.pose == pytest.approx((1.0, 1.0, 1.0))
    assert table_room.velocity == (0.0, 0.0)
    assert not table_room.in_contact


def test_same_commands_after_set_pose_give_a_bitwise_identical_trajectory() -> None:
    def run(sim: Simulator) -> list[tuple[float, ...]]:
        sim.set_pose(2.0, 2.3, 0.2)
        out = []
        for i in range(60):
            sim.step(0.5, 0.8 * math.sin(i / 4.0), 0.1)
            out.append(sim.pose + sim.velocity)
        return out

    fresh = run(Simulator(world=_world([table(4.0, 2.0)])))
    used = Simulator(world=_world([table(4.0, 2.0)]))
    used.step(0.5, 1.5, 3.0)
    assert run(used) == fresh
    assert run(used) == fresh


def test_commands_are_clamped_to_the_velocity_limits(empty_room: Simulator) -> None:
    spec = empty_room.robot
    empty_room.set_pose(1.0, 2.0, 0.0)
    empty_room.step(5.0, 0.0, 2.0)
    assert empty_room.velocity[0] == pytest.approx(spec.max_v)
    empty_room.set_pose(3.0, 2.0, 0.0)
    empty_room.step(0.0, -9.0, 1.0)
    assert empty_room.velocity[1] == pytest.approx(-spec.max_omega)


def test_acceleration_is_limited_from_standstill(empty_room: Simulator) -> None:
    spec = empty_room.robot
    empty_room.set_pose(1.0, 2.0, 0.0)
    empty_room.step(0.5, 1.5, 0.1)
    v, omega = empty_room.velocity
    assert v == pytest.approx(spec.max_acc * 0.1, rel=1e-4)
    assert omega == pytest.approx(spec.max_alpha * 0.1, rel=1e-4)


def test_robot_drives_along_its_heading_and_turns_with_omega(empty_room: Simulator) -> None:
    empty_room.set_pose(2.0, 2.0, math.pi / 2)
    _drive(empty_room, 0.5, 0.0, 2.0)
    x, y, theta = empty_room.pose
    assert x == pytest.approx(2.0, abs=1e-9)
    assert 2.8 < y < 3.0  # 1 m at 0.5 m/s less the 0.5 s ramp-up: 0.875 m
    assert theta == pytest.approx(math.pi / 2)


def test_time_advances_by_the_step_durations(empty_room: Simulator) -> None:
    empty_room.step(0.1, 0.0, 0.25)
    empty_room.step(0.1, 0.0, 0.1)
    assert empty_room.time == pytest.approx(0.35)


def test_a_laser_only_part_does_not_stop_the_robot() -> None:
    low = box("cable_duct", 3.0, 2.0, 0.3, 2.0, 0.0, 0.35)  # laser at 0.30 m sees it
    robot = RobotSpec(body_z_min=0.4)  # ... but the body passes over it
    sim = Simulator(world=_world([place("duct", (0, 0, 0), [low])]), robot=robot)
    assert _filters(sim)["cable_duct"] == LASER_VISIBLE
    sim.set_pose(1.5, 2.0, 0.0)
    assert _drive(sim, 0.5, 0.0, 5.0) == []
    assert sim.pose[0] > 3.5


def test_pose_collides_with_collidable_parts_only() -> None:
    glass = box("glass", 3.0, 3.0, 1.0, 0.02, 0.0, 2.0, transparent=True)
    sim = Simulator(world=_world([table(4.0, 1.5), place("glass", (0, 0, 0), [glass])]))
    assert sim.pose_collides(4.0, 1.5)  # under the table top
    assert sim.pose_collides(3.0, 3.0 + R - 0.02)  # glass
    assert not sim.pose_collides(1.5, 2.5)
    assert not sim.pose_collides(3.0, 3.0 + R + 0.05)
    assert sim.pose_collides(3.0, 3.0 + R + 0.05, margin=0.1)
    assert sim.pose_collides(0.1, 2.0)  # wall


def test_teleporting_into_an_obstacle_reports_a_bump_on_the_next_step(
    table_room: Simulator,
) -> None:
    table_room.set_pose(3.2, 2.0, 0.0)
    events = table_room.step(0.0, 0.0, 0.01)
    assert [e.part for e in events] == ["table/top"]


def test_invalid_dt_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="dt"):
        Simulator(world=_world([]), dt=0.0)


def _counter_room() -> Simulator:
    """A counter of two 0.6 m boxes side by side at x = 4, their joint at y = 2."""
    halves = [
        box("counter/a", 0, -0.3, 0.6, 0.6, 0.0, 0.9),
        box("counter/b", 0, 0.3, 0.6, 0.6, 0.0, 0.9),
    ]
    return Simulator(world=_world([place("counter", (4.0, 2.0, 0.0), halves)]))


def test_two_parts_of_one_object_met_at_once_are_one_bump_facing_the_object() -> None:
    sim = _counter_room()
    sim.set_pose(2.0, 2.0, 0.0)  # straight at the joint of the two boxes
    events = _drive(sim, 0.5, 0.0, 4.0)
    assert len(events) == 1 and sim.touching == ["counter/a", "counter/b"]
    assert events[0].direction == pytest.approx((1.0, 0.0), abs=1e-6)
    assert events[0].point[0] == pytest.approx(3.7, abs=0.01)


def test_a_corner_of_two_walls_is_one_bump(empty_room: Simulator) -> None:
    empty_room.set_pose(W - 0.6, H - 0.6, math.pi / 4)
    events = _drive(empty_room, 0.5, 0.0, 3.0)
    assert len(events) == 1 and empty_room.touching == ["wall_e", "wall_n"]


def test_a_contact_that_breaks_and_closes_at_once_is_one_bump_a_second_approach_is_two(
    empty_room: Simulator,
) -> None:
    empty_room.set_pose(W - 1.0, 2.0, 0.0)
    events = _drive(empty_room, 0.5, 0.0, 2.5)
    events += empty_room.step(-0.2, 0.0, 0.1)
    assert not empty_room.in_contact  # it did let go
    events += _drive(empty_room, 0.2, 0.0, 0.3)
    assert empty_room.in_contact and len(events) == 1  # within MERGE_TIME, at the same point
    events += _drive(empty_room, -0.3, 0.0, 1.5)
    events += _drive(empty_room, 0.5, 0.0, 2.0)
    assert len(events) == 2  # backed off and came again: a new bump

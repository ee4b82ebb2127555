"""sims.evaluation.world_case: which hidden cells a map-only model can know of."""

from __future__ import annotations

import numpy as np

from sims.evaluation import world_case
from sims.robot import RobotSpec
from sims.worlds import generate_world


def _cell(case, x: float, y: float) -> tuple[int, int]:
    r, c = case.grid.info.world_to_cell(np.array([[x, y]]))[0]
    return int(r), int(c)


def test_objects_the_laser_never_sees_are_unseen_and_table_tops_are_not() -> None:
    world = generate_world("bedroom", 201)
    case = world_case(world)
    robot = RobotSpec()
    assert case.unseen is not None and case.unseen.shape == case.hidden.shape
    assert not (case.unseen & ~case.hidden).any()  # unseen cells are hidden cells
    kinds = {"nothing": 0, "part": 0}
    for item in world.items:
        seen = any(p.laser_visible(robot.laser.height) for p in item.parts)
        at = _cell(case, *item.pose[:2])
        if not seen:
            assert case.unseen[at], item.type  # a low bed or platform: nothing in the map
            kinds["nothing"] += 1
        elif case.hidden[at]:
            assert not case.unseen[at], item.type  # a desk top over legs the laser sees
            kinds["part"] += 1
    assert kinds["nothing"] >= 2 and kinds["part"] >= 1

"""The behaviour tree: a reactive root where a bump preempts everything (py_trees).

::

    Root (selector, reactive)
      BumpReaction (sequence): BumpDetected, Stop, RecordCollision, MarkBumper, BackUp, Replan
      Active (sequence, reactive): StillNavigating, Drive
        Drive (selector, reactive)
          GoalCheck: GoalReached
          Navigate (sequence, reactive): ComputePath, FollowPath
          Recovery (sequence): CountRecovery, ClearObstacleLayer, RelaxPredictions, Spin, Wait

``RelaxPredictions`` acts only when the planner found no way to the goal: the layers soften
what they only believe (:meth:`navstack.costmap.Layer.relax`), so a prediction never keeps the
robot from a goal that the map's obstacles and its bumps leave open.

``StillNavigating`` stops the tick once a leaf has ended the run (a give-up in the bump
reaction), so nothing after it plans, counts a recovery or turns a failure into a success.

The leaves are thin: they call a :class:`NavContext` (the navigator), as Nav2's BT nodes call
their servers, so the tree's logic is testable without planners and the planners without it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import py_trees
from py_trees.common import Status

from navstack.errors import FieldError
from navstack.limits import check_finite_fields


@dataclass(frozen=True)
class BehaviorParams:
    """Bump reaction, recovery and give-up settings (Nav2 behaviour-server style names)."""

    backup_distance: float = 0.3
    backup_speed: float = 0.15
    spin_angle: float = 1.57
    spin_speed: float = 1.0
    wait_duration: float = 1.0
    max_recoveries: int = 6
    max_collisions: int = 8
    #: Progress checker (Nav2 SimpleProgressChecker): the controller has failed when the robot
    #: has not moved ``progress_radius`` metres within ``progress_timeout`` seconds.
    progress_radius: float = 0.5
    progress_timeout: float = 10.0

    def __post_init__(self) -> None:
        check_finite_fields(self)
        for key in (
            "backup_distance",
            "backup_speed",
            "spin_angle",
            "spin_speed",
            "progress_radius",
            "progress_timeout",
        ):
            if not getattr(self, key) > 0:
                raise FieldError(key, f"must be > 0, got {getattr(self, key)!r}")
        for key in ("wait_duration", "max_recoveries", "max_collisions"):
            if not getattr(self, key) >= 0:
                raise FieldError(key, f"must be >= 0, got {getattr(self, key)!r}")


class NavContext(Protocol):
    """What the tree's leaves need from the navigator."""

    now: float
    params: BehaviorParams

    def pending_bumps(self) -> list: ...
    def stop(self) -> None: ...
    def record_collisions(self) -> list: ...
    def mark_bumper(self) -> None: ...
    def start_backup(self) -> None: ...
    def backup_step(self) -> bool: ...
    def request_replan(self) -> None: ...
    def goal_reached(self) -> bool: ...
    def succeed(self) -> None: ...
    def give_up(self, reason: str) -> None: ...
    def compute_path(self) -> bool: ...
    def follow_path(self) -> bool: ...
    def clear_obstacle_layer(self) -> None: ...
    def relax_layers(self) -> bool: ...
    def start_spin(self) -> None: ...
    def spin_step(self) -> bool: ...
    def fired(self, name: str) -> None: ...
    def active(self) -> bool: ...
    @property
    def collisions(self) -> int: ...
    @property
    def recoveries(self) -> int: ...
    def count_recovery(self) -> None: ...


class _Leaf(py_trees.behaviour.Behaviour):
    """A leaf bound to the navigator; logs each activation so a run records what fired."""

    def __init__(self, name: str, ctx: NavContext) -> None:
        super().__init__(name)
        self.ctx = ctx

    def initialise(self) -> None:
        self.ctx.fired(self.name)


class BumpDetected(_Leaf):
    def initialise(self) -> None:  # a condition: log only when it holds (see update)
        pass

    def update(self) -> Status:
        if self.ctx.pending_bumps():
            self.ctx.fired(self.name)
            return Status.SUCCESS
        return Status.FAILURE


class Stop(_Leaf):
    def update(self) -> Status:
        self.ctx.stop()
        return Status.SUCCESS


class RecordCollision(_Leaf):
    def update(self) -> Status:
        self.ctx.record_collisions()
        if self.ctx.collisions > self.ctx.params.max_collisions:
            self.ctx.give_up("too_many_collisions")
            return Status.FAILURE
        return Status.SUCCESS


class MarkBumper(_Leaf):
    def update(self) -> Status:
        self.ctx.mark_bumper()
        return Status.SUCCESS


class BackUp(_Leaf):
    def initialise(self) -> None:
        super().initialise()
        self.ctx.start_backup()

    def update(self) -> Status:
        return Status.SUCCESS if self.ctx.backup_step() else Status.RUNNING


class Replan(_Leaf):
    def update(self) -> Status:
        self.ctx.request_replan()
        return Status.SUCCESS


class StillNavigating(_Leaf):
    def initialise(self) -> None:
        pass

    def update(self) -> Status:
        return Status.SUCCESS if self.ctx.active() else Status.FAILURE


class GoalReached(_Leaf):
    def initialise(self) -> None:
        pass

    def update(self) -> Status:
        if self.ctx.goal_reached():
            self.ctx.fired(self.name)
            self.ctx.succeed()
            return Status.SUCCESS
        return Status.FAILURE


class ComputePath(_Leaf):
    def initialise(self) -> None:
        pass

    def update(self) -> Status:
        return Status.SUCCESS if self.ctx.compute_path() else Status.FAILURE


class FollowPath(_Leaf):
    def update(self) -> Status:
        return Status.RUNNING if self.ctx.follow_path() else Status.FAILURE


class CountRecovery(_Leaf):
    def update(self) -> Status:
        if not self.ctx.active():  # given up already (a goal outside the map, say)
            return Status.FAILURE
        if self.ctx.recoveries >= self.ctx.params.max_recoveries:
            self.ctx.give_up("recoveries_exhausted")
            return Status.FAILURE
        self.ctx.count_recovery()
        return Status.SUCCESS


class ClearObstacleLayer(_Leaf):
    def update(self) -> Status:
        self.ctx.clear_obstacle_layer()
        return Status.SUCCESS


class RelaxPredictions(_Leaf):
    def initialise(self) -> None:  # logged only when it softens something (see update)
        pass

    def update(self) -> Status:
        if self.ctx.relax_layers():
            self.ctx.fired(self.name)
        return Status.SUCCESS


class Spin(_Leaf):
    def initialise(self) -> None:
        super().initialise()
        self.ctx.start_spin()

    def update(self) -> Status:
        return Status.SUCCESS if self.ctx.spin_step() else Status.RUNNING


class Wait(_Leaf):
    def initialise(self) -> None:
        super().initialise()
        self._until = self.ctx.now + self.ctx.params.wait_duration

    def update(self) -> Status:
        self.ctx.stop()
        return Status.SUCCESS if self.ctx.now >= self._until - 1e-9 else Status.RUNNING


def build_tree(ctx: NavContext) -> py_trees.behaviour.Behaviour:
    """The navigation tree bound to ``ctx``; tick it once per control cycle."""
    bump = py_trees.composites.Sequence(
        "BumpReaction",
        memory=True,
        children=[
            BumpDetected("BumpDetected", ctx),
            Stop("Stop", ctx),
            RecordCollision("RecordCollision", ctx),
            MarkBumper("MarkBumper", ctx),
            BackUp("BackUp", ctx),
            Replan("Replan", ctx),
        ],
    )
    goal = py_trees.composites.Sequence(
        "GoalCheck", memory=False, children=[GoalReached("GoalReached", ctx)]
    )
    navigate = py_trees.composites.Sequence(
        "Navigate",
        memory=False,
        children=[ComputePath("ComputePath", ctx), FollowPath("FollowPath", ctx)],
    )
    recovery = py_trees.composites.Sequence(
        "Recovery",
        memory=True,
        children=[
            CountRecovery("CountRecovery", ctx),
            ClearObstacleLayer("ClearObstacleLayer", ctx),
            RelaxPredictions("RelaxPredictions", ctx),
            Spin("Spin", ctx),
            Wait("Wait", ctx),
        ],
    )
    drive = py_trees.composites.Selector("Drive", memory=False, children=[goal, navigate, recovery])
    active = py_trees.composites.Sequence(
        "Active", memory=False, children=[StillNavigating("StillNavigating", ctx), drive]
    )
    return py_trees.composites.Selector("Root", memory=False, children=[bump, active])


def render_tree(root: py_trees.behaviour.Behaviour) -> str:
    """The tree as indented text, as ``navstack tree`` prints it."""
    return py_trees.display.ascii_tree(root)

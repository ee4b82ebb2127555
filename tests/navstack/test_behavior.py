"""The navigation behaviour tree against a scripted fake navigator (no planners, no simulator)."""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest
from py_trees.common import Status

from navstack.behavior import BehaviorParams, build_tree, render_tree

DT = 0.1


@dataclass
class FakeNav:
    """A NavContext whose answers the test scripts; every call is logged by name."""

    params: BehaviorParams = field(default_factory=BehaviorParams)
    now: float = 0.0
    path_ok: bool = True
    follow_ok: bool = True
    at_goal: bool = False
    backup_ticks: int = 3
    spin_ticks: int = 2
    bumps: list = field(default_factory=list)
    calls: list = field(default_factory=list)
    log: list = field(default_factory=list)
    status: str = "running"
    reason: str = ""
    n_collisions: int = 0
    n_recoveries: int = 0
    relaxes: bool = False
    _backup_left: int = 0
    _spin_left: int = 0

    # conditions and counters
    def active(self) -> bool:
        return self.status == "running"

    def pending_bumps(self) -> list:
        return self.bumps

    @property
    def collisions(self) -> int:
        return self.n_collisions

    @property
    def recoveries(self) -> int:
        return self.n_recoveries

    def fired(self, name: str) -> None:
        self.log.append(name)

    def goal_reached(self) -> bool:
        return self.at_goal

    # actions
    def stop(self) -> None:
        self.calls.append("stop")

    def record_collisions(self) -> list:
        self.calls.append("record_collisions")
        bumps, self.bumps = self.bumps, []
        self.n_collisions += len(bumps)
        return bumps

    def mark_bumper(self) -> None:
        self.calls.append("mark_bumper")

    def start_backup(self) -> None:
        self.calls.append("start_backup")
        self._backup_left = self.backup_ticks

    def backup_step(self) -> bool:
        self.calls.append("backup_step")
        self._backup_left -= 1
        return self._backup_left <= 0

    def request_replan(self) -> None:
        self.calls.append("request_replan")

    def succeed(self) -> None:
        self.calls.append("succeed")
        self.status = "succeeded"

    def give_up(self, reason: str) -> None:
        self.calls.append("give_up")
        self.status, self.reason = "failed", reason

    def compute_path(self) -> bool:
        self.calls.append("compute_path")
        return self.path_ok

    def follow_path(self) -> bool:
        self.calls.append("follow_path")
        return self.follow_ok

    def count_recovery(self) -> None:
        self.calls.append("count_recovery")
        self.n_recoveries += 1

    def clear_obstacle_layer(self) -> None:
        self.calls.append("clear_obstacle_layer")

    def relax_layers(self) -> bool:
        self.calls.append("relax_layers")
        return self.relaxes

    def start_spin(self) -> None:
        self.calls.append("start_spin")
        self._spin_left = self.spin_ticks

    def spin_step(self) -> bool:
        self.calls.append("spin_step")
        self._spin_left -= 1
        return self._spin_left <= 0


def tick(root, nav: FakeNav, n: int = 1) -> Status:
    """Tick ``n`` control cycles, advancing the fake clock like the navigator does."""
    for _ in range(n):
        root.tick_once()
        nav.now = round(nav.now + DT, 9)
    return root.status


def node(root, name: str):
    return next(b for b in root.iterate() if b.name == name)


def test_without_a_bump_the_tree_computes_a_path_and_follows_it():
    nav = FakeNav()
    root = build_tree(nav)
    assert tick(root, nav, 3) == Status.RUNNING
    assert nav.calls == ["compute_path", "follow_path"] * 3
    assert node(root, "FollowPath").status == Status.RUNNING


def test_a_bump_preempts_navigation_and_runs_the_reaction_in_order():
    nav = FakeNav(backup_ticks=3)
    root = build_tree(nav)
    tick(root, nav, 2)
    nav.calls.clear()
    nav.bumps.append("bump")
    tick(root, nav)
    assert node(root, "FollowPath").status == Status.INVALID  # navigation was preempted
    assert node(root, "BackUp").status == Status.RUNNING
    assert nav.calls == ["stop", "record_collisions", "mark_bumper", "start_backup", "backup_step"]
    assert nav.log == [
        "FollowPath",
        "BumpDetected",
        "Stop",
        "RecordCollision",
        "MarkBumper",
        "BackUp",
    ]


def test_the_back_up_keeps_running_for_several_ticks_and_navigation_stays_preempted():
    nav = FakeNav(backup_ticks=4)
    root = build_tree(nav)
    nav.bumps.append("bump")
    statuses = []
    for _ in range(3):
        tick(root, nav)
        statuses.append(node(root, "BackUp").status)
    assert statuses == [Status.RUNNING] * 3
    assert "compute_path" not in nav.calls and "follow_path" not in nav.calls
    assert nav.calls.count("start_backup") == 1
    assert nav.calls.count("backup_step") == 3


def test_a_completed_back_up_requests_a_replan_and_navigation_resumes():
    nav = FakeNav(backup_ticks=3)
    root = build_tree(nav)
    nav.bumps.append("bump")
    tick(root, nav, 3)  # the third backup step completes the reaction
    assert node(root, "BumpReaction").status == Status.SUCCESS
    assert nav.calls[-2:] == ["backup_step", "request_replan"]
    assert "compute_path" not in nav.calls
    nav.calls.clear()
    tick(root, nav)
    assert nav.calls == ["compute_path", "follow_path"]
    assert nav.n_collisions == 1


def test_reaching_the_goal_ends_the_run_with_success():
    nav = FakeNav()
    root = build_tree(nav)
    tick(root, nav, 2)
    nav.at_goal = True
    assert tick(root, nav) == Status.SUCCESS
    assert nav.status == "succeeded"
    assert nav.log[-1] == "GoalReached"
    assert nav.calls[-1] == "succeed"


def test_a_failed_path_leads_to_recovery_clear_spin_wait_in_order():
    nav = FakeNav(path_ok=False, spin_ticks=2, params=BehaviorParams(wait_duration=0.3))
    root = build_tree(nav)
    for _ in range(10):
        tick(root, nav)
        if node(root, "Recovery").status == Status.SUCCESS:
            break
    assert node(root, "Recovery").status == Status.SUCCESS
    recovery_calls = [c for c in nav.calls if c != "compute_path"]
    assert recovery_calls[:5] == [
        "count_recovery",
        "clear_obstacle_layer",
        "relax_layers",
        "start_spin",
        "spin_step",
    ]
    assert "RelaxPredictions" not in nav.log  # logged only when a layer softened something
    assert recovery_calls.count("spin_step") == 2
    assert recovery_calls.index("stop") > recovery_calls.index("spin_step")  # Wait stands still
    assert nav.log[:4] == ["CountRecovery", "ClearObstacleLayer", "Spin", "Wait"]
    assert nav.n_recoveries == 1
    assert nav.status == "running"


def test_the_tree_gives_up_after_max_recoveries():
    params = BehaviorParams(max_recoveries=3, wait_duration=DT)
    nav = FakeNav(path_ok=False, spin_ticks=1, params=params)
    root = build_tree(nav)
    for _ in range(100):
        tick(root, nav)
        if nav.status != "running":
            break
    assert nav.status == "failed"
    assert nav.reason == "recoveries_exhausted"
    assert nav.n_recoveries == 3
    assert nav.calls.count("give_up") == 1


def test_the_tree_gives_up_when_collisions_exceed_max_collisions():
    nav = FakeNav(backup_ticks=1, params=BehaviorParams(max_collisions=2))
    root = build_tree(nav)
    for k in range(10):
        nav.bumps.append(f"bump {k}")
        tick(root, nav)
        if nav.status != "running":
            break
    assert nav.status == "failed"
    assert nav.reason == "too_many_collisions"
    assert nav.n_collisions == 3
    # the reaction stops at RecordCollision: the bump that gave up starts no back-up
    last = nav.calls[nav.calls.index("give_up") - 1 :]
    assert last[0] == "record_collisions"
    assert "start_backup" not in last and "mark_bumper" not in last
    # and nothing after the give-up plans, drives or counts a recovery in the same tick
    assert last == ["record_collisions", "give_up"]


@pytest.mark.parametrize(
    "name",
    [
        "Root",
        "BumpReaction",
        "BumpDetected",
        "Stop",
        "RecordCollision",
        "MarkBumper",
        "BackUp",
        "Replan",
        "GoalCheck",
        "GoalReached",
        "Navigate",
        "ComputePath",
        "FollowPath",
        "Recovery",
        "CountRecovery",
        "ClearObstacleLayer",
        "RelaxPredictions",
        "Spin",
        "Wait",
    ],
)
def test_render_tree_names_every_node(name):
    text = render_tree(build_tree(FakeNav()))
    assert name in text.split()


def test_relax_predictions_is_logged_when_a_layer_softened_something():
    nav = FakeNav(path_ok=False, relaxes=True)
    root = build_tree(nav)
    for _ in range(6):
        tick(root, nav)
    assert "RelaxPredictions" in nav.log
    assert nav.log.index("RelaxPredictions") > nav.log.index("ClearObstacleLayer")

"""The navigator in a kinematic unicycle loop on small synthetic maps (no simulator)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest

from navstack.config import StackConfig, config_from_dict, load_config
from navstack.costmap import INSCRIBED_INFLATED_OBSTACLE, LETHAL_OBSTACLE, Bounds, Layer
from navstack.experience import CollisionExample, ExperienceStore, read_examples
from navstack.grid import GridInfo, OccupancyGrid
from navstack.layers.bumper import BumperLayer
from navstack.navigator import Bump, LaserObservation, Navigator, Observation

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
DT = 0.1
RADIUS = 0.275
START = (0.8, 1.5, 0.0)
GOAL = (4.2, 1.5)


def room(enclose: tuple[float, float] | None = None) -> OccupancyGrid:
    """A 5 x 3 m walled room at 0.05 m; optionally a closed 1 m box of walls around a point."""
    info = GridInfo(resolution=0.05, width=100, height=60)
    data = np.zeros(info.shape, dtype=np.float32)
    data[:2, :] = data[-2:, :] = data[:, :2] = data[:, -2:] = 1.0
    if enclose is not None:
        r, c = info.world_to_cell(np.array([enclose]))[0]
        k = 10
        data[r - k : r + k + 1, [c - k, c + k]] = 1.0
        data[[r - k, r + k], c - k : c + k + 1] = 1.0
    return OccupancyGrid(info=info, data=data)


def drive(
    nav: Navigator,
    goal: tuple[float, float],
    *,
    pose: tuple[float, float, float] = START,
    time_limit: float = 40.0,
    bump_at: float | None = None,
) -> list[tuple[float, tuple[float, float, float], float, float]]:
    """Close the loop with a perfect unicycle; a bump straight ahead at ``bump_at`` seconds.

    Returns (time, pose, v, omega) per control cycle, the command being the one sent then.
    """
    nav.set_goal(goal)
    v = w = 0.0
    t = 0.0
    log = []
    while t < time_limit:
        bumps: tuple[Bump, ...] = ()
        if bump_at is not None and abs(t - bump_at) < 1e-6:
            h = (math.cos(pose[2]), math.sin(pose[2]))
            point = (pose[0] + RADIUS * h[0], pose[1] + RADIUS * h[1])
            bumps = (Bump(time=t, point=point, direction=h),)
        cmd = nav.step(Observation(time=t, pose=pose, velocity=(v, w), bumps=bumps))
        log.append((t, pose, cmd.v, cmd.omega))
        if nav.state.status != "running":
            break
        v, w = cmd.v, cmd.omega
        x, y, th = pose
        th = th + w * DT
        pose = (x + v * math.cos(th) * DT, y + v * math.sin(th) * DT, math.remainder(th, math.tau))
        t = round(t + DT, 6)
    return log


@pytest.fixture(scope="module")
def bumper_config() -> StackConfig:
    return load_config(CONFIGS / "bumper.yaml")


@pytest.fixture(scope="module")
def bumped(bumper_config, tmp_path_factory):
    """One run with the bumper config in which the robot feels a bump ahead at t = 3 s."""
    store_path = tmp_path_factory.mktemp("exp") / "experience.jsonl"
    store = ExperienceStore(store_path)
    nav = Navigator(config=bumper_config, occupancy=room(), experience=store, world_name="room")
    log = drive(nav, GOAL, bump_at=3.0)
    return nav, log, store


def test_the_navigator_reaches_a_goal_in_an_empty_room():
    nav = Navigator(config=StackConfig(), occupancy=room())
    log = drive(nav, GOAL)
    assert nav.state.status == "succeeded"
    assert nav.state.reason == "goal_reached"
    x, y, _ = log[-1][1]
    assert math.hypot(x - GOAL[0], y - GOAL[1]) <= StackConfig().controller.xy_goal_tolerance
    assert nav.state.collisions == 0


def test_a_goal_in_inscribed_space_is_reached_at_the_planners_nearest_safe_pose():
    # The goal lies against the wall, in inscribed space: the planner plans to the nearest
    # free cell within its tolerance, which is farther from the goal than the controller's
    # xy tolerance; reaching that cell is reaching the goal (Nav2 checks the path's end).
    config = config_from_dict(
        {"planner": {"tolerance": 0.4}, "controller": {"xy_goal_tolerance": 0.1}}
    )
    nav = Navigator(config=config, occupancy=room())
    goal = (2.5, 0.2)
    log = drive(nav, goal)
    assert nav.state.status == "succeeded", nav.state.reason
    x, y, _ = log[-1][1]
    assert 0.1 < math.hypot(x - goal[0], y - goal[1]) <= 0.4 + 0.1
    np.testing.assert_allclose(nav.last_plan.goal_xy[0], 2.5, atol=0.05)


def test_a_bump_stops_forward_motion_at_once(bumped):
    _, log, _ = bumped
    i = next(k for k, entry in enumerate(log) if entry[0] >= 3.0)
    assert log[i - 1][2] > 0.2  # it was driving forward
    assert all(v <= 1e-9 for _, _, v, _ in log[i : i + 20])


def test_after_a_bump_the_robot_backs_up_about_the_backup_distance(bumped, bumper_config):
    nav, log, _ = bumped
    times = [t for t, *_ in log]
    i = times.index(3.0)
    replan = next(t for t, name in nav.state.fired if name == "Replan")
    j = times.index(replan)
    backed = sum(v * DT for _, _, v, _ in log[i:j])
    assert backed == pytest.approx(-bumper_config.behavior.backup_distance, abs=0.03)
    # the integrated poses agree: the robot is that far behind where it was hit
    (x0, y0, _), (x1, y1, _) = log[i][1], log[j][1]
    assert math.hypot(x1 - x0, y1 - y0) == pytest.approx(0.3, abs=0.03)


def test_a_back_up_stops_short_of_a_wall_behind_instead_of_bumping_into_it(bumper_config):
    # 0.15 m between the robot's back and the west wall's face (x = 0.1) when it bumps ahead:
    # half the back-up distance. Blind, it would back into the wall (and then bump forwards).
    pose = (0.1 + RADIUS + 0.15, 1.5, 0.0)
    nav = Navigator(config=bumper_config, occupancy=room())
    log = drive(nav, GOAL, pose=pose, bump_at=0.0, time_limit=60.0)
    replan = next(t for t, name in nav.state.fired if name == "Replan")
    backing = [entry for entry in log if entry[0] < replan]
    backed = sum(v * DT for _, _, v, _ in backing)
    assert -0.15 < backed < -0.05  # it did back away from the bump, and stopped early
    assert min(p[0] for _, p, _, _ in log) - RADIUS > 0.1  # never onto the wall
    assert nav.state.status == "succeeded"


@pytest.mark.parametrize("angle", [0.0, 60.0, 75.0, 85.0])
def test_a_back_up_on_open_floor_goes_the_whole_way_whatever_the_bump_angle(bumper_config, angle):
    # The mark just laid is within the robot's radius: backing away from it obliquely changes
    # the distance little, and that must not read as backing into it.
    nav = Navigator(config=bumper_config, occupancy=room())
    pose = (2.5, 1.5, 0.0)
    nav.set_goal(GOAL)
    a = math.radians(angle)
    h = (math.cos(a), math.sin(a))
    bump = Bump(time=0.0, point=(pose[0] + RADIUS * h[0], pose[1] + RADIUS * h[1]), direction=h)
    t, v, backed = 0.0, 0.0, 0.0
    cmd = nav.step(Observation(time=t, pose=pose, velocity=(0.0, 0.0), bumps=(bump,)))
    while "Replan" not in [name for _, name in nav.state.fired] and t < 10.0:
        v = cmd.v
        backed += v * DT
        pose = (pose[0] + v * DT, pose[1], 0.0)
        t = round(t + DT, 6)
        cmd = nav.step(Observation(time=t, pose=pose, velocity=(v, 0.0)))
    assert backed == pytest.approx(-bumper_config.behavior.backup_distance, abs=0.03)


def test_the_bump_reaction_fires_stop_record_mark_backup_replan_in_order(bumped):
    nav, _, _ = bumped
    names = [name for _, name in nav.state.fired]
    k = names.index("BumpDetected")
    assert names[k : k + 6] == [
        "BumpDetected",
        "Stop",
        "RecordCollision",
        "MarkBumper",
        "BackUp",
        "Replan",
    ]


def test_a_bump_is_recorded_as_a_collision_example_in_the_experience_store(bumped):
    nav, log, store = bumped
    assert nav.state.collisions == 1
    assert len(store) == 1
    ex = store.examples[0]
    assert ex.time == pytest.approx(3.0)
    assert ex.world == "room"
    assert ex.label == 1
    bump_pose = next(p for t, p, *_ in log if t == 3.0)
    assert ex.pose == pytest.approx(bump_pose)
    assert read_examples(store.path) == [ex]


def test_a_bump_marks_the_bumper_layer_lethal_at_the_impact_point(bumped):
    nav, _, store = bumped
    point = store.examples[0].point
    (layer,) = [la for la in nav.costmap.layers if isinstance(la, BumperLayer)]
    assert layer.points == pytest.approx(np.array([point]))
    assert nav.costmap.master.cost_at(np.array([point]))[0] == LETHAL_OBSTACLE


def test_after_the_bump_reaction_the_run_still_reaches_the_goal(bumped):
    nav, _, _ = bumped
    assert nav.state.status == "succeeded"
    assert nav.state.plans >= 2


def test_a_snapshot_holds_the_bumps_and_restores_them_into_a_new_navigator(bumped, bumper_config):
    nav, _, store = bumped
    memory = nav.snapshot()
    assert set(memory.layers) == {"bumper_layer"}
    assert memory.layers["bumper_layer"].state["points"] == [list(store.examples[0].point)]
    fresh = Navigator(config=bumper_config, occupancy=room())
    assert not np.array_equal(fresh.costmap.costs, nav.costmap.costs)
    fresh.restore(memory)
    np.testing.assert_array_equal(fresh.costmap.costs, nav.costmap.costs)


def test_memory_for_a_layer_this_stack_lacks_is_skipped(bumped):
    nav, _, _ = bumped
    plain = Navigator(config=StackConfig(), occupancy=room())
    before = plain.costmap.costs.copy()
    plain.restore(nav.snapshot())
    np.testing.assert_array_equal(plain.costmap.costs, before)


class _Recorder(Layer):
    """Logs every hook the navigator calls, to check the documented order."""

    type_name = "recorder"
    log: ClassVar[list[str]] = []

    def on_map(self, grid):
        self.log.append("map")

    def on_pose(self, pose, velocity, time):
        self.log.append("pose")

    def on_scan(self, pose, scan):
        self.log.append("scan")

    def update_bounds(self, robot_pose, bounds):
        self.log.append("update")
        return super().update_bounds(robot_pose, bounds)

    def on_experience(self, example, experience):
        self.log.append(f"experience:{example.label}:{len(experience)}")

    def on_bump(self, bump, pose):
        self.log.append("bump")

    def close(self):
        self.log.append("close")


class _EntryPoint:
    """An installed plugin's entry point, for a layer class defined here."""

    def __init__(self, cls: type[Layer]) -> None:
        self.cls, self.value = cls, f"tests:{cls.__name__}"

    def load(self) -> type[Layer]:
        return self.cls


def _register(monkeypatch, cls: type[Layer]) -> None:
    """Make ``cls`` a layer plugin under its ``type_name`` for one test."""
    import navstack.costmap as costmap_mod

    registry = {**costmap_mod.layer_registry(), cls.type_name: _EntryPoint(cls)}
    monkeypatch.setattr(costmap_mod, "layer_registry", lambda: registry)


def test_every_layer_receives_the_inputs_in_the_documented_order(monkeypatch):
    _register(monkeypatch, _Recorder)
    plugins = [{"type": "static"}, {"type": "recorder", "name": "rec"}, {"type": "inflation"}]
    config = config_from_dict({"costmap": {"plugins": plugins}})
    _Recorder.log = []
    nav = Navigator(config=config, occupancy=room())
    assert nav.consumes_scans  # a layer implements on_scan, so the robot must scan
    assert _Recorder.log == ["map", "update"]
    nav.set_goal(GOAL)
    scan = LaserObservation(angles=np.zeros(1), ranges=np.full(1, np.inf))
    _Recorder.log = []
    nav.step(Observation(time=0.0, pose=START, velocity=(0.0, 0.0), scan=scan))
    assert _Recorder.log == ["pose", "scan", "update"]
    _Recorder.log = []
    bump = Bump(time=0.1, point=(START[0] + RADIUS, START[1]), direction=(1.0, 0.0))
    nav.step(Observation(time=0.1, pose=START, velocity=(0.0, 0.0), scan=scan, bumps=(bump,)))
    # free examples are not labelled: no layer here consumes experience
    assert _Recorder.log == ["pose", "scan", "experience:1:1", "bump", "update"]
    nav.close()
    assert _Recorder.log[-1] == "close"


@pytest.fixture(scope="module")
def enclosed():
    """A run to a goal inside a closed box of walls."""
    goal = (4.0, 1.5)
    nav = Navigator(config=StackConfig(), occupancy=room(enclose=goal))
    return nav, drive(nav, goal, time_limit=60.0)


def test_a_goal_enclosed_by_walls_ends_as_failed_with_a_reason(enclosed):
    nav, _ = enclosed
    assert nav.state.status == "failed"
    assert nav.state.reason == "recoveries_exhausted: no_path"
    assert nav.state.recoveries == nav.params.max_recoveries
    names = {name for _, name in nav.state.fired}
    assert {"CountRecovery", "ClearObstacleLayer", "Spin", "Wait"} <= names


def test_a_finished_navigator_commands_zero_velocity(enclosed):
    nav, log = enclosed
    t, pose, *_ = log[-1]
    cmd = nav.step(Observation(time=t + DT, pose=pose, velocity=(0.0, 0.0)))
    assert (cmd.v, cmd.omega) == (0.0, 0.0)
    assert nav.state.status == "failed"


# -- experience store ------------------------------------------------------------------------


def _example(k: int) -> CollisionExample:
    return CollisionExample(
        time=float(k), pose=(k, 1.0, 0.5), point=(k + 0.2, 1.1), direction=(1.0, 0.0)
    )


def test_each_example_is_on_disk_while_the_store_is_still_open(tmp_path):
    path = tmp_path / "exp.jsonl"
    store = ExperienceStore(path)
    for k in range(3):
        store.add(_example(k))
        assert read_examples(path) == [_example(i) for i in range(k + 1)]


def test_a_store_reopened_on_its_file_holds_the_earlier_examples(tmp_path):
    path = tmp_path / "exp.jsonl"
    store = ExperienceStore(path)
    store.add(_example(0))
    store.add(_example(1))
    again = ExperienceStore(path)
    assert again.examples == [_example(0), _example(1)]


def test_a_torn_last_line_is_skipped(tmp_path):
    path = tmp_path / "exp.jsonl"
    store = ExperienceStore(path)
    store.add(_example(0))
    store.add(_example(1))
    with open(path, "a", encoding="utf-8") as f:
        f.write(json.dumps({"time": 2.0, "pose": [2.0, 1.0, 0.5]})[:25])  # crash mid-write
    assert read_examples(path) == [_example(0), _example(1)]


def test_reopening_after_a_torn_write_keeps_every_later_example(tmp_path):
    path = tmp_path / "exp.jsonl"
    ExperienceStore(path).add(_example(0))
    with open(path, "a", encoding="utf-8") as f:
        f.write('{"time": 1.0, "po')  # crash mid-write
    store = ExperienceStore(path)  # the robot restarts
    store.add(_example(2))
    store.add(_example(3))
    assert read_examples(path) == [_example(0), _example(2), _example(3)]


def test_a_corrupt_middle_line_loses_that_line_only_with_a_warning_naming_it(tmp_path):
    path = tmp_path / "exp.jsonl"
    store = ExperienceStore(path)
    store.add(_example(0))
    with open(path, "a", encoding="utf-8") as f:
        f.write("{not json\n")
    store.add(_example(1))
    with pytest.warns(UserWarning, match=r"exp\.jsonl: line 2 skipped"):
        assert read_examples(path) == [_example(0), _example(1)]


class _Belief(Layer):
    """A wall across the room that the layer only believes in: LETHAL until relaxed."""

    type_name = "belief"
    softens: ClassVar[bool] = True

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.relaxed = False

    def update_costs(self, master, bounds):
        rc = master.info.world_to_cell(np.array([[2.5, 0.0]]))[0]
        value = INSCRIBED_INFLATED_OBSTACLE - 1 if self.relaxed else LETHAL_OBSTACLE
        master.costs[:, rc[1] - 1 : rc[1] + 2] = np.maximum(
            master.costs[:, rc[1] - 1 : rc[1] + 2], value
        )

    def relax(self):
        if self.relaxed or not self.softens:
            return False
        self.relaxed = True
        self.touch(Bounds.of_info(self.info))
        return True


@pytest.mark.parametrize("softens", [True, False])
def test_a_belief_that_closes_every_way_is_crossed_after_relaxing(monkeypatch, softens):
    _register(monkeypatch, _Belief)
    monkeypatch.setattr(_Belief, "softens", softens)
    plugins = [{"type": "static"}, {"type": "belief"}, {"type": "inflation"}]
    nav = Navigator(config=config_from_dict({"costmap": {"plugins": plugins}}), occupancy=room())
    drive(nav, GOAL, time_limit=60.0)
    names = [name for _, name in nav.state.fired]
    if softens:
        assert nav.state.status == "succeeded"
        assert names.count("RelaxPredictions") == 1 and nav.state.recoveries == 1
    else:  # a layer that cannot soften keeps the old answer: no path, with the reason
        assert nav.state.reason == "recoveries_exhausted: no_path"
        assert "RelaxPredictions" not in names


class _StagedBelief(_Belief):
    """The same wall, softened only by a layer's second relax step (relax_levels)."""

    type_name = "staged_belief"

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.steps = 0

    def relaxes_further(self):
        return not self.relaxed

    def relax(self):
        if self.relaxed:
            return False
        self.steps += 1
        self.relaxed = self.steps == 2  # step 1 softens something elsewhere
        self.touch(Bounds.of_info(self.info))
        return True


def test_a_layer_that_softens_in_steps_takes_them_in_one_recovery(monkeypatch):
    _register(monkeypatch, _StagedBelief)
    plugins = [{"type": "static"}, {"type": "staged_belief"}, {"type": "inflation"}]
    nav = Navigator(config=config_from_dict({"costmap": {"plugins": plugins}}), occupancy=room())
    drive(nav, GOAL, time_limit=60.0)
    names = [name for _, name in nav.state.fired]
    assert nav.state.status == "succeeded"
    layer = next(la for la in nav.costmap.layers if isinstance(la, _StagedBelief))
    assert layer.steps == 2  # the first step left no way: the second followed at once
    assert names.count("RelaxPredictions") == 1 and nav.state.recoveries == 1


def hall() -> OccupancyGrid:
    """A 6 x 6 m room split by a wall at x = 3 m with a 1 m doorway (y 1-2 m) and a way
    round the wall's far end (y 5-6 m)."""
    info = GridInfo(resolution=0.05, width=120, height=120)
    data = np.zeros(info.shape, dtype=np.float32)
    data[:2, :] = data[-2:, :] = data[:, :2] = data[:, -2:] = 1.0
    data[:100, 59:61] = 1.0
    data[20:40, 59:61] = 0.0  # the doorway
    return OccupancyGrid(info=info, data=data)


class _Doorway(Layer):
    """A weak belief that closes the hall's doorway: doubtable, LETHAL unless doubted."""

    type_name = "doorway"
    policy: ClassVar[tuple[float, float] | None] = (2.0, 1.0)

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.trial = self.doubted = False
        self.trials = 0  # trial plans asked for

    def update_costs(self, master, bounds):
        soft = self.trial or self.doubted
        master.costs[18:42, 57:63] = np.maximum(
            master.costs[18:42, 57:63],
            INSCRIBED_INFLATED_OBSTACLE - 1 if soft else LETHAL_OBSTACLE,
        )

    def doubt_detour(self):
        return self.policy

    def what_if_doubted(self, on):
        self.trials += on
        if self.doubted or on == self.trial:
            return False
        self.trial = on
        self.touch(Bounds.of_info(self.info))
        return True

    def doubt(self, path):
        rc = self.info.world_to_cell(np.asarray(path))
        through = (rc[:, 0] >= 18) & (rc[:, 0] < 42) & (abs(rc[:, 1] - 60) < 4)
        if self.doubted or not through.any():
            return False
        self.doubted = True
        self.touch(Bounds.of_info(self.info))
        return True


@pytest.mark.parametrize("policy", [(2.0, 1.0), None, (4.0, 1.0)])
def test_a_much_shorter_way_through_a_doubtable_belief_is_tried_first(monkeypatch, policy):
    _register(monkeypatch, _Doorway)
    monkeypatch.setattr(_Doorway, "policy", policy)
    plugins = [{"type": "static"}, {"type": "doorway"}, {"type": "inflation"}]
    nav = Navigator(config=config_from_dict({"costmap": {"plugins": plugins}}), occupancy=hall())
    log = drive(nav, (5.0, 1.5), pose=(1.0, 1.5, 0.0), time_limit=90.0)
    highest = max(pose[1] for _, pose, *_ in log)
    assert nav.state.status == "succeeded"
    doorway = next(layer for layer in nav.costmap.layers if layer.type_name == "doorway")
    if policy == (2.0, 1.0):  # around: ~12 m, through: ~4 m
        assert doorway.doubted and highest < 2.5
    else:  # no policy, or one that asks for more than this detour: around the wall's end
        assert not doorway.doubted and highest > 4.5
    assert not doorway.trial  # the trial's softening never outlives the trial
    # one trial per goal (its first plan), however often the navigator replans on the way
    assert doorway.trials == (1 if policy else 0) and nav.state.plans > 3
    drive(nav, (1.0, 1.5), pose=log[-1][1], time_limit=90.0)
    assert nav.state.status == "succeeded" and doorway.trials == (2 if policy else 0)

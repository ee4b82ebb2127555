"""The navigator: one observation in, one velocity command out, once per control cycle.

It owns the layered costmap, the global planner, the DWA controller, the ruckig velocity
smoother and the behaviour tree, and is what a simulator or a real robot drives. The pose
comes with the observation: localisation is out of scope (the simulator reports the true
pose). Every costmap layer receives the robot's inputs through the layer contract
(:class:`navstack.costmap.Layer`), in the order documented there; the navigator never asks
what type a layer is. What the layers remember travels through :meth:`Navigator.snapshot`
and :meth:`Navigator.restore`.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np

from navstack.behavior import BehaviorParams, build_tree, render_tree
from navstack.config import StackConfig, build_costmap
from navstack.errors import NavstackError
from navstack.experience import ExperienceStore, FreeLabeller, bump_example
from navstack.geometry import Pose
from navstack.grid import OccupancyGrid, sample_grid_xy
from navstack.memory import LayerMemory, Memory
from navstack.observations import Bump, Command, LaserObservation, Observation
from navstack.planning.astar import make_planner
from navstack.planning.dijkstra import PlanResult
from navstack.planning.dwa import DwaController, DwaResult
from navstack.planning.paths import path_blocked, path_length
from navstack.planning.smoother import VelocitySmoother
from navstack.recoveries import BackUp, ProgressChecker, Spin

log = logging.getLogger("navstack.navigator")

#: The planner's reasons after which the layers may relax their beliefs.
_PLANNER_BLOCKED = frozenset({"no_path", "goal_occupied", "start_occupied"})


@dataclass
class NavigationState:
    """Where a navigation stands: 'idle', 'running', 'succeeded' or 'failed' (with a reason)."""

    status: str = "idle"
    reason: str = ""
    collisions: int = 0
    recoveries: int = 0
    plans: int = 0
    fired: list[tuple[float, str]] = field(default_factory=list)


class Navigator:
    """Drives the robot to a goal on a map; bump-reactive, replanning, with recoveries."""

    def __init__(
        self,
        *,
        config: StackConfig,
        occupancy: OccupancyGrid,
        experience: ExperienceStore | None = None,
        world_name: str = "",
        seed: int = 0,
    ) -> None:
        self.config = config
        self.params: BehaviorParams = config.behavior
        self.costmap = build_costmap(config, occupancy)
        self.planner = make_planner(config.planner)
        self.controller = DwaController(
            params=config.controller, robot_radius=config.costmap.padded_radius
        )
        self.smoother = VelocitySmoother(params=config.smoother)
        self.experience = experience if experience is not None else ExperienceStore()
        self.world_name = world_name
        self.backup = BackUp(params=config.behavior, smoother=config.smoother)
        self.spin = Spin(config.behavior)
        self.progress = ProgressChecker(config.behavior)
        layers = self.costmap.layers
        #: Free examples are labelled only when a layer learns from them.
        self._labeller = (
            FreeLabeller(
                radius=config.costmap.robot_radius,
                rng=np.random.default_rng(seed),
                world=world_name,
            )
            if any(layer.consumes_experience for layer in layers)
            else None
        )
        self.tree = build_tree(self)
        self.state = NavigationState()
        self.now = 0.0
        self.pose: Pose = (0.0, 0.0, 0.0)
        self.velocity: tuple[float, float] = (0.0, 0.0)
        self.goal: np.ndarray | None = None
        self.path: np.ndarray = np.zeros((0, 2))
        self.last_plan: PlanResult | None = None
        self.last_control: DwaResult | None = None
        self._pending: list[Bump] = []
        self._recorded: list[Bump] = []
        self._replan = True
        self._doubt_pending = True
        self._last_plan_time = -math.inf
        self._plan_revision = -1
        self._costmap_revision = 0
        self._last_costmap_update = -math.inf
        #: The tree's command this cycle: (v, omega, direct); direct = bypass the smoother.
        self._cmd = (0.0, 0.0, True)
        self.costmap.update(self.pose)

    # -- public API ------------------------------------------------------------------------------
    @property
    def consumes_scans(self) -> bool:
        """Whether any layer uses laser scans (a robot may skip scanning otherwise)."""
        return any(layer.consumes_scans for layer in self.costmap.layers)

    def set_goal(self, goal_xy: tuple[float, float]) -> None:
        """Start navigating to ``goal_xy``; counters and the path start afresh. NavstackError
        for a goal that is not two finite numbers."""
        goal = np.asarray(goal_xy, dtype=np.float64).reshape(-1)
        if goal.shape != (2,) or not np.isfinite(goal).all():
            raise NavstackError(f"goal must be two finite numbers (x, y), got {goal.tolist()}")
        self.goal = goal
        self.state = NavigationState(status="running")
        self.path = np.zeros((0, 2))
        self.last_plan = None
        self._pending.clear()
        self._replan = True
        self._doubt_pending = True
        self._last_plan_time = -math.inf
        self.progress.reset()
        self.controller.reset()
        self.smoother.reset(self.velocity)
        self.tree = build_tree(self)

    def step(self, obs: Observation) -> Command:
        """One control cycle: layers see the robot, the costmap updates, the tree ticks."""
        values = (float(obs.time), *(float(v) for v in obs.pose), *map(float, obs.velocity[:2]))
        if len(obs.pose) != 3 or not all(math.isfinite(v) for v in values):
            raise NavstackError(
                f"observation at time {obs.time}: time, pose and velocity must be finite, got "
                f"pose {tuple(obs.pose)} velocity {tuple(obs.velocity)}"
            )
        self.now = float(obs.time)
        self.pose = tuple(float(v) for v in obs.pose)
        self.velocity = (float(obs.velocity[0]), float(obs.velocity[1]))
        self._pending.extend(obs.bumps)
        layers = self.costmap.layers
        for layer in layers:
            layer.on_pose(self.pose, self.velocity, self.now)
        if obs.scan is not None:
            for layer in layers:
                layer.on_scan(self.pose, obs.scan)
        if self.now - self._last_costmap_update >= 1.0 / self.config.costmap.update_frequency:
            self._last_costmap_update = self.now
            self._update_costmap()
        if self.state.status != "running":
            return Command(0.0, 0.0)
        self._cmd = (0.0, 0.0, False)
        if self._labeller is not None and not obs.bumps:
            for example in self._labeller.label(self.now, self.pose, self.velocity[0]):
                self._remember(example)
        self.tree.tick_once()
        v, w, direct = self._cmd
        if self.state.status != "running":
            v, w, direct = 0.0, 0.0, True
        if direct:
            self.smoother.reset((v, w))
        else:
            v, w = self.smoother.smooth((v, w))
        return Command(float(v), float(w))

    def snapshot(self) -> Memory:
        """What the robot remembers now: every layer's memory (waiting for any learning in
        progress) and its experience."""
        layers = {}
        for layer in self.costmap.layers:
            state = layer.state()
            if state is not None:
                layers[layer.name] = LayerMemory(layer.type_name, state)
        return Memory(layers, tuple(self.experience.examples))

    def restore(self, memory: Memory, *, source: str = "memory") -> None:
        """Give each layer back its memory (by name; a layer absent here is skipped), the
        experience back to the store, and bring the costmap up to date. NavstackError naming
        ``source`` and the layer when a name belongs to another type of layer or a state does
        not fit."""
        restored = False
        for layer in self.costmap.layers:
            entry = memory.layers.get(layer.name)
            if entry is None:
                continue
            where = f"{source}: layer {layer.name!r}"
            if entry.type != layer.type_name:
                raise NavstackError(
                    f"{where} is from a {entry.type!r} layer, this one is {layer.type_name!r}"
                )
            try:
                layer.restore(entry.state)
            except (ValueError, TypeError, KeyError) as exc:
                raise NavstackError(f"{where}: {exc}") from None
            except NavstackError as exc:
                raise NavstackError(f"{where}: {exc}") from None
            restored = True
        self.experience.recall(memory.experience)
        if restored:
            self.costmap.update(self.pose)

    def close(self) -> None:
        """Stop the layers (background learning included)."""
        self.costmap.close()

    def render_tree(self) -> str:
        return render_tree(self.tree)

    # -- NavContext: what the behaviour tree calls -----------------------------------------------
    def active(self) -> bool:
        return self.state.status == "running"

    def fired(self, name: str) -> None:
        self.state.fired.append((round(self.now, 3), name))

    @property
    def collisions(self) -> int:
        return self.state.collisions

    @property
    def recoveries(self) -> int:
        return self.state.recoveries

    def count_recovery(self) -> None:
        self.state.recoveries += 1

    def pending_bumps(self) -> list[Bump]:
        return self._pending

    def stop(self) -> None:
        self._cmd = (0.0, 0.0, True)

    def record_collisions(self) -> list[Bump]:
        bumps, self._pending = self._pending, []
        for b in bumps:
            self._remember(bump_example(b.time, self.pose, b.point, b.direction, self.world_name))
        self.state.collisions += len(bumps)
        self._recorded = bumps
        self._cmd = (0.0, 0.0, True)
        return bumps

    def mark_bumper(self) -> None:
        layers = [layer for layer in self.costmap.layers if layer.consumes_bumps]
        for b in self._recorded:
            for layer in layers:
                layer.on_bump(b, self.pose)
        if layers and self._update_costmap():
            self._last_costmap_update = self.now
        self._cmd = (0.0, 0.0, True)

    def start_backup(self) -> None:
        self.backup.start(self.now, self.pose, self._recorded)

    def backup_step(self) -> bool:
        if not self.backup.active:
            return True
        v = self.backup.step(self.now, interrupted=bool(self._pending))
        if v is not None and self._backing_into_obstacle(v):
            # Nav2's BackUp checks the costmap ahead of its motion too: a back-up that would
            # bring the body onto a known obstacle (the wall behind, the other side's bump
            # mark) ends here instead of bumping into it and backing up the other way.
            self.backup.cancel()
            v = None
        self._cmd = (0.0 if v is None else v, 0.0, True)
        return v is None

    def _backing_into_obstacle(self, v: float) -> bool:
        """Whether moving at linear speed ``v`` (signed along the heading) for one more step
        and a cell would take the robot's centre closer to a LETHAL cell than its radius and a
        cell, and closer than it is now by more than half a cell (distances are read at cell
        centres: backing obliquely away from the mark just laid must not read as approaching
        it)."""
        if v == 0.0:
            return False
        master = self.costmap.master
        info = master.info
        clear = self.controller.clearance(master.costs, info)
        x, y, th = self.pose
        step = math.copysign(abs(v) / self.config.smoother.rate_hz + info.resolution, v)
        ahead = (x + step * math.cos(th), y + step * math.sin(th))
        d = sample_grid_xy(clear, info, np.array([x, ahead[0]]), np.array([y, ahead[1]]), np.inf)
        near = d[1] < self.controller.robot_radius + info.resolution
        return bool(near and d[1] < d[0] - 0.5 * info.resolution)

    def request_replan(self) -> None:
        self._replan = True
        self.progress.reset()
        self.controller.reset()

    def goal_reached(self) -> bool:
        """Within ``xy_goal_tolerance`` of the goal, or of the pose the planner put in its
        place (the nearest reachable cell within ``planner.tolerance`` of a blocked goal), as
        Nav2's goal checker checks the end of the path it follows."""
        if self.goal is None:
            return False
        tol = self.config.controller.xy_goal_tolerance
        if math.hypot(self.goal[0] - self.pose[0], self.goal[1] - self.pose[1]) <= tol:
            return True
        plan = self.last_plan
        if plan is None or not plan.ok or plan.goal_xy is None:
            return False
        return math.hypot(plan.goal_xy[0] - self.pose[0], plan.goal_xy[1] - self.pose[1]) <= tol

    def succeed(self) -> None:
        self.state.status = "succeeded"
        self.state.reason = "goal_reached"
        self._cmd = (0.0, 0.0, True)

    def give_up(self, reason: str) -> None:
        if reason == "recoveries_exhausted" and self.state.reason:
            # say what kept failing: the planner's or the controller's last reason
            reason = f"{reason}: {self.state.reason}"
        self.state.status = "failed"
        self.state.reason = reason
        self._cmd = (0.0, 0.0, True)

    def compute_path(self) -> bool:
        if self.goal is None:
            return False
        period = 1.0 / self.config.planner.replan_rate_hz
        due = self._replan or not len(self.path) or self.now - self._last_plan_time >= period
        if not due and self._plan_revision != self._costmap_revision:
            due = path_blocked(
                self.costmap.master,
                self._remaining_path(),
                allow_unknown=self.config.planner.allow_unknown,
                skip_distance=self.config.costmap.robot_radius,
            )
            self._plan_revision = self._costmap_revision
        if not due:
            return True
        result = self.planner.plan(self.costmap.master, self.pose[:2], self.goal)
        self.last_plan = result
        self.state.plans += 1
        self._last_plan_time = self.now
        self._plan_revision = self._costmap_revision
        self._replan = False
        if not result.ok:
            self.path = np.zeros((0, 2))
            self.state.reason = result.reason
            if result.reason == "out_of_bounds":
                # no recovery brings a point onto the map (Nav2: START/GOAL_OUTSIDE_MAP)
                info = self.costmap.master.info
                start_in = bool(info.in_bounds(info.world_to_cell(np.asarray(self.pose[:2]))))
                self.give_up("goal_outside_map" if start_in else "start_outside_map")
            return False
        if self._doubt_pending:
            self._doubt_pending = False
            result = self._doubt_detour(result)
            self.last_plan = result
        self.path = result.path
        return True

    def _doubt_detour(self, strict: PlanResult) -> PlanResult:
        """The first plan to a goal: where the way through the layers' doubtable beliefs
        (a doorway a weak prediction closes) is much shorter, doubt those it crosses and plan
        again (:meth:`LayeredCostmap.doubt`): the robot's passage clears them or a bump
        confirms them."""
        policy = self.costmap.doubt_detour()
        if policy is None:
            return strict
        ratio, margin = policy
        with self.costmap.doubted(self.pose) as changed:
            if not changed:
                return strict
            trial = self.planner.plan(self.costmap.master, self.pose[:2], self.goal)
        self._costmap_revision += 1  # the trial's update took in whatever else had changed
        if not trial.ok:
            return strict
        long, short = path_length(strict.path), path_length(trial.path)
        if long <= ratio * short + margin:
            return strict
        names = self.costmap.doubt(trial.path)
        if not names:
            return strict
        log.info("%s doubted: %.1f m through against %.1f m around", ", ".join(names), short, long)
        self._update_costmap()
        result = self.planner.plan(self.costmap.master, self.pose[:2], self.goal)
        return result if result.ok else strict

    def follow_path(self) -> bool:
        if not self.progress.check(self.now, self.pose[:2]):
            self.state.reason = "no_progress"
            self._replan = True
            self._cmd = (0.0, 0.0, True)
            return False
        limits = [layer.speed_limit(self.pose) for layer in self.costmap.layers]
        limits = [v for v in limits if v is not None]
        result = self.controller.compute(
            self.pose,
            self.velocity,
            self._remaining_path(),
            self.costmap.master,
            speed_limit=min(limits) if limits else None,
        )
        self.last_control = result
        if not result.ok:
            self.state.reason = result.reason
            self._replan = True
            self._cmd = (0.0, 0.0, True)
            return False
        self._cmd = (result.v, result.omega, False)
        return True

    def clear_obstacle_layer(self) -> None:
        self.costmap.clear()
        self._replan = True

    def relax_layers(self) -> bool:
        """After the planner failed to find a way (not the controller), let the layers soften
        their beliefs; True when some cost changed (and a replan is due)."""
        if self.state.reason not in _PLANNER_BLOCKED:
            return False
        names = self.costmap.relax()
        if not names:
            return False
        while self.costmap.relaxes_further():  # softening in steps: on while no way opens
            self._update_costmap()
            if self.planner.plan(self.costmap.master, self.pose[:2], self.goal).ok:
                break
            more = self.costmap.relax()
            if not more:
                break
            names += [n for n in more if n not in names]
        log.info("no path to the goal: %s softened, replanning", ", ".join(names))
        self._replan = True
        return True

    def start_spin(self) -> None:
        self.progress.reset()
        self.spin.start(self.pose[2])

    def spin_step(self) -> bool:
        done = self.spin.step(self.pose[2])
        self._cmd = (0.0, 0.0 if done else self.params.spin_speed, False)
        return done

    # -- internals -------------------------------------------------------------------------------
    def _update_costmap(self) -> bool:
        """Update the costmap; True (and a new revision) when some cost changed."""
        if self.costmap.update(self.pose).is_empty:
            return False
        self._costmap_revision += 1
        return True

    def _remember(self, example) -> None:
        """Keep an example in the experience store and show it to every layer."""
        self.experience.add(example)
        for layer in self.costmap.layers:
            layer.on_experience(example, self.experience.examples)

    def _remaining_path(self) -> np.ndarray:
        """The path from the point nearest the robot onwards."""
        if len(self.path) == 0:
            return self.path
        d = np.hypot(self.path[:, 0] - self.pose[0], self.path[:, 1] - self.pose[1])
        return self.path[int(np.argmin(d)) :]


__all__ = [
    "Bump",
    "Command",
    "LaserObservation",
    "NavigationState",
    "Navigator",
    "Observation",
]

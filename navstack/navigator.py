"""The navigator: one observation in, one velocity command out, once per control cycle.

It owns the layered costmap, the A* planner, the DWA controller, the ruckig velocity smoother
and the behaviour tree, and is what a simulator or a real robot drives. The pose comes with
the observation: localisation is out of scope (the simulator reports the true pose).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from navstack.behavior import BehaviorParams, angle_diff, build_tree, render_tree
from navstack.config import StackConfig, build_costmap
from navstack.experience import CollisionExample, ExperienceStore
from navstack.grid import OccupancyGrid
from navstack.planning.astar import AStarPlanner, PlanResult, path_blocked
from navstack.planning.dwa import DwaController, DwaResult
from navstack.planning.smoother import BackupProfile, VelocitySmoother, backup_trajectory

Pose = tuple[float, float, float]


@dataclass(frozen=True)
class Bump:
    """A bumper event: time, impact point on the shell, unit direction into the obstacle."""

    time: float
    point: tuple[float, float]
    direction: tuple[float, float]


@dataclass(frozen=True)
class LaserObservation:
    """A laser scan: (N,) beam angles from the heading, (N,) ranges, ``inf`` = no return."""

    angles: np.ndarray
    ranges: np.ndarray


@dataclass(frozen=True)
class Observation:
    """What the robot knows at one control cycle."""

    time: float
    pose: Pose
    velocity: tuple[float, float]
    scan: LaserObservation | None = None
    bumps: tuple[Bump, ...] = ()


@dataclass(frozen=True)
class Command:
    """A velocity command: linear ``v`` (m/s) and angular ``omega`` (rad/s)."""

    v: float
    omega: float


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
        self.planner = AStarPlanner(params=config.planner)
        self.controller = DwaController(
            params=config.controller, robot_radius=config.costmap.padded_radius
        )
        self.smoother = VelocitySmoother(params=config.smoother)
        self.experience = experience if experience is not None else ExperienceStore()
        self.world_name = world_name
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
        self._last_plan_time = -math.inf
        self._plan_revision = -1
        self._costmap_revision = 0
        self._cmd = (0.0, 0.0)
        self._direct = True
        self._backup: BackupProfile | None = None
        self._backup_start = 0.0
        self._backup_sign = -1.0
        self._spin_left = 0.0
        self._spin_last_yaw = 0.0
        self._progress_xy: tuple[float, float] = (0.0, 0.0)
        self._progress_time: float | None = None
        self._obstacle_layers = self.costmap.layers_of_type("obstacle")
        self._bumper_layers = self.costmap.layers_of_type("bumper")
        self._learners = [
            layer for layer in self.costmap.layers_of_type("learned") if layer.params.online
        ]
        self._rng = np.random.default_rng(seed)
        self._last_costmap_update = -math.inf
        self._next_free_sample = 0.0
        self.costmap.update(self.pose)

    # -- public API ------------------------------------------------------------------------------
    @property
    def needs_scan(self) -> bool:
        """Whether any layer consumes laser scans (the simulator may skip them otherwise)."""
        return bool(self._obstacle_layers)

    @property
    def bumper_layers(self) -> list:
        return list(self._bumper_layers)

    @property
    def learned_layers(self) -> list:
        return list(self.costmap.layers_of_type("learned"))

    def set_goal(self, goal_xy: tuple[float, float]) -> None:
        """Start navigating to ``goal_xy``; counters and the path start afresh."""
        self.goal = np.asarray(goal_xy, dtype=np.float64).reshape(2)
        self.state = NavigationState(status="running")
        self.path = np.zeros((0, 2))
        self._pending.clear()
        self._replan = True
        self._last_plan_time = -math.inf
        self._progress_time = None
        self.controller.reset()
        self.smoother.reset(self.velocity)
        self.tree = build_tree(self)

    def step(self, obs: Observation) -> Command:
        """One control cycle: update the costmap, tick the tree, return the command."""
        self.now = float(obs.time)
        self.pose = tuple(float(v) for v in obs.pose)
        self.velocity = (float(obs.velocity[0]), float(obs.velocity[1]))
        self._pending.extend(obs.bumps)
        for layer in self._learners:
            layer.poll_model()
        if obs.scan is not None:
            for layer in self._obstacle_layers:
                layer.mark(self.pose, obs.scan.angles, obs.scan.ranges)
        if self.now - self._last_costmap_update >= 1.0 / self.config.costmap.update_frequency:
            self._last_costmap_update = self.now
            if not self.costmap.update(self.pose).is_empty:
                self._costmap_revision += 1
        if self.state.status != "running":
            return Command(0.0, 0.0)
        self._direct = False
        if self._learners and not obs.bumps:
            self._sample_free()
        self.tree.tick_once()
        v, w = self._cmd
        if self.state.status != "running":
            v, w = 0.0, 0.0
            self._direct = True
        if self._direct:
            self.smoother.reset((v, w))
        else:
            v, w = self.smoother.smooth((v, w))
        return Command(float(v), float(w))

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
        self._set(0.0, 0.0, direct=True)

    def command_zero(self) -> None:
        self._set(0.0, 0.0, direct=True)

    def record_collisions(self) -> list[Bump]:
        bumps, self._pending = self._pending, []
        for b in bumps:
            example = CollisionExample(
                time=b.time,
                pose=self.pose,
                point=tuple(b.point),
                direction=tuple(b.direction),
                world=self.world_name,
            )
            self._remember(example)
        self.state.collisions += len(bumps)
        self._recorded = bumps
        self._set(0.0, 0.0, direct=True)
        return bumps

    def mark_bumper(self) -> None:
        for b in self._recorded:
            for layer in self._bumper_layers:
                layer.add_point(float(b.point[0]), float(b.point[1]))
        if self._bumper_layers and not self.costmap.update(self.pose).is_empty:
            self._costmap_revision += 1
            self._last_costmap_update = self.now
        self._set(0.0, 0.0, direct=True)

    def start_backup(self) -> None:
        p = self.params
        # Move away from what was hit: backwards after a bump in front, forwards after one behind.
        heading = np.array([math.cos(self.pose[2]), math.sin(self.pose[2])])
        ahead = [float(np.dot(heading, b.direction)) for b in self._recorded] or [1.0]
        self._backup_sign = -1.0 if np.mean(ahead) >= 0 else 1.0
        self._backup = backup_trajectory(
            p.backup_distance,
            max_velocity=p.backup_speed,
            max_accel=float(self.config.smoother.max_accel[0]),
            max_jerk=float(self.config.smoother.max_jerk[0]),
            dt=1.0 / self.config.smoother.rate_hz,
        )
        self._backup_start = self.now

    def backup_step(self) -> bool:
        if self._backup is None:
            return True
        t = self.now - self._backup_start
        if t >= self._backup.duration or self._pending:
            self._backup = None
            self._set(0.0, 0.0, direct=True)
            return True
        # velocity_at gives the (negative) back-up speed; the sign flips it forwards if needed.
        v = -self._backup_sign * self._backup.velocity_at(t + 1.0 / self.config.smoother.rate_hz)
        self._set(v, 0.0, direct=True)
        return False

    def request_replan(self) -> None:
        self._replan = True
        self._progress_time = None
        self.controller.reset()

    def goal_reached(self) -> bool:
        if self.goal is None:
            return False
        d = math.hypot(self.goal[0] - self.pose[0], self.goal[1] - self.pose[1])
        return d <= self.config.controller.xy_goal_tolerance

    def succeed(self) -> None:
        self.state.status = "succeeded"
        self.state.reason = "goal_reached"
        self._set(0.0, 0.0, direct=True)

    def give_up(self, reason: str) -> None:
        self.state.status = "failed"
        self.state.reason = reason
        self._set(0.0, 0.0, direct=True)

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
            return False
        self.path = result.path
        return True

    def follow_path(self) -> bool:
        p = self.params
        if self._progress_time is None or (
            math.dist(self.pose[:2], self._progress_xy) >= p.progress_radius
        ):
            self._progress_xy, self._progress_time = self.pose[:2], self.now
        elif self.now - self._progress_time > p.progress_timeout:
            self.state.reason = "no_progress"
            self._progress_time = None
            self._replan = True
            self._set(0.0, 0.0, direct=True)
            return False
        result = self.controller.compute(
            self.pose, self.velocity, self._remaining_path(), self.costmap.master
        )
        self.last_control = result
        if not result.ok:
            self.state.reason = result.reason
            self._replan = True
            self._set(0.0, 0.0, direct=True)
            return False
        self._set(result.v, result.omega, direct=False)
        return True

    def clear_obstacle_layer(self) -> None:
        names = [layer.name for layer in self._obstacle_layers]
        if names:
            self.costmap.clear(names)
        self._replan = True

    def start_spin(self) -> None:
        self._progress_time = None
        self._spin_left = self.params.spin_angle
        self._spin_last_yaw = self.pose[2]

    def spin_step(self) -> bool:
        turned = abs(angle_diff(self.pose[2], self._spin_last_yaw))
        self._spin_last_yaw = self.pose[2]
        self._spin_left -= turned
        if self._spin_left <= 0.0:
            self._set(0.0, 0.0, direct=False)
            return True
        self._set(0.0, self.params.spin_speed, direct=False)
        return False

    # -- internals -------------------------------------------------------------------------------
    def _sample_free(self) -> None:
        """Every second of collision-free driving, two free examples for online learning:
        the front point and a random point inside the footprint, with the robot's heading
        (the labels of the paper's data collection)."""
        if self.now < self._next_free_sample or abs(self.velocity[0]) < 0.05:
            return
        self._next_free_sample = self.now + 1.0
        x, y, th = self.pose
        r = self.config.costmap.robot_radius
        a, rho = self._rng.uniform(0, 2 * math.pi), r * math.sqrt(self._rng.uniform())
        heading = (math.cos(th), math.sin(th))
        for px, py in (
            (x + r * heading[0], y + r * heading[1]),
            (x + rho * math.cos(a), y + rho * math.sin(a)),
        ):
            example = CollisionExample(
                time=self.now,
                pose=self.pose,
                point=(px, py),
                direction=heading,
                label=0,
                world=self.world_name,
            )
            self._remember(example)

    def _remember(self, example: CollisionExample) -> None:
        """Keep an example in the experience store and show it to the online learners."""
        self.experience.add(example)
        for layer in self._learners:
            layer.observe(example)

    def _set(self, v: float, w: float, *, direct: bool) -> None:
        self._cmd = (float(v), float(w))
        self._direct = direct

    def _remaining_path(self) -> np.ndarray:
        """The path from the point nearest the robot onwards."""
        if len(self.path) == 0:
            return self.path
        d = np.hypot(self.path[:, 0] - self.pose[0], self.path[:, 1] - self.pose[1])
        return self.path[int(np.argmin(d)) :]

"""Scenarios: a world, a map, start and goal, and the closed loop that counts collisions.

A scenario YAML (DESIGN.md 7)::

    name: fig1_office
    world: {name: fig1_office}            # or {category: office, seed: 3} or {file: world.json}
    map: {source: exploration}            # or {source: oracle} or {file: maps/map.yaml}
    start: [1.5, 3.6, 0.0]                # x, y, theta; with goal: [x, y]
    goal: [7.5, 3.6]
    # sampler: {min_distance: 3.0}        # instead of start/goal: seeded feasible pairs
    config: ../configs/baseline.yaml      # the stack config (``--config`` overrides it)
    runs: 1
    seed: 0
    time_limit: 120.0
    control_rate: 10.0
    memory: {across_runs: true}           # the robot keeps its memory from run to run

Each run drives the navigator in the pymunk simulator until it reaches the goal, gives up,
or runs out of time, and records simulated time, distance and every bump (the simulator's
count, not the navigator's). Same scenario, config and seed give identical records.

Between runs the robot's memory (its layers' ``state()``: bumper marks, a fine-tuned network;
and its experience, the examples a learning layer learns from) goes only through
``Navigator.snapshot()`` / ``restore()``. With ``memory.across_runs`` and an output folder it
is also written to ``memory.npz`` after every run, which ``memory.load`` (or ``navstack run
--memory``) gives to a later process. Every run appends its examples to ``experience.jsonl``.

Nothing in an output folder is lost or deleted. Each finished run is appended to
``runs.jsonl`` and fsynced at once, and ``summary.json``, ``timings.json`` and ``memory.npz``
are rewritten atomically after it; ``progress.json`` records what is finished, so
``navstack run --resume`` (``run_scenario(resume=True)``) continues an interrupted set and
leaves the same files as an uninterrupted one (the examples of the run a kill interrupted are
kept aside in ``experience.interrupted.jsonl``). A folder holding another set's outputs is
refused unless told to overwrite, and then its ``experience.jsonl`` is kept aside as
``experience-K.jsonl``.

Starts and goals are checked against the map and the world before any run (Nav2's
START_OUTSIDE_MAP, START_OCCUPIED, GOAL_OUTSIDE_MAP, GOAL_OCCUPIED, and unknown cells when the
planner may not cross them): a fixed pair that fails is a ScenarioError naming the scenario
file and key; a sampled pair that fails is a run with outcome ``rejected`` and the reason.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import logging
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from navstack.config import StackConfig, load_config
from navstack.errors import ConfigError, FieldError, ScenarioError
from navstack.executor import ExecutorSpec, fan_out
from navstack.experience import ExperienceStore
from navstack.fileio import append_line, atomic_write
from navstack.grid import OccupancyGrid
from navstack.limits import (
    MAX_COORDINATE,
    MAX_MAP_CELLS,
    MAX_RUNS,
    MAX_STEPS_PER_RUN,
    check_finite_fields,
    quote,
)
from navstack.memory import Memory, load_memory, save_memory
from navstack.navigator import Navigator
from navstack.observations import Bump, LaserObservation, Observation
from navstack.schema import from_dict, read_yaml_file
from sims.robot import LaserSpec, RobotSpec
from sims.world import World
from sims.worlds import generate_world

#: Seeds are unsigned 64-bit integers.
MAX_SEED = 2**64 - 1

#: Files of a scenario's output folder (besides run_NNN.png/.gif).
RUNS_FILE = "runs.jsonl"
SUMMARY_FILE = "summary.json"
TIMINGS_FILE = "timings.json"
MEMORY_FILE = "memory.npz"
EXPERIENCE_FILE = "experience.jsonl"
PROGRESS_FILE = "progress.json"
INTERRUPTED_FILE = "experience.interrupted.jsonl"
PROGRESS_FORMAT = "navstack.run-progress/1"


def _check_seed(key: str, seed: int) -> None:
    if not 0 <= seed <= MAX_SEED:
        raise FieldError(key, f"must be an integer in [0, 2**64 - 1], got {quote(seed)}")


@dataclass(frozen=True)
class WorldSpec:
    """Which world: a named one, a procedural category and seed, or a world.json file."""

    name: str | None = None
    category: str | None = None
    seed: int = 0
    file: str | None = None

    def __post_init__(self) -> None:
        _check_seed("seed", self.seed)


@dataclass(frozen=True)
class MapSpec:
    """Where the robot's map comes from: laser exploration, the true footprints, or a file."""

    source: Literal["exploration", "oracle", "file"] = "exploration"
    file: str | None = None
    resolution: float = 0.05
    seed: int = 0

    def __post_init__(self) -> None:
        check_finite_fields(self)
        if not 0.001 <= self.resolution <= 10.0:
            raise FieldError("resolution", f"must be in [0.001, 10] m, got {self.resolution}")
        _check_seed("seed", self.seed)


@dataclass(frozen=True)
class SamplerSpec:
    """Seeded feasible start/goal pairs in the reachable free space."""

    min_distance: float = 3.0
    clearance: float = 0.05

    def __post_init__(self) -> None:
        check_finite_fields(self)
        for key in ("min_distance", "clearance"):
            v = getattr(self, key)
            if not 0 <= v <= 1000:
                raise FieldError(key, f"must be in [0, 1000] m, got {v}")


@dataclass(frozen=True)
class MemorySpec:
    """What the robot remembers between the runs of a scenario (its layers' memory and its
    experience)."""

    #: Carry the memory from each run to the next (False: every run starts from the memory
    #: of ``load``, or from nothing).
    across_runs: bool = True
    #: Only these layers' memory (layer names); None = every layer's.
    layers: tuple[str, ...] | None = None
    #: A ``memory.npz`` written by an earlier run to start from (relative to the scenario).
    load: str | None = None


@dataclass(frozen=True)
class ScenarioSpec:
    """A navigation scenario as read from YAML."""

    name: str = "scenario"
    world: WorldSpec = field(default_factory=WorldSpec)
    map: MapSpec = field(default_factory=MapSpec)
    start: tuple[float, float, float] | None = None
    goal: tuple[float, float] | None = None
    sampler: SamplerSpec | None = None
    robot: RobotSpec = field(default_factory=RobotSpec)
    config: str | None = None
    runs: int = 1
    seed: int = 0
    time_limit: float = 120.0
    control_rate: float = 10.0
    memory: MemorySpec = field(default_factory=MemorySpec)

    def __post_init__(self) -> None:
        check_finite_fields(self)
        for key in ("start", "goal"):
            v = getattr(self, key)
            if v is not None and max(abs(x) for x in v[:2]) > MAX_COORDINATE:
                raise FieldError(key, f"must lie within +-{MAX_COORDINATE:g} m, got {quote(v)}")
        if not 1 <= self.runs <= MAX_RUNS:
            raise FieldError("runs", f"must be in [1, {MAX_RUNS}], got {self.runs}")
        _check_seed("seed", self.seed)
        for key in ("time_limit", "control_rate"):
            if not getattr(self, key) > 0:
                raise FieldError(key, f"must be > 0, got {getattr(self, key)}")
        steps = self.time_limit * self.control_rate
        if steps > MAX_STEPS_PER_RUN:
            raise FieldError(
                "time_limit",
                f"x control_rate is {steps:.0f} control cycles; the limit is {MAX_STEPS_PER_RUN}",
            )


def load_scenario(path: str | Path) -> tuple[ScenarioSpec, Path]:
    """The scenario in ``path`` and the folder its relative paths are resolved against."""
    path = Path(path)
    try:
        data = read_yaml_file(path, "scenario", ScenarioError)
        spec = from_dict(ScenarioSpec, data if data is not None else {}, source=str(path))
    except ConfigError as e:
        raise ScenarioError(str(e)) from None
    if (spec.start is None) != (spec.goal is None):
        raise ScenarioError(f"{path}: give both 'start' and 'goal', or a 'sampler'")
    if spec.start is None and spec.sampler is None:
        raise ScenarioError(f"{path}: needs 'start' and 'goal', or a 'sampler'")
    return spec, path.parent


def resolve_world(spec: WorldSpec, base: Path, source: str = "scenario") -> World:
    """The world a scenario names; ScenarioError naming ``source`` (the scenario file)."""
    try:
        if spec.file is not None:
            return World.load(base / spec.file)
        if spec.name is not None:
            return generate_world(spec.name, 0)
        if spec.category is not None:
            return generate_world(spec.category, spec.seed)
    except ScenarioError as e:
        text = str(e)
        if text.startswith("unknown world"):
            key = "name" if spec.name is not None else "category"
            raise ScenarioError(f"{source}: world.{key}: {text}") from None
        raise
    raise ScenarioError(f"{source}: world: needs one of 'name', 'category' or 'file'")


def oracle_map(world: World, resolution: float = 0.05, robot: RobotSpec = RobotSpec()):
    """A map in which every obstacle the robot can hit is fully visible: the true footprints."""
    from sims.ground_truth import obstacle_cells, world_grid

    info = world_grid(world, resolution)
    occ = obstacle_cells(world, info, robot)
    data = np.where(occ, 1.0, 0.0).astype(np.float32)
    return OccupancyGrid(info=info, data=data, meta={"kind": "oracle", "world": world.name})


def resolve_map(
    spec: MapSpec, world: World, robot: RobotSpec, base: Path, source: str = "scenario"
) -> OccupancyGrid:
    """The robot's map: explored with the laser, the oracle footprints, or a ROS map file;
    ScenarioError naming ``source`` (the scenario file) for one past MAX_MAP_CELLS."""
    if spec.source == "file" or spec.file is not None:
        from navstack.mapio import load_map

        if spec.file is None:
            raise ScenarioError(f"{source}: map.file: missing (map.source 'file' needs it)")
        grid = load_map(base / spec.file)
        if grid.info.width * grid.info.height > MAX_MAP_CELLS:
            raise ScenarioError(
                f"{base / spec.file}: {grid.info.width} x {grid.info.height} cells, over the "
                f"limit of {MAX_MAP_CELLS}"
            )
        return grid
    cells = (world.width + 1) * (world.height + 1) / spec.resolution**2
    if cells > MAX_MAP_CELLS:
        raise ScenarioError(
            f"{source}: map.resolution: {spec.resolution:g} m gives {cells:.0f} cells for "
            f"{world.name}, over the limit of {MAX_MAP_CELLS}"
        )
    if spec.source == "oracle":
        return oracle_map(world, spec.resolution, robot)
    from sims.mapping import explore_world

    return explore_world(world, seed=spec.seed, resolution=spec.resolution, robot=robot)


def sample_start_goal(
    world: World,
    robot: RobotSpec,
    rng: np.random.Generator,
    spec: SamplerSpec = SamplerSpec(),
    *,
    resolution: float = 0.05,
) -> tuple[tuple[float, float, float], tuple[float, float]]:
    """A feasible pair: both ends in one connected free region with clearance, far apart."""
    from sims.ground_truth import obstacle_cells, reachable_free, world_grid

    info = world_grid(world, resolution)
    obstacles = obstacle_cells(world, info, robot)
    # The region around the world's free point (outside the walls is clear too).
    region = reachable_free(world, info, obstacles, robot, clearance=spec.clearance)
    if not region.any():
        raise ScenarioError(f"world {world.name}: no free space with clearance for the robot")
    xy = info.cell_to_world(np.argwhere(region))
    for _ in range(200):
        i, j = rng.integers(len(xy), size=2)
        if math.dist(xy[i], xy[j]) >= spec.min_distance:
            theta = float(rng.uniform(-math.pi, math.pi))
            s, g = xy[i], xy[j]
            return (float(s[0]), float(s[1]), theta), (float(g[0]), float(g[1]))
    raise ScenarioError(
        f"world {world.name}: no start/goal pair {spec.min_distance} m apart after 200 tries"
    )


@dataclass
class RunRecord:
    """One run's outcome in simulated units (reproducible); wall time is kept apart.

    ``outcome`` is 'goal', 'gave_up', 'time_limit' or 'rejected' (a sampled start or goal
    the checks refused before driving; ``reason`` says which, as Nav2 would). ``events``
    lists what the robot logged that a reader should know (an online update discarded); it
    is written to runs.jsonl only when there is one."""

    run: int
    seed: int
    reached_goal: bool
    outcome: str
    reason: str
    collisions: int
    time_s: float
    path_length_m: float
    collision_points: list[list[float]]
    start: list[float]
    goal: list[float]
    plans: int
    recoveries: int
    behaviours: dict[str, int]
    events: list[str] = field(default_factory=list)
    trajectory: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 3)))
    global_path: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 2)))
    frames: list = field(repr=False, default_factory=list)
    wall_s: float = 0.0

    _KEYS = (
        "run",
        "seed",
        "reached_goal",
        "outcome",
        "reason",
        "collisions",
        "time_s",
        "path_length_m",
        "collision_points",
        "start",
        "goal",
        "plans",
        "recoveries",
        "behaviours",
    )

    def to_json(self) -> dict[str, Any]:
        out = {k: getattr(self, k) for k in self._KEYS}
        if self.events:
            out["events"] = list(self.events)
        return out

    @classmethod
    def from_json(cls, d: dict[str, Any]) -> RunRecord:
        """The record of a runs.jsonl line (without trajectory, path and frames)."""
        return cls(**{k: d[k] for k in cls._KEYS}, events=list(d.get("events", [])))


def _r(x: float, nd: int = 4) -> float:
    return round(float(x), nd)


class _EventLog(logging.Handler):
    """Collects the warnings of the robot's online learner during one run."""

    def __init__(self) -> None:
        super().__init__(logging.WARNING)
        self.events: list[str] = []

    def emit(self, record: logging.LogRecord) -> None:
        self.events.append(record.getMessage())


def _point_in_obstacle(sim, x: float, y: float) -> bool:
    """True when the point (x, y) lies inside (within 1 mm of) a part the robot can hit."""
    return sim.pose_collides(x, y, margin=0.001 - sim.robot.radius)


def endpoint_problem(
    occupancy: OccupancyGrid,
    world: World,
    robot: RobotSpec,
    config: StackConfig,
    start: tuple[float, ...],
    goal: tuple[float, ...],
) -> tuple[str, str] | None:
    """(reason, what) when a start or goal cannot be navigated, else None.

    Reasons as Nav2's planner answers them: ``start_outside_map`` / ``goal_outside_map``
    (not on the map's grid), ``start_occupied`` (the robot's body there hits the world, or the
    map says occupied), ``goal_occupied`` (the point is inside furniture, or occupied on the
    map), ``start_unknown`` / ``goal_unknown`` (unknown on the map while the planner may not
    cross unknown cells)."""
    from sims.physics import Simulator

    values = [*start, *goal]
    if len(start) != 3 or len(goal) != 2 or not all(math.isfinite(v) for v in values):
        return "invalid_pose", f"start {quote(start)} and goal {quote(goal)} must be finite"
    info = occupancy.info
    sim = Simulator(world=world, robot=robot)
    for which, xy in (("start", start[:2]), ("goal", goal[:2])):
        rc = info.world_to_cell(np.asarray(xy, dtype=np.float64))
        where = f"({xy[0]:.2f}, {xy[1]:.2f})"
        if not bool(info.in_bounds(rc)):
            w, h = info.size_m
            return (
                f"{which}_outside_map",
                f"{where} is outside the map ({w:.2f} x {h:.2f} m from "
                f"({info.origin_x:.2f}, {info.origin_y:.2f}))",
            )
        if which == "start" and sim.pose_collides(*xy):
            return "start_occupied", f"{where} is inside an obstacle of {world.name}"
        if which == "goal" and _point_in_obstacle(sim, *xy):
            return "goal_occupied", f"{where} is inside an obstacle of {world.name}"
        cell = float(occupancy.data[rc[0], rc[1]])
        if math.isfinite(cell) and cell >= occupancy.occupied_thresh:
            return f"{which}_occupied", f"{where} is on an occupied cell of the map"
        if not math.isfinite(cell) and not config.planner.allow_unknown:
            return (
                f"{which}_unknown",
                f"{where} is unknown on the map and planner.allow_unknown is false",
            )
    return None


def _rejected(run: int, seed: int, start, goal, reason: str) -> RunRecord:
    return RunRecord(
        run=run,
        seed=seed,
        reached_goal=False,
        outcome="rejected",
        reason=reason,
        collisions=0,
        time_s=0.0,
        path_length_m=0.0,
        collision_points=[],
        start=[_r(v) for v in start] if all(math.isfinite(v) for v in start) else [],
        goal=[_r(v) for v in goal] if all(math.isfinite(v) for v in goal) else [],
        plans=0,
        recoveries=0,
        behaviours={},
        trajectory=np.array([start[:3]], dtype=np.float64).reshape(-1, 3),
    )


def run_once(
    *,
    world: World,
    occupancy: OccupancyGrid,
    config: StackConfig,
    robot: RobotSpec,
    start: tuple[float, float, float],
    goal: tuple[float, float],
    seed: int,
    run: int = 0,
    time_limit: float = 120.0,
    control_rate: float = 10.0,
    memory: Memory | None = None,
    memory_source: str = "memory",
    experience: ExperienceStore | None = None,
    record_frames: bool = False,
) -> tuple[RunRecord, Navigator]:
    """Drive the stack from ``start`` to ``goal`` once in a fresh simulator, starting from the
    robot's ``memory`` if given. The navigator comes back open: ``snapshot()`` it, then
    ``close()`` it."""
    from sims.laser import Laser
    from sims.physics import Simulator

    t_wall = time.perf_counter()
    if not all(math.isfinite(v) for v in (*start, *goal)):
        raise ScenarioError(f"start {quote(start)} and goal {quote(goal)} must be finite")
    sim = Simulator(world=world, robot=robot)
    if sim.pose_collides(*start):
        raise ScenarioError(
            f"start ({start[0]:.2f}, {start[1]:.2f}) is inside an obstacle of {world.name}"
        )
    sim.set_pose(*start)
    if abs(control_rate - config.controller.controller_frequency) > 1e-9:
        raise ScenarioError(
            f"scenario control_rate {control_rate} Hz differs from the config's "
            f"controller.controller_frequency {config.controller.controller_frequency} Hz"
        )
    events = _EventLog()
    online_log = logging.getLogger("navstack.online")
    online_log.addHandler(events)
    try:
        nav_seq, laser_seq = np.random.SeedSequence(seed).spawn(2)
        nav = Navigator(
            config=config,
            occupancy=occupancy,
            experience=experience,
            world_name=world.name,
            seed=int(nav_seq.generate_state(1)[0]),
        )
        if memory:
            nav.restore(memory, source=memory_source)
        nav.set_goal(goal)
        laser = (
            Laser(spec=robot.laser, rng=np.random.default_rng(laser_seq))
            if nav.consumes_scans
            else None
        )
        dt = 1.0 / control_rate
        traj = [sim.pose]
        bumps: list = []
        new_bumps: list = []
        frames = []
        length = 0.0
        outcome = "time_limit"
        while True:
            pose = sim.pose
            scan = None
            if laser is not None:
                s = laser.scan(sim)
                scan = LaserObservation(angles=s.angles, ranges=s.ranges)
            obs = Observation(
                time=sim.time,
                pose=pose,
                velocity=sim.velocity,
                scan=scan,
                bumps=tuple(Bump(b.time, tuple(b.point), tuple(b.direction)) for b in new_bumps),
            )
            cmd = nav.step(obs)
            if nav.state.status == "succeeded":
                outcome = "goal"
                break
            if nav.state.status == "failed":
                outcome = "gave_up"
                break
            if sim.time >= time_limit - 1e-9:
                break
            new_bumps = sim.step(cmd.v, cmd.omega, dt)
            bumps.extend(new_bumps)
            p = sim.pose
            length += math.hypot(p[0] - pose[0], p[1] - pose[1])
            traj.append(p)
            if record_frames and len(traj) % 5 == 0:
                frames.append((np.array(traj), nav.path.copy(), [b.point for b in bumps]))
    finally:
        online_log.removeHandler(events)
    fired: dict[str, int] = {}
    for _, name in nav.state.fired:
        fired[name] = fired.get(name, 0) + 1
    reason = nav.state.reason if outcome == "gave_up" else outcome
    rec = RunRecord(
        run=run,
        seed=seed,
        reached_goal=outcome == "goal",
        outcome=outcome,
        reason=reason,
        collisions=len(bumps),
        time_s=_r(sim.time, 3),
        path_length_m=_r(length),
        collision_points=[[_r(b.point[0]), _r(b.point[1])] for b in bumps],
        start=[_r(v) for v in start],
        goal=[_r(v) for v in goal],
        plans=nav.state.plans,
        recoveries=nav.state.recoveries,
        behaviours=dict(sorted(fired.items())),
        events=events.events,
        trajectory=np.array(traj),
        global_path=nav.path.copy(),
        frames=frames,
        wall_s=time.perf_counter() - t_wall,
    )
    return rec, nav


def _initial_memory(
    spec: MemorySpec, base: Path, config: StackConfig, source: str = "scenario"
) -> Memory | None:
    """The memory a scenario starts from (``memory.load``), if any; ScenarioError for a
    ``memory.layers`` name that is no layer of the stack."""
    names = [p.name for p in config.costmap.plugins]
    for i, name in enumerate(spec.layers or ()):
        if name not in names:
            raise ScenarioError(
                f"{source}: memory.layers[{i}]: no layer named {quote(name)} "
                f"(layers: {', '.join(names)})"
            )
    if spec.load is None:
        return None
    memory = load_memory(base / spec.load)
    return memory.only(spec.layers) if spec.layers is not None else memory


def _sequences(seed: int) -> tuple[np.random.SeedSequence, np.random.SeedSequence]:
    sampler_seq, run_seq = np.random.SeedSequence(seed).spawn(2)
    return sampler_seq, run_seq


def run_seed(seed: int, run: int) -> int:
    """The seed of run ``run`` of a scenario seeded ``seed``: the ``run``-th child of its runs'
    SeedSequence, computed alone (no list of every run's seed is ever built)."""
    _, run_seq = _sequences(seed)
    child = np.random.SeedSequence(
        run_seq.entropy, spawn_key=(*run_seq.spawn_key, run), pool_size=run_seq.pool_size
    )
    return int(child.generate_state(1)[0])


def scenario_seeds(seed: int, runs: int) -> tuple[np.random.Generator, list[int]]:
    """The start/goal sampler's generator and one seed per run, spawned from ``seed``."""
    sampler_seq, _ = _sequences(seed)
    return np.random.default_rng(sampler_seq), [run_seed(seed, i) for i in range(runs)]


@dataclass
class ScenarioResult:
    records: list[RunRecord]
    summary: dict[str, Any]


def summarize(records: list[RunRecord]) -> dict[str, Any]:
    """summary.json: runs, success_rate, collisions_total/per_run, mean time and path length,
    outcomes (``rejected`` only when some run was)."""
    n = len(records)
    coll = sum(r.collisions for r in records)
    outcomes = ["goal", "gave_up", "time_limit"]
    if any(r.outcome == "rejected" for r in records):
        outcomes.append("rejected")
    return {
        "runs": n,
        "success_rate": _r(sum(r.reached_goal for r in records) / max(n, 1)),
        "collisions_total": coll,
        "collisions_per_run": _r(coll / max(n, 1)),
        "mean_time_s": _r(float(np.mean([r.time_s for r in records])) if n else 0.0, 3),
        "mean_path_length_m": _r(float(np.mean([r.path_length_m for r in records])) if n else 0.0),
        "outcomes": {o: sum(r.outcome == o for r in records) for o in outcomes},
    }


# -- the output folder ---------------------------------------------------------------------


def _json(value: Any, **kw: Any) -> str:
    """Strict JSON (no NaN or infinity: a value that is not finite is a bug, never written)."""
    return json.dumps(value, allow_nan=False, **kw)


def _fingerprint(spec: ScenarioSpec, config: StackConfig, seed: int, base: Path) -> str:
    """What makes two sets of runs the same set (their number aside: a resumed set may be
    extended, since run i's seed does not depend on how many runs there are)."""
    doc = {
        "scenario": dataclasses.asdict(dataclasses.replace(spec, runs=1)),
        "config": dataclasses.asdict(config),
        "seed": seed,
        "base": str(base.resolve()),
    }
    text = json.dumps(doc, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _outputs(out: Path) -> list[str]:
    """Names of the files in ``out`` that a scenario run writes."""
    if not out.is_dir():
        return []
    fixed = {RUNS_FILE, SUMMARY_FILE, TIMINGS_FILE, MEMORY_FILE, EXPERIENCE_FILE, PROGRESS_FILE}
    names = []
    for p in out.iterdir():
        n = p.name
        if (
            n in fixed
            or (n.startswith("run_") and n.endswith((".png", ".gif")))
            or (n.startswith(".memory-") and n.endswith(".npz"))
        ):
            names.append(n)
    return sorted(names)


def _aside(out: Path, stem: str, suffix: str) -> Path:
    """The first free ``stem-K.suffix`` in ``out`` (K = 1, 2, ...)."""
    k = 1
    while (out / f"{stem}-{k}{suffix}").exists():
        k += 1
    return out / f"{stem}-{k}{suffix}"


def _cut(path: Path, size: int, aside: Path | None) -> None:
    """Cut ``path`` back to ``size`` bytes, appending what was beyond it to ``aside``."""
    if not path.exists():
        if size:
            raise ScenarioError(f"{path}: missing, but {PROGRESS_FILE} says it has {size} bytes")
        return
    have = path.stat().st_size
    if have < size:
        raise ScenarioError(
            f"{path}: {have} bytes, shorter than the {size} that {PROGRESS_FILE} says are "
            "finished (was it edited?); --overwrite starts afresh"
        )
    if have == size:
        return
    if aside is not None:
        with open(path, "rb") as f:
            f.seek(size)
            tail = f.read()
        if not tail.endswith(b"\n"):
            tail += b"\n"
        with open(aside, "ab") as f:
            f.write(tail)
            f.flush()
            os.fsync(f.fileno())
    with open(path, "r+b") as f:
        f.truncate(size)
        f.flush()
        os.fsync(f.fileno())


@dataclass
class _Progress:
    """What progress.json records: the set, and what of it is finished."""

    fingerprint: str
    done: int = 0
    runs_bytes: int = 0
    experience_bytes: int = 0
    sampler: dict[str, Any] | None = None
    memory: str | None = None
    timings: list[float] = field(default_factory=list)

    def to_json(self) -> dict[str, Any]:
        return {"format": PROGRESS_FORMAT, **dataclasses.asdict(self)}

    @classmethod
    def load(cls, path: Path) -> _Progress:
        try:
            d = json.loads(path.read_text(encoding="utf-8"))
            if d.pop("format", None) != PROGRESS_FORMAT:
                raise ValueError(f"format is not {PROGRESS_FORMAT}")
            return cls(**d)
        except (OSError, ValueError, TypeError, UnicodeDecodeError) as e:
            raise ScenarioError(
                f"{path}: not a progress file of navstack run ({str(e)[:100]}); "
                "--overwrite starts afresh"
            ) from None


def _prepare(out: Path, fingerprint: str, *, resume: bool, overwrite: bool, runs: int) -> _Progress:
    """Make ``out`` ready for this set: a fresh folder, a resumed one (cut back to what is
    finished), or an overwritten one (its experience kept aside); refuse anything else."""
    progress_path = out / PROGRESS_FILE
    if out.exists() and not out.is_dir():
        raise ScenarioError(f"{out}: exists and is not a folder")
    existing = _outputs(out)
    if resume and progress_path.exists():
        state = _Progress.load(progress_path)
        if state.fingerprint != fingerprint:
            raise ScenarioError(
                f"{out}: its runs were made with another scenario, config or seed; "
                "--overwrite starts afresh (keeping its experience.jsonl aside)"
            )
        if state.done > runs:
            raise ScenarioError(
                f"{out}: {state.done} runs are finished already, more than the {runs} asked for"
            )
        _cut(out / RUNS_FILE, state.runs_bytes, None)  # a line not yet committed is redone
        _cut(out / EXPERIENCE_FILE, state.experience_bytes, out / INTERRUPTED_FILE)
        return state
    if resume and existing:
        raise ScenarioError(
            f"{out}: holds outputs ({', '.join(existing[:4])}) but no {PROGRESS_FILE} to "
            "resume from; --overwrite starts afresh (keeping its experience.jsonl aside)"
        )
    if existing and not overwrite:
        raise ScenarioError(
            f"{out}: holds the outputs of an earlier set of runs ({', '.join(existing[:4])}"
            f"{', ...' if len(existing) > 4 else ''}); --resume continues it, --overwrite "
            "starts afresh (keeping its experience.jsonl aside)"
        )
    out.mkdir(parents=True, exist_ok=True)
    for name in existing:
        p = out / name
        if name == EXPERIENCE_FILE:
            if p.stat().st_size:
                os.replace(p, _aside(out, "experience", ".jsonl"))
            else:
                p.unlink()
        else:
            p.unlink()
    state = _Progress(fingerprint=fingerprint)
    atomic_write(progress_path, _json(state.to_json(), indent=1) + "\n")
    return state


def _check_overrides(source: str, runs: int, seed: int) -> None:
    if isinstance(runs, bool) or not isinstance(runs, int) or not 1 <= runs <= MAX_RUNS:
        raise ScenarioError(f"{source}: runs: must be in [1, {MAX_RUNS}], got {quote(runs)}")
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed <= MAX_SEED:
        raise ScenarioError(
            f"{source}: seed: must be an integer in [0, 2**64 - 1], got {quote(seed)}"
        )


def run_scenario(
    spec: ScenarioSpec,
    *,
    base: Path = Path("."),
    config: StackConfig | None = None,
    runs: int | None = None,
    seed: int | None = None,
    out: Path | None = None,
    animate: bool = False,
    progress: bool = True,
    resume: bool = False,
    overwrite: bool = False,
    source: str | None = None,
    executor: ExecutorSpec | None = None,
) -> ScenarioResult:
    """All runs of a scenario; writes runs.jsonl, summary.json, timings.json, memory.npz,
    experience.jsonl, progress.json and PNGs to ``out``, each run's as soon as it is done.

    A set whose runs share no memory (``memory.across_runs: false``) runs on ``executor``
    (:mod:`navstack.executor`) when it has more than one worker: the pairs are drawn here in
    run order, the runs fan out, and each is committed in run order as soon as every run
    before it is, so the files are the ones a single process writes. A set with memory runs
    its runs one after another here (each starts from the one before).

    ``out`` must be new or empty of run outputs, unless ``resume`` (continue the set that
    progress.json describes: the same files result as from an uninterrupted set) or
    ``overwrite`` (start afresh; the old experience.jsonl is kept aside as
    experience-K.jsonl). ``source`` names the scenario file in error messages. A fixed start
    or goal that cannot be navigated is a ScenarioError before any run or file."""
    from tqdm import tqdm

    source = source or f"scenario {spec.name}"
    if resume and overwrite:
        raise ScenarioError(f"{source}: give --resume or --overwrite, not both")
    if config is None:
        config = StackConfig() if spec.config is None else load_config(base / spec.config)
    runs = spec.runs if runs is None else runs
    seed = spec.seed if seed is None else seed
    _check_overrides(source, runs, seed)
    if abs(spec.control_rate - config.controller.controller_frequency) > 1e-9:
        raise ScenarioError(
            f"{source}: control_rate: {spec.control_rate} Hz differs from the config's "
            f"controller.controller_frequency {config.controller.controller_frequency} Hz"
        )
    robot = spec.robot
    world = resolve_world(spec.world, base, source)
    occupancy = resolve_map(spec.map, world, robot, base, source)
    if spec.start is not None:
        problem = endpoint_problem(occupancy, world, robot, config, spec.start, spec.goal)
        if problem is not None:
            reason, what = problem
            key = reason.split("_")[0]
            raise ScenarioError(f"{source}: {key}: {what} ({reason.upper()})")
    memory = _initial_memory(spec.memory, base, config, source)
    memory_source = str(base / spec.memory.load) if spec.memory.load else "memory"
    sampler_seq, _ = _sequences(seed)
    sampler_rng = np.random.default_rng(sampler_seq)

    state = None
    if out is not None:
        state = _prepare(
            out,
            _fingerprint(spec, config, seed, base),
            resume=resume,
            overwrite=overwrite,
            runs=runs,
        )
    records: list[RunRecord] = []
    first = 0
    if state is not None and state.done:
        first = state.done
        lines = (out / RUNS_FILE).read_text(encoding="utf-8").splitlines()
        records = [RunRecord.from_json(json.loads(line)) for line in lines]
        if len(records) != first:
            raise ScenarioError(
                f"{out / RUNS_FILE}: {len(records)} runs, but {PROGRESS_FILE} says {first}"
            )
        if state.sampler is not None:
            sampler_rng.bit_generator.state = state.sampler
        if spec.memory.across_runs and state.memory is not None:
            slot = out / state.memory
            # the slot until memory.npz is written after the commit, memory.npz after that
            memory = load_memory(slot if slot.exists() else out / MEMORY_FILE)
            memory_source = f"memory after run {first - 1}"
        _write_derived(out, state, records, memory)  # a kill may have come before them
    store = out / EXPERIENCE_FILE if out is not None else None
    if (
        executor is not None
        and not spec.memory.across_runs
        and (executor.kind == "ray" or executor.workers > 1)
        and runs - first > 1
    ):
        shared = _SetContext(
            world=world,
            occupancy=occupancy,
            config=config,
            robot=robot,
            time_limit=spec.time_limit,
            control_rate=spec.control_rate,
            memory=memory,
            memory_source=memory_source,
            animate=animate,
        )
        _run_fanned(
            spec, shared, sampler_rng, seed, first, runs, records, store, out, state, executor,
            progress,
        )  # fmt: skip
        return ScenarioResult(records=records, summary=summarize(records))
    bar = tqdm(
        range(first, runs),
        desc=spec.name,
        unit="run",
        disable=not progress,
        initial=first,
        total=runs,
    )
    for i in bar:
        s = run_seed(seed, i)
        if spec.start is not None:
            start, goal = tuple(spec.start), tuple(spec.goal)
            problem = None
        else:
            start, goal = sample_start_goal(world, robot, sampler_rng, spec.sampler)
            problem = endpoint_problem(occupancy, world, robot, config, start, goal)
        if problem is not None:
            rec = _rejected(i, s, start, goal, problem[0])
        else:
            rec, nav = run_once(
                world=world,
                occupancy=occupancy,
                config=config,
                robot=robot,
                start=tuple(start),
                goal=tuple(goal),
                seed=s,
                run=i,
                time_limit=spec.time_limit,
                control_rate=spec.control_rate,
                memory=memory,
                memory_source=memory_source,
                # this run's experience, logged to the file; what came before is in its memory
                experience=ExperienceStore(store, load=False),
                record_frames=animate,
            )
            if spec.memory.across_runs:
                memory = nav.snapshot()
                if spec.memory.layers is not None:
                    memory = memory.only(spec.memory.layers)
                memory_source = f"memory after run {i}"
            nav.close()
        records.append(rec)
        if out is not None:
            _commit(
                out, state, records, world, occupancy, robot, animate, memory, spec, sampler_rng
            )
    summary = summarize(records)
    return ScenarioResult(records=records, summary=summary)


@dataclass(frozen=True)
class _SetContext:
    """What every run of a set without memory shares (sent to each worker once)."""

    world: World
    occupancy: OccupancyGrid
    config: StackConfig
    robot: RobotSpec
    time_limit: float
    control_rate: float
    memory: Memory | None
    memory_source: str
    animate: bool


def _fanned_run(ctx: _SetContext, job: tuple[int, int, tuple, tuple]) -> tuple[RunRecord, list]:
    """One run of a set without memory, on a worker: its record and its experience."""
    i, s, start, goal = job
    experience = ExperienceStore(None)
    rec, nav = run_once(
        world=ctx.world,
        occupancy=ctx.occupancy,
        config=ctx.config,
        robot=ctx.robot,
        start=start,
        goal=goal,
        seed=s,
        run=i,
        time_limit=ctx.time_limit,
        control_rate=ctx.control_rate,
        memory=ctx.memory,
        memory_source=ctx.memory_source,
        experience=experience,
        record_frames=ctx.animate,
    )
    nav.close()
    return rec, list(experience.examples)


def _run_fanned(
    spec, ctx, sampler_rng, seed, first, runs, records, store, out, state, executor, progress
) -> None:
    """The runs ``first..runs-1`` of a set without memory on ``executor``, committed in order."""
    from tqdm import tqdm

    drawn = []  # (run, seed, start, goal, problem, sampler state after the draw)
    for i in range(first, runs):
        s = run_seed(seed, i)
        if spec.start is not None:
            start, goal, problem = tuple(spec.start), tuple(spec.goal), None
        else:
            start, goal = sample_start_goal(ctx.world, ctx.robot, sampler_rng, spec.sampler)
            problem = endpoint_problem(ctx.occupancy, ctx.world, ctx.robot, ctx.config, start, goal)
        drawn.append((i, s, tuple(start), tuple(goal), problem, sampler_rng.bit_generator.state))
    jobs = [(i, s, start, goal) for i, s, start, goal, problem, _ in drawn if problem is None]
    finished: dict[int, tuple[RunRecord, list]] = {}
    for i, s, start, goal, problem, _ in drawn:
        if problem is not None:
            finished[i] = (_rejected(i, s, start, goal, problem[0]), [])
    bar = tqdm(total=runs, initial=first, desc=spec.name, unit="run", disable=not progress)
    nxt = 0
    experience = ExperienceStore(store, load=False) if store is not None else None

    def commit_ready() -> int:
        k = nxt
        while k < len(drawn) and drawn[k][0] in finished:
            i = drawn[k][0]
            rec, examples = finished.pop(i)
            for ex in examples:
                if experience is not None:
                    experience.add(ex)
            records.append(rec)
            if out is not None:
                sampler_rng.bit_generator.state = drawn[k][5]
                _commit(
                    out, state, records, ctx.world, ctx.occupancy, ctx.robot, ctx.animate,
                    ctx.memory, spec, sampler_rng,
                )  # fmt: skip
            bar.update(1)
            k += 1
        return k

    try:
        nxt = commit_ready()
        for k, result in fan_out(_fanned_run, jobs, spec=executor, shared=ctx):
            finished[jobs[k][0]] = result
            nxt = commit_ready()
    finally:
        bar.close()


def _commit(out, state, records, world, occupancy, robot, animate, memory, spec, sampler_rng):
    """Write the last run of ``records``: its pictures and memory slot, its runs.jsonl line
    (fsynced), then progress.json (the commit), then summary.json, timings.json and
    memory.npz. A kill anywhere leaves a folder that ``resume`` continues exactly."""
    from sims.render import render_run, render_run_animation

    rec = records[-1]
    i = rec.run
    render_run(world, occupancy, rec, out / f"run_{i:03d}.png", robot=robot)
    if animate and rec.outcome != "rejected":
        render_run_animation(world, occupancy, rec, out / f"run_{i:03d}.gif", robot=robot)
    rec.frames = []  # drawn: a long set must not hold every run's frames
    slot = None
    if spec.memory.across_runs:
        slot = f".memory-{i}.npz"
        save_memory(out / slot, memory or Memory())
    runs_bytes = append_line(out / RUNS_FILE, _json(rec.to_json(), sort_keys=True))
    exp = out / EXPERIENCE_FILE
    previous = state.memory
    state.done = i + 1
    state.runs_bytes = runs_bytes
    state.experience_bytes = exp.stat().st_size if exp.exists() else 0
    state.sampler = sampler_rng.bit_generator.state
    state.memory = slot
    state.timings.append(_r(rec.wall_s, 3))
    atomic_write(out / PROGRESS_FILE, _json(state.to_json(), indent=1) + "\n")  # commit
    if previous is not None and previous != slot:
        (out / previous).unlink(missing_ok=True)
    _write_derived(out, state, records, memory)


def _write_derived(out: Path, state: _Progress, records: list[RunRecord], memory) -> None:
    """summary.json, timings.json and memory.npz of the finished runs (atomically), then the
    memory slot is no longer needed."""
    summary = summarize(records)
    atomic_write(out / SUMMARY_FILE, _json(summary, indent=1, sort_keys=True) + "\n")
    rtf = [
        _r(r.time_s / w, 2) if w > 0 else None for r, w in zip(records, state.timings, strict=False)
    ]
    timings = {"runs_wall_s": list(state.timings), "real_time_factor": rtf}
    atomic_write(out / TIMINGS_FILE, _json(timings, indent=1) + "\n")
    if state.memory is not None:
        save_memory(out / MEMORY_FILE, memory or Memory())
        (out / state.memory).unlink(missing_ok=True)


def format_table(records: list[RunRecord], summary: dict[str, Any]) -> str:
    """The table ``navstack run`` prints: one row per run and a summary line."""
    head = f"{'run':>3}  {'outcome':<10} {'reason':<22} {'coll':>4} {'time_s':>8} {'path_m':>7}"
    rows = [head, "-" * len(head)]
    for r in records:
        rows.append(
            f"{r.run:>3}  {r.outcome:<10} {r.reason:<22} {r.collisions:>4} "
            f"{r.time_s:>8.1f} {r.path_length_m:>7.2f}"
        )
    rows.append("-" * len(head))
    rows.append(
        f"runs {summary['runs']}, success {100 * summary['success_rate']:.0f}%, "
        f"collisions {summary['collisions_total']} ({summary['collisions_per_run']:.2f}/run), "
        f"mean time {summary['mean_time_s']:.1f} s, mean path {summary['mean_path_length_m']:.2f} m"
    )
    return "\n".join(rows)


__all__ = [
    "LaserSpec",
    "MapSpec",
    "MemorySpec",
    "RobotSpec",
    "RunRecord",
    "SamplerSpec",
    "ScenarioResult",
    "ScenarioSpec",
    "WorldSpec",
    "endpoint_problem",
    "format_table",
    "load_scenario",
    "oracle_map",
    "run_once",
    "run_scenario",
    "run_seed",
    "sample_start_goal",
    "summarize",
]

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
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from navstack.config import StackConfig, load_config
from navstack.errors import ConfigError, ScenarioError
from navstack.experience import ExperienceStore
from navstack.fileio import atomic_write
from navstack.grid import OccupancyGrid
from navstack.memory import Memory, load_memory, save_memory
from navstack.navigator import Navigator
from navstack.observations import Bump, LaserObservation, Observation
from navstack.schema import from_dict, read_yaml_file
from sims.robot import LaserSpec, RobotSpec
from sims.world import World
from sims.worlds import generate_world


@dataclass(frozen=True)
class WorldSpec:
    """Which world: a named one, a procedural category and seed, or a world.json file."""

    name: str | None = None
    category: str | None = None
    seed: int = 0
    file: str | None = None


@dataclass(frozen=True)
class MapSpec:
    """Where the robot's map comes from: laser exploration, the true footprints, or a file."""

    source: Literal["exploration", "oracle", "file"] = "exploration"
    file: str | None = None
    resolution: float = 0.05
    seed: int = 0


@dataclass(frozen=True)
class SamplerSpec:
    """Seeded feasible start/goal pairs in the reachable free space."""

    min_distance: float = 3.0
    clearance: float = 0.05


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


def load_scenario(path: str | Path) -> tuple[ScenarioSpec, Path]:
    """The scenario in ``path`` and the folder its relative paths are resolved against."""
    path = Path(path)
    try:
        data = read_yaml_file(path, "scenario")
        spec = from_dict(ScenarioSpec, data if data is not None else {}, source=str(path))
    except ConfigError as e:
        raise ScenarioError(str(e)) from None
    if (spec.start is None) != (spec.goal is None):
        raise ScenarioError(f"{path}: give both 'start' and 'goal', or a 'sampler'")
    if spec.start is None and spec.sampler is None:
        raise ScenarioError(f"{path}: needs 'start' and 'goal', or a 'sampler'")
    if spec.runs < 1:
        raise ScenarioError(f"{path}: 'runs' must be >= 1, got {spec.runs}")
    if not spec.time_limit > 0 or not spec.control_rate > 0:
        raise ScenarioError(f"{path}: 'time_limit' and 'control_rate' must be > 0")
    return spec, path.parent


def resolve_world(spec: WorldSpec, base: Path) -> World:
    """The world a scenario names."""
    if spec.file is not None:
        return World.load(base / spec.file)
    if spec.name is not None:
        return generate_world(spec.name, 0)
    if spec.category is not None:
        return generate_world(spec.category, spec.seed)
    raise ScenarioError("scenario 'world' needs one of 'name', 'category' or 'file'")


def oracle_map(world: World, resolution: float = 0.05, robot: RobotSpec = RobotSpec()):
    """A map in which every obstacle the robot can hit is fully visible: the true footprints."""
    from sims.ground_truth import obstacle_cells, world_grid

    info = world_grid(world, resolution)
    occ = obstacle_cells(world, info, robot)
    data = np.where(occ, 1.0, 0.0).astype(np.float32)
    return OccupancyGrid(info=info, data=data, meta={"kind": "oracle", "world": world.name})


def resolve_map(spec: MapSpec, world: World, robot: RobotSpec, base: Path) -> OccupancyGrid:
    """The robot's map: explored with the laser, the oracle footprints, or a ROS map file."""
    if spec.source == "file" or spec.file is not None:
        from navstack.mapio import load_map

        if spec.file is None:
            raise ScenarioError("scenario map.source 'file' needs map.file")
        return load_map(base / spec.file)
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
    """One run's outcome in simulated units (reproducible); wall time is kept apart."""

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
    trajectory: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 3)))
    global_path: np.ndarray = field(repr=False, default_factory=lambda: np.zeros((0, 2)))
    frames: list = field(repr=False, default_factory=list)
    wall_s: float = 0.0

    def to_json(self) -> dict[str, Any]:
        keys = [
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
        ]
        return {k: getattr(self, k) for k in keys}


def _r(x: float, nd: int = 4) -> float:
    return round(float(x), nd)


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
        trajectory=np.array(traj),
        global_path=nav.path.copy(),
        frames=frames,
        wall_s=time.perf_counter() - t_wall,
    )
    return rec, nav


def _initial_memory(spec: MemorySpec, base: Path, config: StackConfig) -> Memory | None:
    """The memory a scenario starts from (``memory.load``), if any; ScenarioError for a
    ``memory.layers`` name that is no layer of the stack."""
    names = [p.name for p in config.costmap.plugins]
    for i, name in enumerate(spec.layers or ()):
        if name not in names:
            raise ScenarioError(
                f"memory.layers[{i}]: no layer named {name!r} (layers: {', '.join(names)})"
            )
    if spec.load is None:
        return None
    memory = load_memory(base / spec.load)
    return memory.only(spec.layers) if spec.layers is not None else memory


def scenario_seeds(seed: int, runs: int) -> tuple[np.random.Generator, list[int]]:
    """The start/goal sampler's generator and one seed per run, spawned from ``seed``."""
    sampler_seq, run_seq = np.random.SeedSequence(seed).spawn(2)
    return np.random.default_rng(sampler_seq), [
        int(s.generate_state(1)[0]) for s in run_seq.spawn(runs)
    ]


@dataclass
class ScenarioResult:
    records: list[RunRecord]
    summary: dict[str, Any]


def summarize(records: list[RunRecord]) -> dict[str, Any]:
    """summary.json: runs, success_rate, collisions_total/per_run, mean time and path length."""
    n = len(records)
    coll = sum(r.collisions for r in records)
    return {
        "runs": n,
        "success_rate": _r(sum(r.reached_goal for r in records) / max(n, 1)),
        "collisions_total": coll,
        "collisions_per_run": _r(coll / max(n, 1)),
        "mean_time_s": _r(float(np.mean([r.time_s for r in records])) if n else 0.0, 3),
        "mean_path_length_m": _r(float(np.mean([r.path_length_m for r in records])) if n else 0.0),
        "outcomes": {
            o: sum(r.outcome == o for r in records) for o in ("goal", "gave_up", "time_limit")
        },
    }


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
) -> ScenarioResult:
    """All runs of a scenario; writes runs.jsonl, summary.json, timings.json and PNGs to out."""
    from tqdm import tqdm

    if config is None:
        config = StackConfig() if spec.config is None else load_config(base / spec.config)
    runs = spec.runs if runs is None else runs
    seed = spec.seed if seed is None else seed
    robot = spec.robot
    world = resolve_world(spec.world, base)
    occupancy = resolve_map(spec.map, world, robot, base)
    sampler_rng, run_seeds = scenario_seeds(seed, runs)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
    store = out / "experience.jsonl" if out is not None else None
    if store is not None:
        store.unlink(missing_ok=True)  # a rerun into the same folder starts afresh
    memory = _initial_memory(spec.memory, base, config)
    source = str(base / spec.memory.load) if spec.memory.load else "memory"
    records: list[RunRecord] = []
    lines = []
    for i in tqdm(range(runs), desc=spec.name, unit="run", disable=not progress):
        if spec.start is not None:
            start, goal = spec.start, spec.goal
        else:
            start, goal = sample_start_goal(world, robot, sampler_rng, spec.sampler)
        rec, nav = run_once(
            world=world,
            occupancy=occupancy,
            config=config,
            robot=robot,
            start=tuple(start),
            goal=tuple(goal),
            seed=run_seeds[i],
            run=i,
            time_limit=spec.time_limit,
            control_rate=spec.control_rate,
            memory=memory,
            memory_source=source,
            # this run's experience, logged to the file; what came before is in its memory
            experience=ExperienceStore(store, load=False),
            record_frames=animate,
        )
        if spec.memory.across_runs:
            memory = nav.snapshot()
            if spec.memory.layers is not None:
                memory = memory.only(spec.memory.layers)
            source = f"memory after run {i}"
            if out is not None:
                save_memory(out / "memory.npz", memory)
        nav.close()
        records.append(rec)
        lines.append(json.dumps(rec.to_json(), sort_keys=True))
        if out is not None:
            from sims.render import render_run, render_run_animation

            render_run(world, occupancy, rec, out / f"run_{i:03d}.png", robot=robot)
            if animate:
                render_run_animation(world, occupancy, rec, out / f"run_{i:03d}.gif", robot=robot)
    summary = summarize(records)
    if out is not None:
        atomic_write(out / "runs.jsonl", "\n".join(lines) + "\n")
        atomic_write(out / "summary.json", json.dumps(summary, indent=1, sort_keys=True) + "\n")
        timings = {
            "runs_wall_s": [_r(r.wall_s, 3) for r in records],
            "real_time_factor": [
                _r(r.time_s / r.wall_s, 2) if r.wall_s > 0 else None for r in records
            ],
        }
        atomic_write(out / "timings.json", json.dumps(timings, indent=1) + "\n")
    return ScenarioResult(records=records, summary=summary)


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
    "format_table",
    "load_scenario",
    "oracle_map",
    "run_once",
    "run_scenario",
    "sample_start_goal",
    "summarize",
]

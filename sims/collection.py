"""Teleport-and-drive collision data collection (paper IV-A, DESIGN.md 6).

Per world: teleport the robot to a random collision-free pose in the reachable free space
(uniform over the reachable cells, random heading) and drive straight ahead at full speed
until it bumps into something. The bump is a collision example at the impact point, oriented
into the obstacle; every second of collision-free driving gives two free examples with the
robot's heading, its front point and a uniform random point inside the footprint. A drive
that has not bumped after ``time_cap`` seconds ends there and the robot is teleported again.

Straight-line driving is computed exactly instead of stepped: the robot disc swept along the
heading first touches the robot-collidable geometry where pymunk's fat segment query
``space.segment_query_first(start, end, radius, filter)`` says, which gives the impact point
and normal at once. Timing follows the simulator's speed profile (accelerate at ``max_acc``
from rest, then cruise at ``max_v``). ``tests/sims/test_collection.py`` checks impact points
and poses against ``sims.physics.Simulator``.

``collect`` writes a dataset directory (see ``navstack.learning.dataset``): every world's
explored occupancy map and world.json, the example table, and a manifest. Each world is one
job seeded by ``SeedSequence(seed).spawn(worlds)[index]``, so the bytes written do not depend
on the number of worker processes. Workers are ``spawn``-context processes, so a script
that calls ``collect(..., workers > 1)`` needs the usual ``if __name__ == "__main__":`` guard.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import os
import shutil
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from navstack.errors import ConfigError, NavstackError
from navstack.fileio import atomic_write
from navstack.learning.dataset import (
    FORMAT,
    MANIFEST,
    MAP_NAME,
    TABLE_CSV,
    TABLE_NPZ,
    dumps_json,
    npz_bytes,
    write_table,
)
from navstack.mapio import save_map
from sims.mapping import ExplorationParams
from sims.physics import COLLISION_QUERY_FILTER, Simulator
from sims.robot import RobotSpec
from sims.worlds import World, generate_world, split_worlds

PARTS_DIR = ".parts"
WORLD_FILE = "world.json"


@dataclass(frozen=True, kw_only=True)
class CollectionParams:
    """How examples are collected and how the worlds are mapped."""

    sample_period: float = 1.0  # s of collision-free driving between pairs of free examples
    time_cap: float = 20.0  # s of driving without a bump before teleporting again
    start_margin: float = 0.01  # m of clearance around the footprint at teleport poses
    resolution: float = 0.05  # m per map cell
    exploration: ExplorationParams = field(default_factory=ExplorationParams)
    robot: RobotSpec = field(default_factory=RobotSpec)

    def __post_init__(self) -> None:
        for key in ("sample_period", "time_cap", "resolution"):
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f"collect.{key} must be a positive number, got {v!r}")
        if not self.start_margin >= 0:
            raise ConfigError(f"collect.start_margin must be >= 0, got {self.start_margin!r}")
        if not (self.robot.max_v > 0 and self.robot.max_acc > 0):
            raise ConfigError("collect: robot max_v and max_acc must be > 0")

    def to_dict(self) -> dict:
        """JSON-able parameters, as recorded in the manifest."""
        return dataclasses.asdict(self)


# ---------------------------------------------------------------------------- driving


def distance_at(t: np.ndarray | float, v: float, a: float) -> np.ndarray | float:
    """Distance driven after ``t`` s from rest: accelerate at ``a`` to ``v``, then cruise."""
    t_ramp = v / a
    t = np.asarray(t, dtype=np.float64)
    s = np.where(t < t_ramp, 0.5 * a * t * t, 0.5 * v * t_ramp + v * (t - t_ramp))
    return float(s) if s.ndim == 0 else s


def time_at(s: float, v: float, a: float) -> float:
    """Time from rest to cover ``s`` m under the profile of :func:`distance_at`."""
    s_ramp = 0.5 * v * v / a
    if s < s_ramp:
        return math.sqrt(2.0 * s / a)
    return v / a + (s - s_ramp) / v


@dataclass(frozen=True)
class Contact:
    """Where a straight drive first touches a robot-collidable part.

    ``distance`` is how far the centre travelled; ``point`` lies on the robot's shell and
    ``direction`` is the unit vector from the centre into the obstacle, as in ``BumpEvent``.
    """

    distance: float
    point: tuple[float, float]
    direction: tuple[float, float]
    part: str


class StraightDriver:
    """Exact straight-line drives in a simulator's space by swept-circle casts."""

    def __init__(self, sim: Simulator) -> None:
        self.sim = sim
        self.radius = sim.robot.radius
        self._part_of = {shape: part.name for shape, part in sim._part_of.items()}

    def cast(self, x: float, y: float, theta: float, max_distance: float) -> Contact | None:
        """First contact of the robot disc driven from (x, y) along ``theta``, or None."""
        c, s = math.cos(theta), math.sin(theta)
        end = (x + c * max_distance, y + s * max_distance)
        hit = self.sim.space.segment_query_first((x, y), end, self.radius, COLLISION_QUERY_FILTER)
        if hit is None:
            return None
        # hit.point is on the obstacle surface, hit.normal points out of it towards the disc.
        nx, ny = -hit.normal.x, -hit.normal.y
        d = hit.alpha * max_distance
        cx, cy = x + c * d, y + s * d
        return Contact(
            distance=float(d),
            point=(float(cx + self.radius * nx), float(cy + self.radius * ny)),
            direction=(float(nx), float(ny)),
            part=self._part_of.get(hit.shape, "?"),
        )


@dataclass
class WorldExamples:
    """Examples of one world: (N, 3) poses, (N,) labels, and what it took to get them."""

    poses: np.ndarray
    labels: np.ndarray
    drives: int
    timeouts: int
    driving_time: float


def _start_cells(world: World, params: CollectionParams):
    from sims.ground_truth import obstacle_cells, reachable_free, world_grid

    info = world_grid(world, params.resolution)
    reach = reachable_free(world, info, obstacle_cells(world, info, params.robot), params.robot)
    return info, np.argwhere(reach)


def collect_world(
    world: World,
    examples: int,
    rng: np.random.Generator,
    params: CollectionParams = CollectionParams(),
) -> WorldExamples:
    """Teleport and drive in ``world`` until ``examples`` examples are labelled.

    Examples come in drive order: each drive's free pairs (front point, footprint point) at
    1 s, 2 s, ... then its bump. The last drive is cut to give exactly ``examples``.
    """
    robot = params.robot
    sim = Simulator(world=world, robot=robot)
    driver = StraightDriver(sim)
    info, cells = _start_cells(world, params)
    if examples > 0 and len(cells) == 0:
        raise NavstackError(f"world {world.name}: no reachable free space to teleport to")
    v, a, r = robot.max_v, robot.max_acc, robot.radius
    cap_distance = distance_at(params.time_cap, v, a)
    res = info.resolution
    poses: list[tuple[float, float, float]] = []
    labels: list[int] = []
    drives = timeouts = 0
    driving = 0.0
    while len(labels) < examples:
        for _attempt in range(1000):
            row, col = cells[int(rng.integers(len(cells)))]
            x, y = info.cell_to_world(np.array([row, col], dtype=np.float64))
            x += float(rng.uniform(-res / 2, res / 2))
            y += float(rng.uniform(-res / 2, res / 2))
            theta = float(rng.uniform(-math.pi, math.pi))
            if not sim.pose_collides(x, y, theta, margin=params.start_margin):
                break
        else:
            raise NavstackError(f"world {world.name}: found no collision-free teleport pose")
        contact = driver.cast(x, y, theta, cap_distance)
        t_end = params.time_cap if contact is None else time_at(contact.distance, v, a)
        drives += 1
        timeouts += contact is None
        driving += min(t_end, params.time_cap)
        c, s = math.cos(theta), math.sin(theta)
        k = 1
        while k * params.sample_period < t_end or (
            contact is None and k * params.sample_period <= params.time_cap
        ):
            d = distance_at(k * params.sample_period, v, a)
            cx, cy = x + c * d, y + s * d
            poses.append((cx + r * c, cy + r * s, theta))
            rho = r * math.sqrt(float(rng.uniform()))
            phi = float(rng.uniform(-math.pi, math.pi))
            poses.append((cx + rho * math.cos(phi), cy + rho * math.sin(phi), theta))
            labels += [0, 0]
            k += 1
        if contact is not None:
            px, py = contact.point
            poses.append((px, py, math.atan2(contact.direction[1], contact.direction[0])))
            labels.append(1)
    return WorldExamples(
        poses=np.asarray(poses[:examples], dtype=np.float64).reshape(-1, 3),
        labels=np.asarray(labels[:examples], dtype=np.int64),
        drives=drives,
        timeouts=timeouts,
        driving_time=driving,
    )


# ---------------------------------------------------------------------------- jobs


def _digest(doc: dict) -> str:
    """sha256 of a request's canonical JSON: what resume compares."""
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


@dataclass(frozen=True)
class _Job:
    index: int
    category: str
    world_seed: int
    examples: int
    seed: np.random.SeedSequence
    out: str
    params: CollectionParams
    key: str


@dataclass
class _Result:
    index: int
    name: str
    category: str
    world_seed: int
    examples: WorldExamples


def _part_path(out: Path, index: int) -> Path:
    return out / PARTS_DIR / f"{index:04d}.npz"


def _run_job(job: _Job) -> _Result:
    """One world: generate, map, collect; files written atomically, the part file last."""
    from sims.mapping import explore_world

    out = Path(job.out)
    world = generate_world(job.category, job.world_seed)
    wdir = out / world.name
    atomic_write(wdir / WORLD_FILE, dumps_json(world.to_dict()))
    grid = explore_world(
        world,
        seed=job.world_seed,
        resolution=job.params.resolution,
        robot=job.params.robot,
        params=job.params.exploration,
    )
    save_map(grid, wdir / MAP_NAME)
    ex = collect_world(world, job.examples, np.random.default_rng(job.seed), job.params)
    part = npz_bytes(
        {
            "key": np.array(job.key),
            "name": np.array(world.name),
            "poses": ex.poses,
            "labels": ex.labels,
            "stats": np.array([ex.drives, ex.timeouts], dtype=np.int64),
            "driving_time": np.array(ex.driving_time),
        }
    )
    atomic_write(_part_path(out, job.index), part)
    return _Result(job.index, world.name, job.category, job.world_seed, ex)


def _load_part(job: _Job) -> _Result | None:
    """A finished job's result from an interrupted run with the same request, else None."""
    out = Path(job.out)
    try:
        with np.load(_part_path(out, job.index), allow_pickle=False) as z:
            if str(z["key"]) != job.key:
                return None
            name = str(z["name"])
            ex = WorldExamples(
                poses=z["poses"].astype(np.float64).reshape(-1, 3),
                labels=z["labels"].astype(np.int64),
                drives=int(z["stats"][0]),
                timeouts=int(z["stats"][1]),
                driving_time=float(z["driving_time"]),
            )
    except (OSError, KeyError, ValueError, EOFError):
        return None
    wdir = out / name
    if not all((wdir / f).is_file() for f in (WORLD_FILE, MAP_NAME, "occupancy.pgm")):
        return None
    return _Result(job.index, name, job.category, job.world_seed, ex)


def _is_dataset_entry(p: Path) -> bool:
    if p.name in (MANIFEST, TABLE_CSV, TABLE_NPZ, PARTS_DIR):
        return True
    return p.is_dir() and ((p / WORLD_FILE).exists() or (p / MAP_NAME).exists())


def _prepare_out(out: Path, *, overwrite: bool, resume: bool, request: str) -> bool:
    """Make ``out`` ready; True when ``resume`` finds the same dataset already complete."""
    if out.exists() and not out.is_dir():
        raise NavstackError(f"{out}: output path exists and is not a directory")
    if not out.exists() or not any(out.iterdir()):
        out.mkdir(parents=True, exist_ok=True)
        return False
    looks_like_dataset = (out / MANIFEST).exists() or (out / PARTS_DIR).is_dir()
    if resume:
        if not looks_like_dataset:
            raise NavstackError(
                f"{out}: nothing to resume (no {MANIFEST} or {PARTS_DIR}/ there); "
                "choose an empty or new --out directory"
            )
        if (out / MANIFEST).exists():
            try:
                done = json.loads((out / MANIFEST).read_text()).get("request_sha256") == request
            except (OSError, json.JSONDecodeError, AttributeError):
                done = False
            if done:
                return True
            raise NavstackError(
                f"{out}: holds a finished dataset of a different request; pass --overwrite "
                "to replace it"
            )
        return False
    if overwrite:
        if not looks_like_dataset:
            raise NavstackError(
                f"{out}: not empty and not a collision dataset (no {MANIFEST}); refusing to "
                "overwrite it, choose another --out"
            )
        for p in out.iterdir():
            if _is_dataset_entry(p):
                shutil.rmtree(p) if p.is_dir() else p.unlink()
        return False
    raise NavstackError(
        f"{out}: output directory is not empty; pass --overwrite to replace the dataset there "
        "or --resume to finish an interrupted collection"
    )


def collect(
    split: str,
    out: str | os.PathLike[str],
    examples: int,
    workers: int = 1,
    seed: int = 0,
    overwrite: bool = False,
    *,
    resume: bool = False,
    worlds: list[tuple[str, int]] | None = None,
    params: CollectionParams = CollectionParams(),
    progress: bool = True,
) -> Path:
    """Collect ``examples`` examples over the worlds of ``split`` into dataset dir ``out``.

    Examples are shared evenly (``examples // worlds``, the remainder to the first worlds).
    ``worlds`` overrides the split's (category, seed) list (the split name is still
    recorded). The same arguments give byte-identical files for any ``workers``. Returns
    ``out``. An existing non-empty ``out`` needs ``overwrite`` (replace a dataset) or
    ``resume`` (keep the worlds an interrupted run with the same arguments finished).
    """
    if isinstance(examples, bool) or not isinstance(examples, int) or examples < 1:
        raise ConfigError(f"collect: --examples must be a positive integer, got {examples!r}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ConfigError(f"collect: --workers must be a positive integer, got {workers!r}")
    pairs = list(split_worlds(split) if worlds is None else worlds)
    if not pairs:
        raise ConfigError(f"collect: split {split!r} has no worlds")
    out = Path(out)
    n_w = len(pairs)
    counts = [examples // n_w + (1 if i < examples % n_w else 0) for i in range(n_w)]
    request = _digest(
        {
            "format": FORMAT,
            "split": split,
            "worlds": [[c, int(s)] for c, s in pairs],
            "examples": examples,
            "seed": int(seed),
            "params": params.to_dict(),
        }
    )
    if _prepare_out(out, overwrite=overwrite, resume=resume, request=request):
        return out
    (out / PARTS_DIR).mkdir(parents=True, exist_ok=True)
    seqs = np.random.SeedSequence(int(seed)).spawn(n_w)
    jobs = [
        _Job(i, c, int(s), counts[i], seqs[i], str(out), params, f"{request}#{i}")
        for i, (c, s) in enumerate(pairs)
    ]
    results: dict[int, _Result] = {}
    if resume:
        for job in jobs:
            r = _load_part(job)
            if r is not None:
                results[job.index] = r
    todo = [j for j in jobs if j.index not in results]
    _run_all(
        todo,
        results,
        workers,
        total=examples,
        done=sum(counts[i] for i in results),
        desc=f"collect {split}",
        progress=progress,
    )
    _write_dataset(out, split, seed, examples, params, request, [results[i] for i in range(n_w)])
    shutil.rmtree(out / PARTS_DIR, ignore_errors=True)
    return out


def _run_all(
    todo: list[_Job],
    results: dict[int, _Result],
    workers: int,
    *,
    total: int,
    done: int,
    desc: str,
    progress: bool,
) -> None:
    from tqdm import tqdm

    bar = tqdm(
        total=total, initial=done, unit="ex", desc=desc, disable=not progress, dynamic_ncols=True
    )
    try:
        if workers <= 1 or len(todo) <= 1:
            for job in todo:
                results[job.index] = r = _run_job(job)
                bar.set_postfix_str(r.name, refresh=False)
                bar.update(job.examples)
            return
        ctx = get_context("spawn")
        with ProcessPoolExecutor(max_workers=min(workers, len(todo)), mp_context=ctx) as pool:
            futures = {pool.submit(_run_job, job): job for job in todo}
            try:
                for fut in as_completed(futures):
                    r = fut.result()
                    results[r.index] = r
                    bar.set_postfix_str(r.name, refresh=False)
                    bar.update(futures[fut].examples)
            except BaseException:
                for f in futures:
                    f.cancel()
                raise
    finally:
        bar.close()


def _write_dataset(
    out: Path,
    split: str,
    seed: int,
    examples: int,
    params: CollectionParams,
    request: str,
    results: list[_Result],
) -> None:
    names = [r.name for r in results]
    world = np.concatenate(
        [np.full(len(r.examples.labels), i, dtype=np.int64) for i, r in enumerate(results)]
    )
    poses = np.concatenate([r.examples.poses for r in results])
    labels = np.concatenate([r.examples.labels for r in results])
    table = write_table(out, names, world, poses, labels)
    entries = []
    for r in results:
        ex = r.examples
        pos = int(np.count_nonzero(ex.labels == 1))
        entries.append(
            {
                "name": r.name,
                "category": r.category,
                "seed": r.world_seed,
                "map": f"{r.name}/{MAP_NAME}",
                "world": f"{r.name}/{WORLD_FILE}",
                "examples": len(ex.labels),
                "positives": pos,
                "negatives": len(ex.labels) - pos,
                "drives": ex.drives,
                "timeouts": ex.timeouts,
                "driving_time_s": round(ex.driving_time, 3),
            }
        )
    positives = int(np.count_nonzero(labels == 1))
    doc = {
        "format": FORMAT,
        "generator": "sims.collection (teleport-and-drive)",
        "canonical_table": TABLE_CSV,
        "split": split,
        "seed": int(seed),
        "world_seeds": [r.world_seed for r in results],
        "examples": int(examples),
        "positives": positives,
        "negatives": len(labels) - positives,
        "drives": sum(r.examples.drives for r in results),
        "driving_time_s": round(sum(r.examples.driving_time for r in results), 3),
        "resolution": params.resolution,
        "columns": ["world", "x", "y", "theta", "label"],
        "params": params.to_dict(),
        "request_sha256": request,
        "table": table,
        "worlds": entries,
    }
    atomic_write(out / MANIFEST, dumps_json(doc))


# ---------------------------------------------------------------------------- CLI


def add_collect_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``navstack collect``; sets ``handler`` to :func:`run_collect`."""
    parser.add_argument(
        "--split",
        default="train",
        choices=["train", "val", "test", "new"],
        help="world split to collect in (default train)",
    )
    parser.add_argument("--out", required=True, help="dataset directory to write")
    parser.add_argument(
        "--examples",
        type=int,
        default=200_000,
        help="total examples, shared evenly by the split's worlds (default 200000)",
    )
    parser.add_argument(
        "--workers",
        type=int,
        default=max(os.cpu_count() or 1, 1),
        help="worker processes (default: all cores); results do not depend on it",
    )
    parser.add_argument("--seed", type=int, default=0, help="collection seed (default 0)")
    parser.add_argument("--resolution", type=float, default=0.05, help="map resolution [m/cell]")
    parser.add_argument(
        "--time-cap",
        type=float,
        default=20.0,
        help="seconds of driving without a bump before teleporting (default 20)",
    )
    group = parser.add_mutually_exclusive_group()
    group.add_argument(
        "--overwrite", action="store_true", help="replace a dataset already in --out"
    )
    group.add_argument(
        "--resume",
        action="store_true",
        help="finish an interrupted collection with the same arguments",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(handler=run_collect)


def run_collect(args: argparse.Namespace) -> int:
    """``navstack collect``: collect, then print a one-line summary."""
    params = CollectionParams(resolution=args.resolution, time_cap=args.time_cap)
    out = collect(
        args.split,
        args.out,
        args.examples,
        workers=args.workers,
        seed=args.seed,
        overwrite=args.overwrite,
        resume=args.resume,
        params=params,
        progress=not args.no_progress,
    )
    m = json.loads((out / MANIFEST).read_text())
    print(
        f"{out}: {m['examples']} examples ({m['positives']} collision, {m['negatives']} free) "
        f"in {len(m['worlds'])} {m['split']} worlds from {m['drives']} drives, "
        f"{m['driving_time_s'] / 3600:.2f} h simulated driving"
    )
    return 0

"""The navigation benchmark: does the robot reach its goals, with how many collisions, how fast.

Start/goal pairs are sampled per world (``sims.scenario.sample_start_goal``, one generator per
world seeded by the benchmark seed and the world's name, so a world's pairs do not depend on
which other worlds are chosen, and the first K pairs are the same for any count >= K) and
written to ``OUT/pairs.json``; every configuration drives exactly these pairs, each with its
own run seed. A robot deployed in a building drives its world's pairs one after another and
keeps its memory (bumper marks, a fine-tuned network, experience) from run to run through
``Navigator.snapshot()`` / ``restore()`` only, as ``sims.scenario.run_scenario`` does with
``memory.across_runs``. So one task is one (configuration, world) sequence of runs.

Tasks run on an executor (:mod:`navstack.executor`: this process, a local process pool, or
Ray) and this process writes each one's records atomically, as it finishes, to
``OUT/tasks/<config>/<world>.jsonl``: a header line (the task's ``key``, a digest of the
request: the world and its pairs, the effective stack config and its model checkpoint, the map,
time limit, robot, seed), then one line per run. A rerun into the same ``OUT`` skips every task
whose file carries the same key and runs the rest; a file of a different request, or
``pairs.json`` of other pairs, is refused (``overwrite`` replaces them). Each task is seeded by
its pairs alone, so the records do not depend on the number of workers (their ``wall_s``
aside). :func:`aggregate` turns records into the figures users care about;
:func:`write_results` writes the Markdown, CSV, JSON and bar chart. The command line is
``experiments/nav_benchmark.py``.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import json
import math
import re
import time
import zlib
from collections import Counter
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from navstack.config import StackConfig, load_config
from navstack.errors import NavstackError, ScenarioError
from navstack.executor import ExecutorSpec, fan_out
from navstack.fileio import atomic_write
from sims.robot import RobotSpec
from sims.scenario import MapSpec, SamplerSpec, resolve_map, run_once, sample_start_goal
from sims.world import World
from sims.worlds import (
    CATEGORIES,
    NAMED_WORLDS,
    SPLIT_RANGE,
    SPLIT_SEED_START,
    generate_world,
    split_worlds,
)

#: Format of ``pairs.json`` and of the results' JSON.
FORMAT = "navstack.nav_benchmark/1"
#: Format of a task file's header line.
TASK_FORMAT = "navstack.nav_benchmark.task/1"
PAIRS_FILE = "pairs.json"
TASKS_DIR = "tasks"
#: The splits the benchmark reports on; ``val`` is for tuning.
DEFAULT_SPLITS = ("test", "new")
#: What the robot remembers between the runs of a task (as ``MemorySpec(across_runs=True)``).
MEMORY_POLICY = {"across_runs": True, "layers": None}

ROOT = Path(__file__).resolve().parents[1]
CONFIG_DIR = ROOT / "configs"
_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


# -- configurations -------------------------------------------------------------------------


@dataclass(frozen=True)
class BenchConfig:
    """One configuration: a stack config file, the map it plans on, and whether its learned
    layers learn while operating (``online: true, online_mode: sync``)."""

    name: str
    path: str
    map: Literal["exploration", "oracle"] = "exploration"
    online: bool = False

    def __post_init__(self) -> None:
        if not _NAME_RE.match(self.name):
            raise ScenarioError(
                f"configuration name {self.name!r} must be letters, digits, '_', '.' or '-'"
            )
        if self.map not in ("exploration", "oracle"):
            raise ScenarioError(f"configuration {self.name}: map must be exploration or oracle")

    def load(self) -> StackConfig:
        """The stack config this configuration runs (ConfigError naming the file and key)."""
        config = load_config(self.path)
        if not self.online:
            return config
        plugins = tuple(
            dataclasses.replace(
                p, params=dataclasses.replace(p.params, online=True, online_mode="sync")
            )
            if p.type == "learned"
            else p
            for p in config.costmap.plugins
        )
        if not any(p.type == "learned" for p in plugins):
            raise ScenarioError(f"{self.path}: configuration {self.name} has no learned layer")
        return dataclasses.replace(
            config, costmap=dataclasses.replace(config.costmap, plugins=plugins)
        )


#: The built-in configurations, in report order.
BUILTIN_CONFIGS: dict[str, BenchConfig] = {
    c.name: c
    for c in (
        BenchConfig("baseline", str(CONFIG_DIR / "baseline.yaml")),
        BenchConfig("bumper", str(CONFIG_DIR / "bumper.yaml")),
        BenchConfig("learned", str(CONFIG_DIR / "learned.yaml")),
        # the learned stack learning synchronously (runs are reproducible)
        BenchConfig("learned_online", str(CONFIG_DIR / "learned.yaml"), online=True),
        BenchConfig("oracle", str(CONFIG_DIR / "baseline.yaml"), map="oracle"),
    )
}


def select_configs(
    names: Iterable[str] | None = None, extra: Iterable[str] = ()
) -> list[BenchConfig]:
    """The built-in configurations ``names`` (all when None) and ``NAME=PATH`` additions."""
    out = [BUILTIN_CONFIGS[n] for n in BUILTIN_CONFIGS] if names is None else []
    for n in names or ():
        if n not in BUILTIN_CONFIGS:
            raise ScenarioError(
                f"--configs: unknown configuration {n!r} (known: {', '.join(BUILTIN_CONFIGS)}; "
                "add a file with --config NAME=PATH)"
            )
        out.append(BUILTIN_CONFIGS[n])
    for item in extra:
        name, sep, path = item.partition("=")
        if not sep or not name or not path:
            raise ScenarioError(f"--config {item!r}: expected NAME=PATH")
        if not Path(path).is_file():
            raise ScenarioError(f"{path}: config file not found (--config {item})")
        out.append(BenchConfig(name, path))
    seen: set[str] = set()
    for c in out:
        if c.name in seen:
            raise ScenarioError(f"configuration {c.name!r} is given twice")
        seen.add(c.name)
    if not out:
        raise ScenarioError("no configurations to run")
    return out


# -- worlds and pairs -----------------------------------------------------------------------


def world_split(category: str, seed: int) -> str:
    """The split a procedural world's seed belongs to (``named`` for a named world)."""
    if category in NAMED_WORLDS:
        return "named"
    for split, start in SPLIT_SEED_START.items():
        if start <= seed < start + SPLIT_RANGE:
            return split
    return "other"


def split_list(splits: str | Sequence[str]) -> tuple[str, ...]:
    """``"test+new"`` (or a sequence) -> the split names, checked."""
    names = (
        tuple(s for s in splits.replace(",", "+").split("+") if s)
        if isinstance(splits, str)
        else tuple(splits)
    )
    for s in names:
        if s not in SPLIT_SEED_START:
            raise ScenarioError(
                f"--split: unknown split {s!r} (known: {', '.join(SPLIT_SEED_START)})"
            )
    if not names or len(set(names)) != len(names):
        raise ScenarioError(f"--split: expected distinct splits joined by '+', got {splits!r}")
    return names


def split_world_list(splits: Sequence[str]) -> list[tuple[str, int]]:
    """Every (category, seed) of the splits, in split order."""
    return [w for s in splits for w in split_worlds(s)]


def parse_worlds(text: str) -> list[tuple[str, int]]:
    """``"office:200,bathroom_300,fig1_office"`` -> [(category, seed), ...]."""
    out: list[tuple[str, int]] = []
    for item in (t.strip() for t in text.split(",")):
        if not item:
            continue
        if item in NAMED_WORLDS:
            out.append((item, 0))
            continue
        cat, _, seed = item.partition(":") if ":" in item else item.rpartition("_")
        if cat not in CATEGORIES or not seed.isdigit():
            raise ScenarioError(
                f"--worlds: {item!r} is no world (CATEGORY:SEED or CATEGORY_SEED with a category "
                f"of {', '.join(CATEGORIES)}, or {', '.join(NAMED_WORLDS)})"
            )
        out.append((cat, int(seed)))
    if not out:
        raise ScenarioError("--worlds: no worlds given")
    if len(set(out)) != len(out):
        raise ScenarioError(f"--worlds: a world is given twice in {text!r}")
    return out


@dataclass(frozen=True)
class Settings:
    """What fixes the pairs and the runs besides the worlds and the configurations."""

    seed: int = 0
    pairs_per_world: int = 15
    min_distance: float = 3.0
    time_limit: float = 120.0
    control_rate: float = 10.0
    resolution: float = 0.05
    explore_seed: int = 0

    def __post_init__(self) -> None:
        if self.pairs_per_world < 1:
            raise ScenarioError(f"--pairs-per-world must be >= 1, got {self.pairs_per_world}")
        if not self.min_distance > 0:
            raise ScenarioError(f"--min-distance must be > 0, got {self.min_distance}")
        if not self.time_limit > 0:
            raise ScenarioError(f"--time-limit must be > 0, got {self.time_limit}")


@dataclass(frozen=True)
class Pair:
    """One start/goal pair and the seed of its runs (the same for every configuration)."""

    index: int
    start: tuple[float, float, float]
    goal: tuple[float, float]
    seed: int


@dataclass(frozen=True)
class WorldPairs:
    """A world of the benchmark and its pairs."""

    world: str
    category: str
    world_seed: int
    split: str
    world_sha256: str
    pairs: tuple[Pair, ...]

    def to_json(self) -> dict[str, Any]:
        return {
            "world": self.world,
            "category": self.category,
            "world_seed": self.world_seed,
            "split": self.split,
            "world_sha256": self.world_sha256,
            "pairs": [
                {"index": p.index, "start": list(p.start), "goal": list(p.goal), "seed": p.seed}
                for p in self.pairs
            ],
        }


def _sha(doc: Any) -> str:
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()


def world_digest(world: World) -> str:
    """sha256 of the world's ``world.json`` content."""
    return _sha(world.to_dict())


def sample_pairs(
    worlds: Sequence[tuple[str, int]], settings: Settings, robot: RobotSpec = RobotSpec()
) -> tuple[list[WorldPairs], dict[str, World]]:
    """Each world's pairs, sampled from its own generator, and the worlds by name."""
    out, built = [], {}
    for category, wseed in worlds:
        world = generate_world(category, wseed)
        seq = np.random.SeedSequence([settings.seed, zlib.crc32(world.name.encode())])
        sampler_seq, run_seq = seq.spawn(2)
        rng = np.random.default_rng(sampler_seq)
        spec = SamplerSpec(min_distance=settings.min_distance)
        pairs = []
        for i, s in enumerate(run_seq.spawn(settings.pairs_per_world)):
            start, goal = sample_start_goal(world, robot, rng, spec, resolution=settings.resolution)
            pairs.append(Pair(i, start, goal, int(s.generate_state(1)[0])))
        out.append(
            WorldPairs(
                world=world.name,
                category=category,
                world_seed=int(wseed),
                split=world_split(category, wseed),
                world_sha256=world_digest(world),
                pairs=tuple(pairs),
            )
        )
        built[world.name] = world
    return out, built


def pairs_document(world_pairs: Sequence[WorldPairs], settings: Settings) -> dict[str, Any]:
    """``pairs.json``: the sampler's settings and every world's pairs."""
    return {
        "format": FORMAT,
        "seed": settings.seed,
        "pairs_per_world": settings.pairs_per_world,
        "min_distance": settings.min_distance,
        "resolution": settings.resolution,
        "pairs": sum(len(w.pairs) for w in world_pairs),
        "worlds": [w.to_json() for w in world_pairs],
    }


# -- tasks ----------------------------------------------------------------------------------


def _model_digests(config: StackConfig) -> dict[str, str]:
    """sha256 of each learned layer's checkpoint files (config.yml, model.pkl)."""
    out = {}
    for p in config.costmap.plugins:
        if p.type != "learned":
            continue
        from navstack.layers.learned import model_folder

        folder = model_folder(p.params)
        h = hashlib.sha256()
        for name in ("config.yml", "model.pkl"):
            f = folder / name
            h.update(name.encode())
            h.update(f.read_bytes() if f.is_file() else b"<missing>")
        out[p.name] = h.hexdigest()
    return out


def config_document(bench: BenchConfig, config: StackConfig) -> dict[str, Any]:
    """What a configuration's runs depend on: the effective stack config, its checkpoints and
    its map source (not the file's path or comments)."""
    return {
        "stack": dataclasses.asdict(config),
        "models": _model_digests(config),
        "map": bench.map,
    }


@dataclass(frozen=True)
class Task:
    """One configuration driving one world's pairs in order, its memory carried along."""

    config: str
    map: str
    stack: StackConfig
    world: World
    pairs: WorldPairs
    settings: Settings
    robot: RobotSpec
    key: str
    path: str

    @property
    def runs(self) -> int:
        return len(self.pairs.pairs)


def task_key(config_doc: dict, pairs: WorldPairs, settings: Settings, robot: RobotSpec) -> str:
    """The digest a task file is keyed by: everything its records depend on."""
    return _sha(
        {
            "format": TASK_FORMAT,
            "config": config_doc,
            "pairs": pairs.to_json(),
            "settings": dataclasses.asdict(settings),
            "robot": dataclasses.asdict(robot),
            "memory": MEMORY_POLICY,
        }
    )


def task_path(out: Path, config: str, world: str) -> Path:
    return out / TASKS_DIR / config / f"{world}.jsonl"


def make_tasks(
    configs: Sequence[BenchConfig],
    world_pairs: Sequence[WorldPairs],
    worlds: dict[str, World],
    settings: Settings,
    out: Path,
    robot: RobotSpec = RobotSpec(),
) -> list[Task]:
    """Every (configuration, world) task, configuration-major in report order."""
    tasks = []
    for bench in configs:
        stack = bench.load()
        doc = config_document(bench, stack)
        for wp in world_pairs:
            tasks.append(
                Task(
                    config=bench.name,
                    map=bench.map,
                    stack=stack,
                    world=worlds[wp.world],
                    pairs=wp,
                    settings=settings,
                    robot=robot,
                    key=task_key(doc, wp, settings, robot),
                    path=str(task_path(out, bench.name, wp.world)),
                )
            )
    return tasks


class TaskConflict(Exception):
    """A task file exists but belongs to another request (or is not a task file)."""


def load_task(path: str | Path, key: str) -> list[dict] | None:
    """A finished task's records if ``path`` holds them for ``key``; None when there is no
    file; TaskConflict when it holds something else."""
    path = Path(path)
    try:
        lines = path.read_text().splitlines()
    except FileNotFoundError:
        return None
    except OSError as e:
        raise TaskConflict(f"unreadable ({e.strerror})") from None
    try:
        head = json.loads(lines[0])
        records = [json.loads(line) for line in lines[1:]]
        ok = head.get("format") == TASK_FORMAT and len(records) == head["runs"]
    except (IndexError, ValueError, KeyError, AttributeError, TypeError):
        ok = False
    if not ok:
        raise TaskConflict("not a finished benchmark task file")
    if head["key"] != key:
        raise TaskConflict(f"finished for another request (key {head['key'][:12]})")
    return records


def _record(task: Task, rec) -> dict[str, Any]:
    wp = task.pairs
    return {
        "config": task.config,
        "world": wp.world,
        "category": wp.category,
        "world_seed": wp.world_seed,
        "split": wp.split,
        "pair": rec.run,
        **rec.to_json(),
        "wall_s": round(rec.wall_s, 3),
    }


def run_task(task: Task, on_run: Callable[[], None] | None = None) -> list[dict]:
    """Run one task and write its file atomically; returns its records."""
    records, text = compute_task(task, on_run)
    atomic_write(task.path, text)
    return records


def compute_task(task: Task, on_run: Callable[[], None] | None = None) -> tuple[list[dict], str]:
    """Run one task: its records and the text of its file (written by the caller). Torch (the
    learned layer) runs on one thread, so results are the same in a worker, on another machine
    and in this process."""
    t0 = time.perf_counter()
    robot = task.robot
    threads = None
    if any(p.type == "learned" for p in task.stack.costmap.plugins):
        import torch

        threads = torch.get_num_threads()
        torch.set_num_threads(1)
    try:
        occupancy = resolve_map(
            MapSpec(
                source=task.map,
                resolution=task.settings.resolution,
                seed=task.settings.explore_seed,
            ),
            task.world,
            robot,
            Path("."),
        )
        setup = time.perf_counter() - t0
        memory = None
        source = "memory"
        records = []
        for pair in task.pairs.pairs:
            try:
                rec, nav = run_once(
                    world=task.world,
                    occupancy=occupancy,
                    config=task.stack,
                    robot=robot,
                    start=pair.start,
                    goal=pair.goal,
                    seed=pair.seed,
                    run=pair.index,
                    time_limit=task.settings.time_limit,
                    control_rate=task.settings.control_rate,
                    memory=memory,
                    memory_source=source,
                )
                try:
                    memory = nav.snapshot()
                finally:
                    nav.close()
            except NavstackError as e:
                raise ScenarioError(f"{task.path}: pair {pair.index}: {e}") from None
            source = f"memory after pair {pair.index}"
            records.append(_record(task, rec))
            if on_run is not None:
                on_run()
    finally:
        if threads is not None:
            import torch

            torch.set_num_threads(threads)
    head = {
        "format": TASK_FORMAT,
        "key": task.key,
        "config": task.config,
        "world": task.pairs.world,
        "runs": len(records),
        "setup_wall_s": round(setup, 3),
        "wall_s": round(time.perf_counter() - t0, 3),
    }
    lines = [json.dumps(head, sort_keys=True)] + [json.dumps(r, sort_keys=True) for r in records]
    return records, "\n".join(lines) + "\n"


def _remote_task(_shared: Any, task: Task) -> tuple[list[dict], str]:
    """A task on an executor's worker (:mod:`navstack.executor`): the caller writes its file."""
    return compute_task(task)


@dataclass
class BenchmarkRun:
    """What :func:`run_benchmark` did: the records of every task (configuration-major, in
    world order), and how many tasks ran or were found finished."""

    records: list[dict]
    world_pairs: list[WorldPairs]
    configs: list[BenchConfig]
    settings: Settings
    out: Path
    ran: int
    skipped: int
    wall_s: float
    task_walls: dict[str, dict[str, float]]


def _check_pairs_file(out: Path, doc: dict, overwrite: bool) -> None:
    path = out / PAIRS_FILE
    if not path.exists() or overwrite:
        return
    try:
        old = json.loads(path.read_text())
    except (OSError, ValueError):
        old = None
    if old == doc:
        return
    if isinstance(old, dict) and old.get("format") == FORMAT:
        what = (
            f"other pairs (seed {old.get('seed')}, {old.get('pairs_per_world')} per world, "
            f"{len(old.get('worlds') or [])} worlds)"
        )
    else:
        what = "a file that is not a benchmark's pairs"
    raise ScenarioError(
        f"{path}: holds {what}, not this request's (seed {doc['seed']}, "
        f"{doc['pairs_per_world']} per world, {len(doc['worlds'])} worlds); refusing to mix: "
        "pass --overwrite to replace them, or choose another --out"
    )


def run_benchmark(
    configs: Sequence[BenchConfig],
    worlds: Sequence[tuple[str, int]],
    out: str | Path,
    settings: Settings = Settings(),
    *,
    workers: int = 2,
    executor: ExecutorSpec | None = None,
    overwrite: bool = False,
    progress: bool = True,
    robot: RobotSpec = RobotSpec(),
) -> BenchmarkRun:
    """Sample (or find) the pairs, run every unfinished task, and gather all records.

    Tasks run on ``executor`` (default: a local pool of ``workers`` processes); the task files
    are written here, as each task finishes, and are the same on any executor. ``overwrite``
    redoes every task of this request and replaces ``pairs.json`` (only those files); without
    it a file of another request is refused before anything runs.
    """
    if executor is None:
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ScenarioError(f"--workers must be a positive integer, got {workers!r}")
        executor = ExecutorSpec(kind="local", workers=workers)
    t0 = time.perf_counter()
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ScenarioError(f"{out}: output path exists and is not a directory")
    world_pairs, built = sample_pairs(worlds, settings, robot)
    doc = pairs_document(world_pairs, settings)
    _check_pairs_file(out, doc, overwrite)
    tasks = make_tasks(configs, world_pairs, built, settings, out, robot)
    done: dict[int, list[dict]] = {}
    conflicts = []
    for i, t in enumerate(tasks):
        if overwrite:
            continue
        try:
            recs = load_task(t.path, t.key)
        except TaskConflict as e:
            conflicts.append(f"{t.path}: {e}")
            continue
        if recs is not None:
            done[i] = recs
    if conflicts:
        more = f" (and {len(conflicts) - 1} more task files)" if len(conflicts) > 1 else ""
        raise ScenarioError(
            f"{conflicts[0]}{more}; refusing to mix: pass --overwrite to redo them, or choose "
            "another --out"
        )
    atomic_write(out / PAIRS_FILE, json.dumps(doc, indent=1, sort_keys=True) + "\n")
    todo = [i for i in range(len(tasks)) if i not in done]
    skipped = len(done)
    # The longest tasks first (the learned layer segments the map every run).
    todo.sort(key=lambda i: (not _learns(tasks[i]), -tasks[i].runs, i))
    _run_tasks(tasks, todo, done, executor, progress)
    records = [r for i in range(len(tasks)) for r in done[i]]
    walls: dict[str, dict[str, float]] = {}
    for t in tasks:
        w = walls.setdefault(t.config, {"tasks_wall_s": 0.0, "setup_wall_s": 0.0})
        head = _task_head(Path(t.path))
        w["tasks_wall_s"] += head.get("wall_s", 0.0)
        w["setup_wall_s"] += head.get("setup_wall_s", 0.0)
    return BenchmarkRun(
        records=records,
        world_pairs=world_pairs,
        configs=list(configs),
        settings=settings,
        out=out,
        ran=len(todo),
        skipped=skipped,
        wall_s=time.perf_counter() - t0,
        task_walls=walls,
    )


def _learns(task: Task) -> bool:
    return any(p.type == "learned" for p in task.stack.costmap.plugins)


def _task_head(path: Path) -> dict:
    try:
        with path.open() as f:
            return json.loads(f.readline())
    except (OSError, ValueError):
        return {}


def _run_tasks(
    tasks: list[Task],
    todo: list[int],
    done: dict[int, list[dict]],
    executor: ExecutorSpec,
    progress: bool,
) -> None:
    from tqdm import tqdm

    total = sum(t.runs for t in tasks)
    bar = tqdm(
        total=total,
        initial=total - sum(tasks[i].runs for i in todo),
        unit="run",
        desc="nav benchmark",
        disable=not progress,
        dynamic_ncols=True,
    )
    try:
        if executor.kind == "local" and (executor.workers == 1 or len(todo) <= 1):
            for i in todo:
                bar.set_postfix_str(f"{tasks[i].config} {tasks[i].pairs.world}", refresh=False)
                done[i] = run_task(tasks[i], on_run=lambda: bar.update(1))
            return
        for k, (records, text) in fan_out(_remote_task, [tasks[i] for i in todo], spec=executor):
            i = todo[k]
            atomic_write(tasks[i].path, text)
            done[i] = records
            bar.update(tasks[i].runs)
            bar.set_postfix_str(f"{tasks[i].config} {tasks[i].pairs.world}", refresh=False)
    finally:
        bar.close()


# -- aggregation ----------------------------------------------------------------------------


def _r(x: float | None, nd: int = 4) -> float | None:
    return None if x is None else round(float(x), nd)


def summarize_runs(records: Sequence[dict]) -> dict[str, Any]:
    """The figures of a group of runs: success rate, collisions per run, share of runs with a
    collision, mean time to goal (successful runs; None without one), mean time and path over
    all runs, and the failure reasons (gave_up reasons and time_limit) with their counts."""
    n = len(records)
    ok = [r for r in records if r["reached_goal"]]
    coll = sum(int(r["collisions"]) for r in records)

    def mean(xs: list[float]) -> float | None:
        return float(np.mean(xs)) if xs else None

    return {
        "runs": n,
        "success_rate": _r(len(ok) / n) if n else None,
        "collisions_total": coll,
        "collisions_per_run": _r(coll / n) if n else None,
        "collision_run_share": _r(sum(r["collisions"] > 0 for r in records) / n) if n else None,
        "mean_time_to_goal_s": _r(mean([r["time_s"] for r in ok]), 3),
        "mean_time_s": _r(mean([r["time_s"] for r in records]), 3),
        "mean_path_length_m": _r(mean([r["path_length_m"] for r in records])),
        "failures": dict(
            sorted(Counter(r["reason"] for r in records if not r["reached_goal"]).items())
        ),
    }


def aggregate(records: Sequence[dict], configs: Sequence[str] | None = None) -> dict[str, Any]:
    """Per configuration (in ``configs`` order, else first seen): the figures over all runs,
    per split, per category and per world."""
    order = (
        list(configs) if configs is not None else list(dict.fromkeys(r["config"] for r in records))
    )
    out: dict[str, Any] = {"summary": {}, "by_split": {}, "by_category": {}, "by_world": {}}
    for name in order:
        recs = [r for r in records if r["config"] == name]
        out["summary"][name] = summarize_runs(recs)
        for group, field in (
            ("by_split", "split"),
            ("by_category", "category"),
            ("by_world", "world"),
        ):
            keys = list(dict.fromkeys(r[field] for r in recs))
            out[group][name] = {k: summarize_runs([r for r in recs if r[field] == k]) for k in keys}
    return out


def timings(
    records: Sequence[dict], task_walls: dict[str, dict[str, float]] | None = None
) -> dict[str, Any]:
    """Wall time per configuration: per run (the closed loop with its set-up), and per run
    including each task's map (when the task headers' figures are given)."""
    out = {}
    for name in dict.fromkeys(r["config"] for r in records):
        walls = [r["wall_s"] for r in records if r["config"] == name]
        entry = {
            "runs": len(walls),
            "run_wall_s_mean": _r(np.mean(walls), 3),
            "run_wall_s_total": _r(sum(walls), 1),
        }
        if task_walls and name in task_walls:
            entry["tasks_wall_s_total"] = _r(task_walls[name]["tasks_wall_s"], 1)
            entry["task_wall_s_per_run"] = _r(task_walls[name]["tasks_wall_s"] / len(walls), 3)
        out[name] = entry
    return out


# -- results --------------------------------------------------------------------------------

_COLUMNS = (
    ("runs", "runs", "{}"),
    ("success_rate", "success %", "pct"),
    ("collisions_per_run", "collisions/run", "{:.2f}"),
    ("collision_run_share", "runs with collision %", "pct"),
    ("mean_time_to_goal_s", "time to goal s", "{:.1f}"),
    ("mean_time_s", "mean time s", "{:.1f}"),
    ("mean_path_length_m", "path m", "{:.2f}"),
)


def _cell(value: Any, fmt: str) -> str:
    if value is None:
        return "-"
    if fmt == "pct":
        return f"{100 * value:.1f}"
    return fmt.format(value)


def _failures(f: dict[str, int]) -> str:
    return ", ".join(f"{k} {v}" for k, v in f.items()) or "-"


def _table(rows: list[tuple[list[str], dict]]) -> list[str]:
    """Markdown rows: leading label cells, then the figures of each summary."""
    return [
        "| "
        + " | ".join([*labels, *(_cell(s[k], f) for k, _, f in _COLUMNS), _failures(s["failures"])])
        + " |"
        for labels, s in rows
    ]


def results_document(run: BenchmarkRun, command: str) -> dict[str, Any]:
    """nav_benchmark.json: the request, the figures per configuration, the wall times."""
    agg = aggregate(run.records, [c.name for c in run.configs])
    splits: dict[str, dict[str, int]] = {}
    for wp in run.world_pairs:
        entry = splits.setdefault(wp.split, {"worlds": 0, "pairs": 0})
        entry["worlds"] += 1
        entry["pairs"] += len(wp.pairs)
    return {
        "format": FORMAT,
        "command": command,
        "pairs": sum(len(w.pairs) for w in run.world_pairs),
        "worlds": [w.world for w in run.world_pairs],
        "splits": splits,
        "categories": sorted({w.category for w in run.world_pairs}),
        "settings": dataclasses.asdict(run.settings),
        "memory": MEMORY_POLICY,
        "configs": {
            c.name: {"file": _rel(c.path), "map": c.map, "online_sync": c.online}
            for c in run.configs
        },
        **agg,
        "timings": timings(run.records, run.task_walls),
    }


def _rel(path: str) -> str:
    p = Path(path).resolve()
    try:
        return str(p.relative_to(ROOT))
    except ValueError:
        return str(path)


def _n(count: int, noun: str) -> str:
    return f"{count} {noun}{'' if count == 1 else 's'}"


def format_markdown(doc: dict[str, Any]) -> str:
    """nav_benchmark.md: the command, what was run, the table, per split, wall times."""
    s = doc["settings"]
    split_text = ", ".join(
        f"{k}: {_n(v['pairs'], 'pair')} in {_n(v['worlds'], 'world')}"
        for k, v in doc["splits"].items()
    )
    head = [c for _, c, _ in _COLUMNS]
    lines = [
        "# Navigation benchmark",
        "",
        f"Made by `{doc['command']}`.",
        "",
        f"{_n(doc['pairs'], 'start/goal pair')} in {_n(len(doc['worlds']), 'world')} "
        f"({split_text}; "
        f"categories {', '.join(doc['categories'])}), {s['pairs_per_world']} per world, sampled "
        f"with seed {s['seed']} at least {s['min_distance']:g} m apart; time limit "
        f"{s['time_limit']:g} s per run. Every configuration drives the same pairs; in each "
        "world the robot drives its pairs one after another and keeps its memory (bumper "
        "marks, a fine-tuned network, experience) from run to run.",
        "",
        "| config | " + " | ".join(head) + " | failures |",
        "|---|" + "---:|" * len(head) + "---|",
        *_table([([n], v) for n, v in doc["summary"].items()]),
        "",
        "success: runs that reached the goal; collisions: every bump the simulator counted; "
        "time to goal: successful runs only; mean time and path: all runs; failures: why the "
        "other runs ended (the navigator's reason for giving up, or time_limit).",
        "",
        "Configurations:",
        "",
    ]
    for name, c in doc["configs"].items():
        extra = (
            " with the learned layer's `online: true, online_mode: sync`"
            if c["online_sync"]
            else ""
        )
        where = (
            "the oracle map (every obstacle visible)"
            if c["map"] == "oracle"
            else "the laser exploration map"
        )
        lines.append(f"- `{name}`: `{c['file']}`{extra}, on {where}")
    lines += [
        "",
        "## Per split",
        "",
        "| config | split | " + " | ".join(head) + " | failures |",
        "|---|---|" + "---:|" * len(head) + "---|",
        *_table([([n, k], v) for n, per in doc["by_split"].items() for k, v in per.items()]),
        "",
        "## Wall time",
        "",
        "| config | runs | wall s/run | with map s/run |",
        "|---|---:|---:|---:|",
    ]
    for name, t in doc["timings"].items():
        with_map = t.get("task_wall_s_per_run")
        lines.append(
            f"| {name} | {t['runs']} | {t['run_wall_s_mean']:.2f} | "
            f"{'-' if with_map is None else f'{with_map:.2f}'} |"
        )
    lines += [
        "",
        "wall s/run: one closed-loop run with its navigator set-up (the learned layer segments "
        "the map every run); with map: the tasks' whole time (world map by exploration "
        "included) per run. Measured as the runs were made, possibly in earlier sessions of a "
        "resumed benchmark.",
    ]
    return "\n".join(lines) + "\n"


def format_csv(doc: dict[str, Any]) -> str:
    """nav_benchmark.csv: one row per configuration and split (``all`` first)."""
    reasons = sorted(
        {k for per in doc["by_split"].values() for s in per.values() for k in s["failures"]}
        | {k for s in doc["summary"].values() for k in s["failures"]}
    )
    fields = ["config", "split", *(k for k, _, _ in _COLUMNS), "collisions_total"]
    fields += [f"failures_{k}" for k in reasons]
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(fields)
    for name, s in doc["summary"].items():
        for split, v in [("all", s), *doc["by_split"][name].items()]:
            row = [name, split, *(v[k] for k, _, _ in _COLUMNS), v["collisions_total"]]
            row += [v["failures"].get(k, 0) for k in reasons]
            w.writerow(["" if x is None else x for x in row])
    return buf.getvalue()


def plot_results(doc: dict[str, Any], path: Path) -> None:
    """nav_benchmark.png: success rate and collisions per run per configuration, overall and
    per split."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(doc["summary"])
    groups = ["all", *dict.fromkeys(k for per in doc["by_split"].values() for k in per)]
    width = 0.8 / len(groups)
    fig, axes = plt.subplots(1, 2, figsize=(max(8.0, 2.2 * len(names)), 4.2))
    x = np.arange(len(names))
    for ax, key, label, scale in (
        (axes[0], "success_rate", "success %", 100.0),
        (axes[1], "collisions_per_run", "collisions per run", 1.0),
    ):
        for g, group in enumerate(groups):
            vals = []
            for n in names:
                s = doc["summary"][n] if group == "all" else doc["by_split"][n].get(group)
                v = None if s is None else s[key]
                vals.append(math.nan if v is None else scale * v)
            bars = ax.bar(x + (g - (len(groups) - 1) / 2) * width, vals, width, label=group)
            if group == "all":
                ax.bar_label(bars, fmt="%.1f" if scale == 1.0 else "%.0f", fontsize=7)
        ax.set_xticks(x, names, rotation=20, ha="right")
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylim(0, 105)
    axes[0].legend(fontsize=8, title="split", title_fontsize=8)
    fig.suptitle(f"Navigation benchmark: {doc['pairs']} pairs, {len(doc['worlds'])} worlds")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=120, metadata={"Software": None})
    plt.close(fig)
    atomic_write(path, buf.getvalue())


def write_results(run: BenchmarkRun, results: str | Path, stem: str, command: str) -> list[Path]:
    """Write ``<stem>.md``, ``.csv``, ``.json`` and ``.png`` to ``results``; their paths."""
    results = Path(results)
    doc = results_document(run, command)
    paths = [results / f"{stem}.{ext}" for ext in ("md", "csv", "json", "png")]
    atomic_write(paths[0], format_markdown(doc))
    atomic_write(paths[1], format_csv(doc))
    atomic_write(paths[2], json.dumps(doc, indent=1) + "\n")
    plot_results(doc, paths[3])
    return paths


__all__ = [
    "BUILTIN_CONFIGS",
    "DEFAULT_SPLITS",
    "FORMAT",
    "BenchConfig",
    "BenchmarkRun",
    "Pair",
    "Settings",
    "Task",
    "WorldPairs",
    "aggregate",
    "format_csv",
    "format_markdown",
    "load_task",
    "make_tasks",
    "pairs_document",
    "parse_worlds",
    "plot_results",
    "results_document",
    "run_benchmark",
    "run_task",
    "sample_pairs",
    "select_configs",
    "split_list",
    "split_world_list",
    "summarize_runs",
    "timings",
    "world_split",
]

"""Collision datasets over world splits: one teleport-and-drive job per world (DESIGN.md 6).

``collect`` writes a dataset directory (see ``navstack.learning.dataset``): every world's
explored occupancy map and world.json, the example table, and a manifest. Each world is one
job, labelled by ``sims.driving.collect_world`` and seeded by
``SeedSequence(seed).spawn(worlds)[index]``, so the bytes written do not depend on the number
of workers or the executor (:mod:`navstack.executor`: this process, a local pool, or Ray;
on a cluster of several machines ``out`` must be a path every worker writes to). Local
workers are ``spawn``-context processes, so a script that calls ``collect(..., workers > 1)``
needs the usual ``if __name__ == "__main__":`` guard. A finished
job leaves a part file, so ``resume`` redoes only the worlds an interrupted run did not finish.
The ``navstack collect`` command line is ``sims.collect_cli``.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from navstack.errors import ConfigError, NavstackError
from navstack.executor import ExecutorSpec, fan_out
from navstack.fileio import atomic_write
from navstack.learning.dataset import (
    COLUMNS,
    FORMAT,
    MANIFEST,
    MAP_NAME,
    TABLE_CSV,
    TABLE_NPZ,
    TRUTH_NAME,
    npz_bytes,
    write_dataset,
)
from navstack.learning.metrics import truth_to_grid
from navstack.mapio import save_map
from sims.driving import CollectionParams, WorldExamples, collect_world
from sims.ground_truth import collision_labels
from sims.mapping import explore_world
from sims.worlds import generate_world, split_worlds

PARTS_DIR = ".parts"
WORLD_FILE = "world.json"
#: ``generator`` of the manifest: who wrote the dataset.
GENERATOR = "sims.collection (teleport-and-drive)"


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
    out = Path(job.out)
    world = generate_world(job.category, job.world_seed)
    wdir = out / world.name
    world.save(wdir / WORLD_FILE)
    grid = explore_world(
        world,
        seed=job.world_seed,
        resolution=job.params.resolution,
        robot=job.params.robot,
        params=job.params.exploration,
    )
    save_map(grid, wdir / MAP_NAME)
    save_map(
        truth_to_grid(collision_labels(world, grid.info, job.params.robot), grid.info),
        wdir / TRUTH_NAME,
    )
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
    if not all((wdir / f).is_file() for f in (WORLD_FILE, MAP_NAME, "occupancy.pgm", TRUTH_NAME)):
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
    executor: ExecutorSpec | None = None,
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
    if executor is None:
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise ConfigError(f"collect: --workers must be a positive integer, got {workers!r}")
        executor = ExecutorSpec(kind="local", workers=workers)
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
        executor,
        total=examples,
        done=sum(counts[i] for i in results),
        desc=f"collect {split}",
        progress=progress,
    )
    _finish_dataset(out, split, seed, params, request, [results[i] for i in range(n_w)])
    shutil.rmtree(out / PARTS_DIR, ignore_errors=True)
    return out


def _run_all(
    todo: list[_Job],
    results: dict[int, _Result],
    executor: ExecutorSpec,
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
        for k, r in fan_out(_remote_job, todo, spec=executor):
            results[r.index] = r
            bar.set_postfix_str(r.name, refresh=False)
            bar.update(todo[k].examples)
    finally:
        bar.close()


def _remote_job(_shared: object, job: _Job) -> _Result:
    return _run_job(job)


def _finish_dataset(
    out: Path,
    split: str,
    seed: int,
    params: CollectionParams,
    request: str,
    results: list[_Result],
) -> None:
    """Write the example table and manifest of the finished jobs, in world order."""
    world = np.concatenate(
        [np.full(len(r.examples.labels), i, dtype=np.int64) for i, r in enumerate(results)]
    )
    worlds = [
        {
            "category": r.category,
            "seed": r.world_seed,
            "world": f"{r.name}/{WORLD_FILE}",
            "truth": f"{r.name}/{TRUTH_NAME}",
            "drives": r.examples.drives,
            "timeouts": r.examples.timeouts,
            "driving_time_s": round(r.examples.driving_time, 3),
        }
        for r in results
    ]
    meta = {
        "generator": GENERATOR,
        "canonical_table": TABLE_CSV,
        "split": split,
        "seed": int(seed),
        "world_seeds": [r.world_seed for r in results],
        "drives": sum(r.examples.drives for r in results),
        "driving_time_s": round(sum(r.examples.driving_time for r in results), 3),
        "resolution": params.resolution,
        "columns": list(COLUMNS),
        "params": params.to_dict(),
        "request_sha256": request,
    }
    write_dataset(
        out,
        [r.name for r in results],
        world,
        np.concatenate([r.examples.poses for r in results]),
        np.concatenate([r.examples.labels for r in results]),
        worlds=worlds,
        meta=meta,
    )

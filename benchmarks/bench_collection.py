"""Collection throughput: teleport-and-drive examples per second, extrapolated to 200k.

Target: 200,000 examples (the train split, 34 worlds) in at most 15 minutes on 2 cores.
Runs ``sims.collection.collect`` with 2 workers on a subset of the train worlds with the
per-world example count of the full run (200,000 / 34), so each world costs what it will in
the full run (exploration map + drives), and scales the time by 34 / subset. Also prints the
simulated driving time (paper: 206,532 examples from almost 33 h), the class balance, and the
per-example cost of the exact swept-circle drive against stepping the pymunk simulator (the
baseline, measured in the same run, in one world without the map).

    python benchmarks/bench_collection.py            # subset, ~10 s
    python benchmarks/bench_collection.py --full     # the real 200k train collection
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from sims.collection import collect
from sims.driving import collect_world
from sims.physics import Simulator
from sims.worlds import generate_world, split_worlds

if TYPE_CHECKING:
    from benchmarks.suite import Row

TARGET_EXAMPLES = 200_000
TARGET_SECONDS = 15 * 60
PAPER_EXAMPLES, PAPER_HOURS = 206_532, 33.0


def physics_examples(world, n: int, rng: np.random.Generator) -> tuple[int, float]:
    """Baseline: the same labelling by stepping the simulator (0.1 s steps, dt 0.01)."""
    sim = Simulator(world=world)
    r = sim.robot.radius
    x0, y0 = world.free_point
    count, driving = 0, 0.0
    while count < n:
        x, y = x0 + rng.uniform(-1.5, 1.5), y0 + rng.uniform(-1.5, 1.5)
        th = float(rng.uniform(-math.pi, math.pi))
        if sim.pose_collides(x, y, margin=0.01):
            continue
        sim.set_pose(x, y, th)
        t = 0.0
        while t < 20.0:
            events = sim.step(sim.robot.max_v, 0.0, 0.1)
            t += 0.1
            if events:
                count += 1
                break
            if abs(t - round(t)) < 1e-6:
                px, py, _ = sim.pose
                _ = (px + r * math.cos(th), py + r * math.sin(th))
                rng.uniform(), rng.uniform()
                count += 2
        driving += t
    return count, driving


def subset_worlds(*, full: bool, small: bool = False) -> list[tuple[str, int]]:
    """Train worlds to collect in: all 34 (``full``), the first of each category and one more
    office (6, the default), or the first of two categories only (``small``, the suite's quick
    mode)."""
    train = split_worlds("train")
    if full:
        return list(train)
    first: dict[str, tuple[str, int]] = {}
    for w in train:
        first.setdefault(w[0], w)
    if small:
        return list(first.values())[:2]
    return [*first.values(), train[1]]


def timed_collection(subset: list[tuple[str, int]], *, workers: int) -> tuple[float, int, dict]:
    """(wall seconds, examples, manifest) of collecting the full run's per-world example
    count in ``subset`` (into a temporary folder, dropped afterwards)."""
    per_world = TARGET_EXAMPLES // len(split_worlds("train"))
    examples = (
        TARGET_EXAMPLES if len(subset) == len(split_worlds("train")) else per_world * len(subset)
    )
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        out = collect(
            "train",
            Path(tmp) / "ds",
            examples,
            workers=workers,
            seed=0,
            worlds=subset,
            progress=False,
        )
        wall = time.perf_counter() - t0
        manifest = json.loads((out / "manifest.json").read_text())
    return wall, examples, manifest


def drive_costs(n: int = 3000) -> tuple[float, float]:
    """(swept-circle, stepped-physics) seconds per example in office_0 without the map."""
    world = generate_world("office", 0)
    t0 = time.perf_counter()
    collect_world(world, n, np.random.default_rng(0))
    exact = (time.perf_counter() - t0) / n
    t0 = time.perf_counter()
    got, _ = physics_examples(world, n, np.random.default_rng(0))
    stepped = (time.perf_counter() - t0) / got
    return exact, stepped


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--full", action="store_true", help="collect the whole 200k train set")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()

    train = split_worlds("train")
    per_world = TARGET_EXAMPLES // len(train)
    subset = subset_worlds(full=args.full)
    wall, examples, m = timed_collection(subset, workers=args.workers)

    scale = len(train) / len(subset)
    est = wall * scale
    rate = examples / wall
    hours = m["driving_time_s"] / 3600.0 * TARGET_EXAMPLES / examples
    pos = m["positives"] / examples
    print(
        f"subset: {len(subset)} of {len(train)} train worlds, {examples} examples "
        f"({per_world} per world), {args.workers} workers"
    )
    print(f"  wall {wall:.1f} s -> {rate:.0f} examples/s")
    print(
        f"  extrapolated 200k train collection: {est:.0f} s = {est / 60:.1f} min "
        f"(target <= {TARGET_SECONDS / 60:.0f} min: {'OK' if est <= TARGET_SECONDS else 'MISS'})"
    )
    print(
        f"  simulated driving for 200k: {hours:.1f} h "
        f"(paper: {PAPER_EXAMPLES} examples from ~{PAPER_HOURS:.0f} h, i.e. "
        f"{PAPER_HOURS * 3600 / PAPER_EXAMPLES:.2f} s/example; here "
        f"{m['driving_time_s'] / examples:.2f} s/example)"
    )
    print(
        f"  class balance: {m['positives']} collision ({100 * pos:.1f}%), "
        f"{m['negatives']} free ({100 * (1 - pos):.1f}%); {m['drives']} drives"
    )

    exact, stepped = drive_costs(3000)
    print(
        f"drive cost per example (office_0, no map): swept-circle {1e6 * exact:.0f} us, "
        f"stepped physics {1e6 * stepped:.0f} us -> {stepped / exact:.1f}x faster"
    )


def suite(*, repeats: int, quick: bool) -> list[Row]:
    """Suite rows: collection throughput with 2 workers (2 worlds when ``quick``, else the
    default 6) and its 200k extrapolation, and the per-example drive cost against stepping
    the simulator (1,000 examples quick, else 3,000); medians of ``repeats`` runs."""
    from benchmarks.suite import Row, Target

    train = split_worlds("train")
    subset = subset_worlds(full=False, small=quick)
    walls, examples = [], 0
    for _ in range(max(1, repeats)):
        wall, examples, _m = timed_collection(subset, workers=2)
        walls.append(wall)
    wall = statistics.median(walls)
    est = wall * len(train) / len(subset)
    costs = [drive_costs(1000 if quick else 3000) for _ in range(max(1, repeats))]
    exact = statistics.median(c[0] for c in costs)
    stepped = statistics.median(c[1] for c in costs)
    where = f"{len(subset)} of {len(train)} train worlds, maps included"
    return [
        Row(
            benchmark="collection",
            measure=f"collect() throughput, 2 workers, {where}",
            value=examples / wall,
            unit="examples/s",
            baseline="stepped-physics labelling, 1 process, no map",
            baseline_value=1.0 / stepped,
            better="higher",
            target=Target(">=", TARGET_EXAMPLES / TARGET_SECONDS),
        ),
        Row(
            benchmark="collection",
            measure=f"200k train examples, extrapolated from {len(subset)} worlds",
            value=est / 60.0,
            unit="min",
            target=Target("<=", TARGET_SECONDS / 60.0),
        ),
        Row(
            benchmark="collection",
            measure="drive cost per example, swept circle (office_0, no map)",
            value=1e6 * exact,
            unit="us",
            baseline="stepped pymunk physics",
            baseline_value=1e6 * stepped,
        ),
    ]


if __name__ == "__main__":
    main()

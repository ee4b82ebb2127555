"""Soak: many closed-loop runs in one process, counting crashes, NaNs and memory growth.

Drives ``run_once`` (the simulator and the whole stack) with the baseline config over a
rotation of small procedural worlds with oracle maps, sampled start/goal pairs and a short
time limit, as a robot would run all day. For every run it checks that the record is strict
JSON and every number in it and in the trajectory is finite; any exception is a crash. The
resident memory (VmRSS) is sampled after a warm-up and then every ``--every`` runs; the
baseline is the warm-up figure measured in the same process, and the target is flat memory:
growth from the warm-up to the end below ``--max-growth-mb``.

    python benchmarks/bench_soak.py [--runs 1000] [--time-limit 20] [--worlds 8]

Exit status 1 when a run crashed, held a NaN or memory grew past the bound.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import gc  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
import traceback  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from navstack.config import load_config  # noqa: E402
from navstack.experience import ExperienceStore  # noqa: E402
from sims.robot import RobotSpec  # noqa: E402
from sims.scenario import SamplerSpec, oracle_map, run_once, run_seed  # noqa: E402
from sims.worlds import generate_world  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
BASELINE = ROOT / "configs" / "baseline.yaml"
#: Small rooms first: bathrooms and bedrooms are the smallest categories.
CATEGORIES = ("bathroom", "bedroom", "kitchen", "living_room", "office")


def rss_mb() -> float:
    """Resident memory of this process now (MB), from /proc (ru_maxrss only ever grows)."""
    with open("/proc/self/status", encoding="ascii") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS in /proc/self/status")


def finite(value) -> bool:
    """True when every number in a JSON-like value is finite."""
    if isinstance(value, dict):
        return all(finite(v) for v in value.values())
    if isinstance(value, (list, tuple)):
        return all(finite(v) for v in value)
    if isinstance(value, float):
        return math.isfinite(value)
    return True


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--time-limit", type=float, default=20.0, help="simulated seconds per run")
    ap.add_argument("--worlds", type=int, default=8, help="worlds in the rotation")
    ap.add_argument("--warmup", type=int, default=50, help="runs before the memory baseline")
    ap.add_argument("--every", type=int, default=100, help="runs between memory samples")
    ap.add_argument("--max-growth-mb", type=float, default=30.0)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    config = load_config(BASELINE)
    robot = RobotSpec()
    t0 = time.perf_counter()
    worlds = []
    for k in range(args.worlds):
        world = generate_world(CATEGORIES[k % 2], args.seed + k // 2)
        worlds.append((world, oracle_map(world, 0.05, robot)))
    print(f"{len(worlds)} worlds and oracle maps in {time.perf_counter() - t0:.1f} s")
    rng = np.random.default_rng(args.seed)
    sampler = SamplerSpec(min_distance=2.0)

    from sims.scenario import sample_start_goal

    crashes: list[str] = []
    nans = 0
    outcomes: dict[str, int] = {}
    samples: list[tuple[int, float]] = []
    sim_s = 0.0
    baseline_rss = None
    start_wall = time.perf_counter()
    for i in range(args.runs):
        world, occupancy = worlds[i % len(worlds)]
        try:
            start, goal = sample_start_goal(world, robot, rng, sampler)
            rec, nav = run_once(
                world=world,
                occupancy=occupancy,
                config=config,
                robot=robot,
                start=start,
                goal=goal,
                seed=run_seed(args.seed, i),
                run=i,
                time_limit=args.time_limit,
                control_rate=config.controller.controller_frequency,
                experience=ExperienceStore(),
            )
            nav.close()
            doc = rec.to_json()
            json.dumps(doc, allow_nan=False)
            if not (finite(doc) and np.isfinite(rec.trajectory).all()):
                nans += 1
            outcomes[rec.outcome] = outcomes.get(rec.outcome, 0) + 1
            sim_s += rec.time_s
        except Exception:  # a crash: counted and shown, the soak goes on
            crashes.append(f"run {i} in {world.name}: {traceback.format_exc(limit=3)}")
        del rec, nav
        done = i + 1
        if done == args.warmup or (done > args.warmup and done % args.every == 0):
            gc.collect()
            mb = rss_mb()
            samples.append((done, mb))
            if baseline_rss is None:
                baseline_rss = mb
            print(
                f"run {done:>5}: RSS {mb:7.1f} MB, {len(crashes)} crashes, {nans} NaN, "
                f"{time.perf_counter() - start_wall:6.0f} s",
                flush=True,
            )
    wall = time.perf_counter() - start_wall
    gc.collect()
    end_rss = rss_mb()
    growth = end_rss - (baseline_rss if baseline_rss is not None else end_rss)
    print()
    print(f"runs            {args.runs}")
    print(f"crashes         {len(crashes)}")
    print(f"runs with NaN   {nans}")
    print(f"outcomes        {json.dumps(dict(sorted(outcomes.items())))}")
    print(f"simulated       {sim_s:.0f} s in {wall:.0f} s wall ({sim_s / max(wall, 1e-9):.1f}x)")
    print(
        f"memory (RSS)    {baseline_rss:.1f} MB after {args.warmup} runs (baseline) -> "
        f"{end_rss:.1f} MB after {args.runs}: {growth:+.1f} MB "
        f"(bound {args.max_growth_mb:g} MB)"
    )
    for text in crashes[:5]:
        print(text, file=sys.stderr)
    ok = not crashes and nans == 0 and growth <= args.max_growth_mb
    print("OK" if ok else "FAILED")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())

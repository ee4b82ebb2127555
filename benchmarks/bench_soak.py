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
from collections.abc import Callable  # noqa: E402
from dataclasses import dataclass  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import TYPE_CHECKING  # noqa: E402

import numpy as np  # noqa: E402

from navstack.config import load_config  # noqa: E402
from navstack.experience import ExperienceStore  # noqa: E402
from sims.robot import RobotSpec  # noqa: E402
from sims.scenario import SamplerSpec, oracle_map, run_once, run_seed  # noqa: E402
from sims.worlds import generate_world  # noqa: E402

if TYPE_CHECKING:
    from benchmarks.suite import Row

ROOT = Path(__file__).resolve().parents[1]
BASELINE = ROOT / "configs" / "baseline.yaml"
#: Small rooms first: bathrooms and bedrooms are the smallest categories.
CATEGORIES = ("bathroom", "bedroom", "kitchen", "living_room", "office")
MAX_GROWTH_MB = 30.0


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


@dataclass
class SoakResult:
    """What a soak counted: crashes, runs with NaN, outcomes, simulated and wall seconds, and
    the resident memory after the warm-up (the baseline) and at the end."""

    runs: int
    crashes: list[str]
    nans: int
    outcomes: dict[str, int]
    sim_s: float
    wall_s: float
    baseline_rss: float
    end_rss: float
    warmup: int

    @property
    def growth(self) -> float:
        return self.end_rss - self.baseline_rss


def soak(
    *,
    runs: int,
    time_limit: float,
    worlds: int,
    warmup: int,
    every: int,
    seed: int,
    log: Callable[[str], None] = print,
) -> SoakResult:
    """``runs`` closed-loop runs over a rotation of ``worlds`` small rooms (baseline config,
    oracle maps), sampling memory after ``warmup`` runs and every ``every`` runs after."""
    config = load_config(BASELINE)
    robot = RobotSpec()
    t0 = time.perf_counter()
    rooms = []
    for k in range(worlds):
        world = generate_world(CATEGORIES[k % 2], seed + k // 2)
        rooms.append((world, oracle_map(world, 0.05, robot)))
    log(f"{len(rooms)} worlds and oracle maps in {time.perf_counter() - t0:.1f} s")
    rng = np.random.default_rng(seed)
    sampler = SamplerSpec(min_distance=2.0)

    from sims.scenario import sample_start_goal

    crashes: list[str] = []
    nans = 0
    outcomes: dict[str, int] = {}
    sim_s = 0.0
    baseline_rss = None
    start_wall = time.perf_counter()
    for i in range(runs):
        world, occupancy = rooms[i % len(rooms)]
        rec = nav = None
        try:
            start, goal = sample_start_goal(world, robot, rng, sampler)
            rec, nav = run_once(
                world=world,
                occupancy=occupancy,
                config=config,
                robot=robot,
                start=start,
                goal=goal,
                seed=run_seed(seed, i),
                run=i,
                time_limit=time_limit,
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
        if done == warmup or (done > warmup and done % every == 0):
            gc.collect()
            mb = rss_mb()
            if baseline_rss is None:
                baseline_rss = mb
            log(
                f"run {done:>5}: RSS {mb:7.1f} MB, {len(crashes)} crashes, {nans} NaN, "
                f"{time.perf_counter() - start_wall:6.0f} s"
            )
    wall = time.perf_counter() - start_wall
    gc.collect()
    end_rss = rss_mb()
    return SoakResult(
        runs=runs,
        crashes=crashes,
        nans=nans,
        outcomes=outcomes,
        sim_s=sim_s,
        wall_s=wall,
        baseline_rss=end_rss if baseline_rss is None else baseline_rss,
        end_rss=end_rss,
        warmup=warmup,
    )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--time-limit", type=float, default=20.0, help="simulated seconds per run")
    ap.add_argument("--worlds", type=int, default=8, help="worlds in the rotation")
    ap.add_argument("--warmup", type=int, default=50, help="runs before the memory baseline")
    ap.add_argument("--every", type=int, default=100, help="runs between memory samples")
    ap.add_argument("--max-growth-mb", type=float, default=MAX_GROWTH_MB)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    res = soak(
        runs=args.runs,
        time_limit=args.time_limit,
        worlds=args.worlds,
        warmup=args.warmup,
        every=args.every,
        seed=args.seed,
        log=lambda text: print(text, flush=True),
    )
    print()
    print(f"runs            {res.runs}")
    print(f"crashes         {len(res.crashes)}")
    print(f"runs with NaN   {res.nans}")
    print(f"outcomes        {json.dumps(dict(sorted(res.outcomes.items())))}")
    print(
        f"simulated       {res.sim_s:.0f} s in {res.wall_s:.0f} s wall "
        f"({res.sim_s / max(res.wall_s, 1e-9):.1f}x)"
    )
    print(
        f"memory (RSS)    {res.baseline_rss:.1f} MB after {args.warmup} runs (baseline) -> "
        f"{res.end_rss:.1f} MB after {args.runs}: {res.growth:+.1f} MB "
        f"(bound {args.max_growth_mb:g} MB)"
    )
    for text in res.crashes[:5]:
        print(text, file=sys.stderr)
    ok = not res.crashes and res.nans == 0 and res.growth <= args.max_growth_mb
    print("OK" if ok else "FAILED")
    return 0 if ok else 1


def suite(*, repeats: int, quick: bool) -> list[Row]:
    """Suite rows (only with ``--only soak``): one soak of 20 runs in 2 rooms (quick) or 200
    in 8; crashes and NaN runs, memory growth after the warm-up against the warm-up RSS, and
    the simulated / wall speed. ``repeats`` is not used: a soak is one long run."""
    from benchmarks.suite import Row, Target

    if quick:
        res = soak(runs=20, time_limit=10.0, worlds=2, warmup=5, every=5, seed=0, log=_quiet)
    else:
        res = soak(runs=200, time_limit=20.0, worlds=8, warmup=20, every=20, seed=0, log=_quiet)
    runs = f"{res.runs} runs"
    return [
        Row(
            benchmark="soak",
            measure=f"{runs}: crashed or held a NaN",
            value=float(len(res.crashes) + res.nans),
            unit="runs",
            better=None,
            target=Target("<=", 0.0),
        ),
        Row(
            benchmark="soak",
            measure=f"{runs}: resident memory at the end",
            value=res.end_rss,
            unit="MB",
            baseline=f"RSS after {res.warmup} warm-up runs",
            baseline_value=res.baseline_rss,
            note=f"growth {res.growth:+.1f} MB (bound {MAX_GROWTH_MB:g} MB)",
        ),
        Row(
            benchmark="soak",
            measure=f"{runs}: simulated s / wall s",
            value=res.sim_s / max(res.wall_s, 1e-9),
            unit="x real time",
            better=None,
        ),
    ]


def _quiet(text: str) -> None:
    """The suite's log: progress to stderr, the table stays on stdout."""
    print(text, file=sys.stderr, flush=True)


if __name__ == "__main__":
    raise SystemExit(main())

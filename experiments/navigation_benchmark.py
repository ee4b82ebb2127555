"""Oracle navigation benchmark: does the stack reach its goals when the map shows everything?

Over ``--pairs`` start/goal pairs sampled in the test-split rooms (``split_worlds('test')``,
cycled in order; one ``np.random.default_rng(--seed)`` for all pairs;
``SamplerSpec(min_distance=2.5)``), the robot navigates on the oracle map (the true footprint
of every part it can hit), so a collision or a failure is the stack's fault, not the map's.
This separates navigation quality from the laser's blind spots that the learned layer
addresses. The test suite checks the same with 20 pairs: >= 95 % reached, zero collisions.

    python experiments/navigation_benchmark.py [--pairs 20] [--config configs/baseline.yaml]

Writes ``--out`` (JSON: settings, per-pair records, summary) and prints success rate,
collisions and mean time.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_CONFIG = ROOT / "configs" / "baseline.yaml"
DEFAULT_OUT = ROOT / "experiments" / "results" / "oracle_navigation.json"


def oracle_benchmark(
    *,
    pairs: int = 20,
    config_path: Path = DEFAULT_CONFIG,
    seed: int = 7,
    min_distance: float = 2.5,
    time_limit: float = 120.0,
    split: str = "test",
) -> dict[str, Any]:
    """Run the benchmark; returns settings, one record per pair and the summary."""
    from navstack.config import load_config
    from sims.robot import RobotSpec
    from sims.scenario import SamplerSpec, oracle_map, run_once, sample_start_goal, summarize
    from sims.worlds import generate_world, split_worlds

    config = load_config(config_path)
    robot = RobotSpec()
    worlds = split_worlds(split)
    rng = np.random.default_rng(seed)
    sampler = SamplerSpec(min_distance=min_distance)
    cache: dict[tuple[str, int], tuple[Any, Any]] = {}
    records, rows = [], []
    t0 = time.perf_counter()
    for i in range(pairs):
        key = worlds[i % len(worlds)]
        if key not in cache:
            world = generate_world(*key)
            cache[key] = (world, oracle_map(world, 0.05, robot))
        world, occupancy = cache[key]
        start, goal = sample_start_goal(world, robot, rng, sampler)
        rec, _ = run_once(
            world=world,
            occupancy=occupancy,
            config=config,
            robot=robot,
            start=start,
            goal=goal,
            seed=i,
            run=i,
            time_limit=time_limit,
        )
        records.append(rec)
        rows.append(
            {"world": world.name, "category": key[0], "world_seed": key[1], **rec.to_json()}
        )
        print(
            f"{i:3d} {world.name:<18} {rec.outcome:<10} {rec.reason:<22} "
            f"coll {rec.collisions:2d}  {rec.time_s:6.1f} s  {rec.path_length_m:5.2f} m",
            flush=True,
        )
    summary = summarize(records)
    return {
        "settings": {
            "pairs": pairs,
            "config": str(config_path),
            "split": split,
            "worlds": [f"{c}:{s}" for c, s in worlds],
            "sampler_seed": seed,
            "min_distance": min_distance,
            "time_limit": time_limit,
            "map": "oracle",
        },
        "summary": summary,
        "runs": rows,
        "wall_s": round(time.perf_counter() - t0, 2),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--pairs", type=int, default=20, help="start/goal pairs (default 20)")
    ap.add_argument("--config", type=Path, default=DEFAULT_CONFIG, help="stack config YAML")
    ap.add_argument("--seed", type=int, default=7, help="sampler seed (default 7)")
    ap.add_argument("--min-distance", type=float, default=2.5, help="start-goal distance [m]")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="result JSON")
    args = ap.parse_args(argv)
    if args.pairs < 1:
        ap.error("--pairs must be >= 1")

    from navstack.errors import NavstackError

    try:
        result = oracle_benchmark(
            pairs=args.pairs,
            config_path=args.config,
            seed=args.seed,
            min_distance=args.min_distance,
        )
    except NavstackError as e:
        print(f"navigation_benchmark: error: {e}", file=sys.stderr)
        return 2
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1, sort_keys=True) + "\n")
    s = result["summary"]
    print(
        f"\noracle navigation, {s['runs']} pairs ({args.config.name}): "
        f"success {100 * s['success_rate']:.1f}%, collisions {s['collisions_total']} "
        f"({s['collisions_per_run']:.2f}/run), mean time {s['mean_time_s']:.1f} s, "
        f"mean path {s['mean_path_length_m']:.2f} m  [{result['wall_s']:.1f} s wall]"
    )
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

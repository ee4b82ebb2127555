"""What the learned layer said where the robot bumped: the score bands of a benchmark's bumps.

    python experiments/bump_scores.py [--out out/nav_benchmark_full] [--config learned]

For every bump of one configuration in a navigation-benchmark output folder
(``experiments/nav_benchmark.py --out``), the highest learned-layer score (the bundled model
as ``configs/learned.yaml`` runs it: calibrated, fused with the map) within ``--radius``
(10 cm) of the impact point, on the map the benchmark drove on. A bump where the layer scored
below its graded band was not predicted (model recall); one in the graded band was predicted
but crossed (the planner's choice); one above the lethal threshold met a known obstacle (a
confirmed or relaxed prediction, or the map's). Prints the shares and writes
``<out>/bump_scores_<config>.json``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out", default="out/nav_benchmark_full")
    ap.add_argument("--config", default="learned")
    ap.add_argument("--stack", default=str(common.ROOT / "configs" / "learned.yaml"))
    ap.add_argument("--radius", type=float, default=0.10)
    args = ap.parse_args(argv)

    from navstack.config import build_costmap, load_config
    from navstack.layers.learned import LearnedLayer
    from sims.benchmark import Settings
    from sims.robot import RobotSpec
    from sims.scenario import MapSpec, resolve_map
    from sims.worlds import generate_world

    folder = Path(args.out) / "tasks" / args.config
    files = sorted(folder.glob("*.jsonl"))
    if not files:
        raise SystemExit(f"{folder}: no task files (run experiments/nav_benchmark.py first)")
    stack = load_config(args.stack)
    learned = next(p.params for p in stack.costmap.plugins if p.type == "learned")
    lo = learned.graded_min if learned.graded else learned.threshold
    settings = Settings()
    bands = {"unpredicted": 0, "graded": 0, "lethal": 0}
    per_world = {}
    for f in files:
        records = [json.loads(line) for line in f.read_text().splitlines() if line.strip()]
        points = [p for r in records for p in (r.get("collision_points") or [])]
        if not points:
            continue
        cat, _, seed = f.stem.rpartition("_")
        world = generate_world(cat, int(seed))
        grid = resolve_map(
            MapSpec(
                source="exploration", resolution=settings.resolution, seed=settings.explore_seed
            ),
            world,
            RobotSpec(),
            Path("."),
        )
        lc = build_costmap(stack, grid)
        lc.update()
        layer = next(la for la in lc.layers if isinstance(la, LearnedLayer))
        scores = np.nan_to_num(layer.scores, nan=0.0)
        info = grid.info
        r = int(np.ceil(args.radius / info.resolution))
        counts = dict.fromkeys(bands, 0)
        for x, y in (p[:2] for p in points):
            row, col = info.world_to_cell(np.array([[x, y]]))[0]
            win = scores[max(0, row - r) : row + r + 1, max(0, col - r) : col + r + 1]
            s = float(win.max()) if win.size else 0.0
            band = "lethal" if s > learned.threshold else "graded" if s >= lo else "unpredicted"
            counts[band] += 1
        for k, v in counts.items():
            bands[k] += v
        per_world[f.stem] = counts
    total = sum(bands.values())
    doc = {
        "config": args.config,
        "bumps": total,
        "bands": bands,
        "per_world": per_world,
        "graded_from": lo,
        "threshold": learned.threshold,
        "radius": args.radius,
    }
    (Path(args.out) / f"bump_scores_{args.config}.json").write_text(json.dumps(doc, indent=1))
    print(
        f"{args.config}: {total} bumps; within {args.radius:.2f} m the layer scored "
        f"below {lo:g} at {100 * bands['unpredicted'] / max(total, 1):.0f} %, "
        f"{lo:g}-{learned.threshold:g} at {100 * bands['graded'] / max(total, 1):.0f} %, "
        f"above {learned.threshold:g} at {100 * bands['lethal'] / max(total, 1):.0f} %"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

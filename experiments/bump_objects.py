"""What the robot bumped into: each bump of a navigation benchmark by what the map shows of it.

    python experiments/bump_objects.py [--out out/nav_benchmark] [--configs bumper learned]

For every bump of each configuration in a navigation-benchmark output folder
(``experiments/nav_benchmark.py --out``), the part of the world it met (the robot-height
part nearest the impact point) and what a 2D laser map can show of that object:

- ``seen``: the part itself is in the laser's plane (a wall, a cabinet's side): the map has it;
- ``hidden part``: a part the laser misses of an object it sees elsewhere (a table top over
  its legs, a seat over its column): what the learned layer predicts from the map;
- ``nothing seen``: an object with no part in the laser's plane at all (a low bed, a platform,
  an ottoman, a wall-hung cabinet): no map-only model can know it is there;
- ``glass``: a transparent part (a glass wall, partition or door leaf).

A bump on an object already bumped in the same run is a *repeat*; the first one is a *first
contact*. The learned layer can only ever remove bumps of the ``hidden part`` class (and, by
recognising the gap a glass pane leaves, some of ``glass``); the others bound what any
prediction from the map can gain. Writes ``<stem>.{json,md}`` to ``--results``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path
from typing import TYPE_CHECKING

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common

if TYPE_CHECKING:
    from sims.robot import RobotSpec
    from sims.world import World

CLASSES = ("seen", "hidden part", "nothing seen", "glass")


def classify(world: World, robot: RobotSpec, x: float, y: float) -> tuple[str, str, str]:
    """(class, object id, part name) of the robot-height part of ``world`` nearest (x, y)."""
    band = (robot.body_z_min, robot.body_z_max)
    best = None
    for i, item in enumerate([None, *world.items]):
        parts = world.walls if item is None else item.parts
        seen = any(p.laser_visible(robot.laser.height) for p in parts)
        for p in parts:
            if not p.robot_collidable(*band):
                continue
            d = p.distance(x, y)
            if best is None or d < best[0]:
                oid = f"wall:{p.name}" if item is None else f"{item.type}#{i - 1}"
                best = (d, oid, p, seen)
    if best is None:
        raise ValueError(f"{world.name}: no part the robot can hit")
    _, oid, part, item_seen = best
    if part.transparent:
        cls = "glass"
    elif part.laser_visible(robot.laser.height):
        cls = "seen"
    else:
        cls = "hidden part" if item_seen else "nothing seen"
    return cls, oid, part.name


def count(folder: Path, config: str) -> dict:
    """Bumps of one configuration's task files by class, first contacts and repeats."""
    from sims.robot import RobotSpec
    from sims.worlds import generate_world

    files = sorted((folder / "tasks" / config).glob("*.jsonl"))
    if not files:
        raise SystemExit(f"{folder / 'tasks' / config}: no task files (run nav_benchmark.py first)")
    robot = RobotSpec()
    bumps, first, runs = Counter(), Counter(), 0
    types = Counter()
    for f in files:
        records = [json.loads(line) for line in f.read_text().splitlines() if line.strip()]
        records = [r for r in records if "outcome" in r]
        runs += len(records)
        if not any(r.get("collision_points") for r in records):
            continue
        world = generate_world(records[0]["category"], int(records[0]["world_seed"]))
        for r in records:
            met = set()
            for x, y, *_ in r.get("collision_points") or []:
                cls, oid, part = classify(world, robot, x, y)
                bumps[cls] += 1
                types[f"{oid.split('#')[0].split(':')[0]} {part}"] += 1
                if oid not in met:
                    met.add(oid)
                    first[cls] += 1
    return {
        "runs": runs,
        "bumps": {c: bumps[c] for c in CLASSES},
        "first_contacts": {c: first[c] for c in CLASSES},
        "by_part": dict(types.most_common()),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out", type=Path, default=Path("out/nav_benchmark"))
    ap.add_argument("--configs", nargs="+", default=["baseline", "bumper", "learned"])
    ap.add_argument("--results", type=Path, default=common.RESULTS)
    ap.add_argument("--stem", default="bump_objects")
    args = ap.parse_args(argv)

    doc = {"out": str(args.out), "configs": {c: count(args.out, c) for c in args.configs}}
    lines = [
        f"# What the robot bumped into ({args.out})",
        "",
        "Bumps per run by what the laser map shows of the object met (first contacts per run "
        "in brackets; the rest are repeats on an object already bumped in that run). "
        "Only `hidden part` bumps are the learned layer's to remove: `seen` parts are in the "
        "map, and of `nothing seen` objects and glass the map shows nothing to predict from.",
        "",
        "| config | runs | all | " + " | ".join(CLASSES) + " |",
        "|---|---:|---:|" + "---:|" * len(CLASSES),
    ]
    for c, v in doc["configs"].items():
        n = max(v["runs"], 1)
        cells = [f"{v['bumps'][k] / n:.3f} ({v['first_contacts'][k] / n:.3f})" for k in CLASSES]
        total = sum(v["bumps"].values())
        lines.append(f"| {c} | {v['runs']} | {total / n:.3f} | " + " | ".join(cells) + " |")
    if "bumper" in doc["configs"]:
        ref = doc["configs"]["bumper"]
        lines.append("")
        for c, v in doc["configs"].items():
            if c == "bumper":
                continue
            parts = []
            for k in ("hidden part", "nothing seen"):
                a, b = v["bumps"][k] / max(v["runs"], 1), ref["bumps"][k] / max(ref["runs"], 1)
                parts.append(f"{k} {100 * a / b:.0f} %" if b else f"{k} -")
            lines.append(f"- {c} against bumper, bumps per run: " + ", ".join(parts))
    lines += ["", f"command: `python experiments/bump_objects.py {' '.join(sys.argv[1:])}`"]
    common.write_results(args.results, args.stem, doc, lines)
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""How much of what the robot can hit does a 2D laser miss? Per room and per category.

For every world of the chosen splits: explore it (``sims.mapping.explore_world``), build the
ground-truth collision labels (``sims.ground_truth.collision_labels``), and count the COLLISION
cells the occupancy map shows as FREE or UNKNOWN (``sims.render.missed_cells``): the part of
the obstacles the learned-collision network must learn. The issue requires at least 15 % in
every generated world (all its rooms together); the script exits 1 when a world falls below
``--min-percent``.

    python experiments/laser_gap.py                      # train val test new, 2 workers
    python experiments/laser_gap.py --splits test --workers 1
    python experiments/laser_gap.py --splits train --worlds-per-category 20 --out /tmp/g.json

Writes ``--out`` (JSON: per world under ``rooms``, per category, overall) and the same path
with ``.md`` (a markdown table), and prints the table.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from dataclasses import asdict, dataclass
from multiprocessing import Pool
from pathlib import Path

SPLITS = ("train", "val", "test", "new")
DEFAULT_OUT = Path("experiments/results/laser_gap.json")


@dataclass(frozen=True)
class RoomGap:
    """One room's figures: COLLISION cells in the ground truth and how many the map misses."""

    split: str
    category: str
    seed: int
    name: str
    collision_cells: int
    missed_cells: int
    missed_unknown: int
    percent_missed: float


def room_gap(job: tuple[str, str, int, int]) -> RoomGap:
    """Explore one world and measure its laser gap (runs in a worker process)."""
    from sims.ground_truth import COLLISION, collision_labels
    from sims.mapping import explore_world
    from sims.render import missed_cells
    from sims.worlds import generate_world

    split, category, seed, explore_seed = job
    world = generate_world(category, seed)
    grid = explore_world(world, seed=explore_seed)
    labels = collision_labels(world, grid.info)
    missed = missed_cells(labels, grid)
    n_coll = int((labels == COLLISION).sum())
    return RoomGap(
        split=split,
        category=category,
        seed=int(seed),
        name=world.name,
        collision_cells=n_coll,
        missed_cells=int(missed.sum()),
        missed_unknown=int((missed & grid.unknown).sum()),
        percent_missed=round(100.0 * float(missed.sum()) / max(n_coll, 1), 2),
    )


def summarise(rooms: list[RoomGap]) -> dict[str, dict]:
    """Per category and overall: rooms, mean / min % missed, the worst room."""
    from sims.worlds import CATEGORIES

    groups = {c: [r for r in rooms if r.category == c] for c in CATEGORIES}
    groups = {c: g for c, g in groups.items() if g}
    groups["overall"] = rooms
    out = {}
    for key, g in groups.items():
        pct = [r.percent_missed for r in g]
        worst = min(g, key=lambda r: r.percent_missed)
        out[key] = {
            "rooms": len(g),
            "mean_percent_missed": round(sum(pct) / len(pct), 2),
            "min_percent_missed": round(min(pct), 2),
            "worst_room": worst.name,
            "pooled_percent_missed": round(
                100.0 * sum(r.missed_cells for r in g) / max(sum(r.collision_cells for r in g), 1),
                2,
            ),
        }
    return out


def markdown(summary: dict[str, dict], below: list[RoomGap], min_percent: float) -> str:
    """The summary as a markdown table, plus the rooms under the threshold."""
    lines = [
        "| category | worlds | mean % missed | min % missed | worst world | pooled % missed |",
        "|---|---:|---:|---:|---|---:|",
    ]
    for key, s in summary.items():
        name = f"**{key}**" if key == "overall" else key
        lines.append(
            f"| {name} | {s['rooms']} | {s['mean_percent_missed']:.1f} | "
            f"{s['min_percent_missed']:.1f} | {s['worst_room']} | "
            f"{s['pooled_percent_missed']:.1f} |"
        )
    lines.append("")
    lines.append(
        "% missed: ground-truth COLLISION cells that the explored occupancy map shows as FREE "
        "or UNKNOWN (sims.render.missed_cells), per world (all its rooms together); pooled = "
        "all worlds' cells together."
    )
    if below:
        lines.append("")
        lines.append(
            f"Worlds under {min_percent:g} %: "
            + ", ".join(f"{r.name} ({r.split}) {r.percent_missed:.1f} %" for r in below)
        )
    else:
        lines.append("")
        lines.append(f"Every world has at least {min_percent:g} % missed.")
    return "\n".join(lines) + "\n"


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--splits", nargs="+", choices=SPLITS, default=list(SPLITS))
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help="JSON path; .md beside it")
    p.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    p.add_argument("--explore-seed", type=int, default=0, help="exploration seed per room")
    p.add_argument("--min-percent", type=float, default=15.0, help="required %% per room")
    p.add_argument(
        "--worlds-per-category",
        type=int,
        metavar="K",
        help="the first K seeds of each category's range instead of the splits' own worlds",
    )
    return p.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    if args.workers < 1:
        print(f"laser_gap: --workers must be >= 1, got {args.workers}", file=sys.stderr)
        return 2
    from sims.worlds import split_worlds

    jobs = [
        (s, c, seed, args.explore_seed)
        for s in args.splits
        for c, seed in split_worlds(s, args.worlds_per_category)
    ]
    t0 = time.perf_counter()
    rooms: list[RoomGap] = []
    if args.workers == 1:
        rooms = [room_gap(j) for j in jobs]
    else:
        # One BLAS thread per worker: the workers are the parallelism.
        os.environ.setdefault("OMP_NUM_THREADS", "1")
        with Pool(args.workers) as pool:
            for r in pool.imap(room_gap, jobs):
                rooms.append(r)
                print(f"  {r.split:<5} {r.name:<16} {r.percent_missed:5.1f} % missed", flush=True)
    seconds = time.perf_counter() - t0
    summary = summarise(rooms)
    below = [r for r in rooms if r.percent_missed < args.min_percent]
    table = markdown(summary, below, args.min_percent)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    payload = {
        "splits": args.splits,
        "worlds_per_category": args.worlds_per_category,
        "explore_seed": args.explore_seed,
        "min_percent": args.min_percent,
        "seconds": round(seconds, 1),
        "summary": summary,
        "below_min": [r.name for r in below],
        "rooms": [asdict(r) for r in rooms],
    }
    args.out.write_text(json.dumps(payload, indent=1) + "\n")
    args.out.with_suffix(".md").write_text(table)
    print(table)
    print(f"{len(rooms)} worlds in {seconds:.0f} s -> {args.out}, {args.out.with_suffix('.md')}")
    return 1 if below else 0


if __name__ == "__main__":
    sys.exit(main())

"""The ``navstack`` command: worlds, scenario runs and the learning pipeline.

This is the one navstack module that may import ``sims``: it is the application shell that
puts the stack in the simulator. Bad input ends with one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from navstack.errors import NavstackError

Handler = Callable[[argparse.Namespace], int]


def _cmd_world(args: argparse.Namespace) -> int:
    from navstack.mapio import save_map
    from sims.ground_truth import collision_labels, labels_to_grid
    from sims.mapping import explore_world
    from sims.render import missed_cells, render_world
    from sims.worlds import generate_world

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    world = generate_world(args.category, args.seed)
    world.save(out / "world.json")
    occupancy = explore_world(world, seed=args.seed, resolution=args.resolution)
    labels = collision_labels(world, occupancy.info)
    save_map(occupancy.classified(), out / "occupancy.yaml")
    save_map(labels_to_grid(labels, occupancy.info), out / "collision.yaml")
    render_world(world, occupancy, labels, out / "world.png")
    n_coll = int((labels == 1).sum())
    missed = int(missed_cells(labels, occupancy).sum())
    print(
        f"{world.name}: {world.width:.2f} x {world.height:.2f} m, {len(world.items)} items; "
        f"{missed}/{n_coll} collision cells ({100 * missed / max(n_coll, 1):.1f}%) "
        f"are free or unknown in the occupancy map"
    )
    print(f"wrote {out}/world.json, occupancy.yaml/.pgm, collision.yaml/.pgm, world.png")
    return 0


def _add_world(sub) -> None:
    from sims.worlds import CATEGORIES, NAMED_WORLDS

    p = sub.add_parser(
        "world",
        help="generate a furnished room, its occupancy map and ground truth",
        description="Generate a procedural room, explore it with the 2D laser and write "
        "world.json, occupancy.yaml/.pgm, collision.yaml/.pgm and world.png.",
    )
    p.add_argument("--category", default="office", choices=CATEGORIES + NAMED_WORLDS)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--resolution", type=float, default=0.05, help="map resolution [m/cell]")
    p.add_argument("--out", default="out/world", help="output directory")
    p.set_defaults(handler=_cmd_world)


def _cmd_run(args: argparse.Namespace) -> int:
    from navstack.config import load_config
    from sims.scenario import format_table, load_scenario, run_scenario

    spec, base = load_scenario(args.scenario)
    config = load_config(args.config) if args.config else None
    out = Path(args.out) if args.out else Path("out") / spec.name
    result = run_scenario(
        spec,
        base=base,
        config=config,
        runs=args.runs,
        seed=args.seed,
        out=out,
        animate=args.animate,
        progress=not args.quiet,
    )
    print(format_table(result.records, result.summary))
    print(f"wrote {out}/runs.jsonl, summary.json, timings.json and run_*.png")
    return 0


def _add_run(sub) -> None:
    p = sub.add_parser(
        "run",
        help="run a navigation scenario in the simulator and count collisions",
        description="Drive the stack through a scenario in the pymunk simulator. Writes "
        "runs.jsonl and summary.json (simulated time and distance only, reproducible), "
        "timings.json (wall clock) and a PNG per run.",
    )
    p.add_argument("scenario", help="scenario YAML, e.g. scenarios/fig1_office.yaml")
    p.add_argument("--config", help="stack config YAML (default: the scenario's 'config')")
    p.add_argument("--runs", type=int, help="number of runs (default: the scenario's)")
    p.add_argument("--seed", type=int, help="scenario seed (default: the scenario's)")
    p.add_argument("--out", help="output directory (default: out/<scenario name>)")
    p.add_argument("--animate", action="store_true", help="also write a GIF per run")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(handler=_cmd_run)


def _cmd_tree(args: argparse.Namespace) -> int:
    from navstack.behavior import build_tree, render_tree

    print(render_tree(build_tree(None)))  # type: ignore[arg-type]
    return 0


def _add_tree(sub) -> None:
    p = sub.add_parser("tree", help="print the navigation behaviour tree")
    p.set_defaults(handler=_cmd_tree)


_COMMANDS: list[Callable] = [_add_world, _add_run, _add_tree]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="navstack",
        description="2D navigation with a learned-collision costmap layer, and its simulator.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in _COMMANDS:
        add(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``navstack`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except NavstackError as e:
        print(f"navstack: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("navstack: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())

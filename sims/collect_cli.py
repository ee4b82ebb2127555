"""The ``navstack collect`` command: its arguments and its handler around ``sims.collection``."""

from __future__ import annotations

import argparse
import json
import os

from navstack.argtypes import bounded_float, seed_int
from navstack.executor import add_executor_arguments, executor_from_args
from navstack.learning.dataset import MANIFEST
from sims.worlds import SPLIT_COUNTS, split_worlds


def add_collect_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``navstack collect``; sets ``handler`` to :func:`run_collect`."""
    parser.add_argument(
        "--split",
        default="train",
        choices=list(SPLIT_COUNTS),
        help="world split to collect in (default train)",
    )
    parser.add_argument("--out", required=True, help="dataset directory to write")
    parser.add_argument(
        "--worlds-per-category",
        type=int,
        metavar="K",
        help="the first K seeds (1-100) of each category's range instead of the split's worlds",
    )
    parser.add_argument(
        "--examples",
        type=int,
        default=200_000,
        help="total examples, shared evenly by the split's worlds (default 200000)",
    )
    add_executor_arguments(
        parser,
        workers=max(os.cpu_count() or 1, 1),
        workers_help="local: worker processes (default: all cores); ray: jobs in flight "
        "(0 = as many as the cluster takes); results do not depend on it",
        executor_help="where the per-world jobs run: a local process pool (default) or Ray "
        "(navstack[ray]; --out must be a path every worker writes to)",
    )
    parser.add_argument("--seed", type=seed_int, default=0, help="collection seed (default 0)")
    parser.add_argument(
        "--resolution",
        type=bounded_float(0.01, 1.0),
        default=0.05,
        help="map resolution [m/cell], 0.01 to 1",
    )
    parser.add_argument(
        "--approach-free",
        type=int,
        default=0,
        metavar="N",
        help="per bump, N free examples at the impact point 2-30 cm earlier on the drive "
        "(default 0: the paper's labels)",
    )
    parser.add_argument(
        "--shell-free",
        type=int,
        default=0,
        metavar="N",
        help="per second of driving, N free points on the front half of the robot's shell, "
        "for drives that graze furniture (default 0)",
    )
    parser.add_argument(
        "--time-cap",
        type=float,
        default=20.0,
        help="seconds of driving without a bump before teleporting (default 20)",
    )
    group = parser.add_mutually_exclusive_group()
    group.add_argument(
        "--overwrite", action="store_true", help="replace a dataset already in --out"
    )
    group.add_argument(
        "--resume",
        action="store_true",
        help="finish an interrupted collection with the same arguments",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.set_defaults(handler=run_collect)


def run_collect(args: argparse.Namespace) -> int:
    """``navstack collect``: collect, then print a one-line summary."""
    from sims.collection import collect  # the simulator only once a command runs
    from sims.driving import CollectionParams

    params = CollectionParams(
        resolution=args.resolution,
        time_cap=args.time_cap,
        approach_free=args.approach_free,
        shell_free=args.shell_free,
    )
    out = collect(
        args.split,
        args.out,
        args.examples,
        executor=executor_from_args(args),
        seed=args.seed,
        overwrite=args.overwrite,
        resume=args.resume,
        worlds=None
        if args.worlds_per_category is None
        else split_worlds(args.split, args.worlds_per_category),
        params=params,
        progress=not args.no_progress,
    )
    m = json.loads((out / MANIFEST).read_text())
    print(
        f"{out}: {m['examples']} examples ({m['positives']} collision, {m['negatives']} free) "
        f"in {len(m['worlds'])} {m['split']} worlds from {m['drives']} drives, "
        f"{m['driving_time_s'] / 3600:.2f} h simulated driving"
    )
    return 0

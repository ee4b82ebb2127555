"""Navigation benchmark: does the robot reach its goals, with how many collisions, how fast?

Samples start/goal pairs in the test and new-environment worlds (``--pairs-per-world`` per
world, at least ``--min-distance`` apart, fixed by ``--seed``; written to ``OUT/pairs.json``)
and drives every configuration over the same pairs: ``baseline``, ``bumper``, ``learned``,
``learned_online`` (the learned layer learning while operating, synchronously) and ``oracle``
(the baseline on a map showing every obstacle). In each world the robot drives its pairs one
after another and keeps its memory from run to run. ``--split val`` gives the validation
pairs, for tuning; the test/new pairs are for reporting only. The core is ``sims.benchmark``.

    python experiments/nav_benchmark.py                              # 14 worlds x 15 pairs
    python experiments/nav_benchmark.py --pairs-per-world 4 --configs baseline,oracle
    python experiments/nav_benchmark.py --split val --config mine=configs/mine.yaml

Each finished (configuration, world) task is written to ``OUT/tasks/<config>/<world>.jsonl``;
a rerun into the same ``--out`` runs only what is missing, and refuses files of another
request unless ``--overwrite``. Writes ``<stem>.md``, ``.csv``, ``.json`` and ``.png`` to
``--results`` (stem ``nav_benchmark``, or ``nav_benchmark_<splits>`` for other splits) and
prints the table. Exit status 2 on bad input (one line naming the file and key).
"""

from __future__ import annotations

import argparse
import re
import shlex
import sys
import time
from pathlib import Path

from navstack.argtypes import positive_int
from navstack.executor import add_executor_arguments

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_RESULTS = ROOT / "experiments" / "results"


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    from sims.benchmark import BUILTIN_CONFIGS, DEFAULT_SPLITS

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument(
        "--split",
        default="+".join(DEFAULT_SPLITS),
        help="splits whose worlds to use, joined by '+' (default test+new; val for tuning)",
    )
    p.add_argument(
        "--worlds",
        help="these worlds instead of the splits': CATEGORY:SEED or CATEGORY_SEED, comma-separated",
    )
    p.add_argument("--pairs-per-world", type=positive_int, default=15, help="default 15")
    p.add_argument("--seed", type=int, default=0, help="pair sampler seed (default 0)")
    p.add_argument("--min-distance", type=float, default=3.0, help="start-goal metres (3.0)")
    p.add_argument("--time-limit", type=float, default=120.0, help="seconds per run (120)")
    p.add_argument(
        "--configs",
        help=f"built-in configurations, comma-separated (default all: {','.join(BUILTIN_CONFIGS)})",
    )
    p.add_argument(
        "--config",
        action="append",
        default=[],
        metavar="NAME=PATH",
        help="add a stack config file as configuration NAME (on the exploration map); repeatable",
    )
    add_executor_arguments(
        p,
        workers=2,
        workers_help="local: processes (default 2, 1 = this process); ray: tasks in flight "
        "(0 = all)",
        executor_help="where tasks run: a local process pool (default) or Ray (navstack[ray])",
    )
    p.add_argument(
        "--stem",
        type=_stem,
        help="results file name (default nav_benchmark, or nav_benchmark_<splits> for other "
        "splits)",
    )
    p.add_argument("--out", type=Path, help="raw task files (default out/<stem>/)")
    p.add_argument(
        "--results", type=Path, default=DEFAULT_RESULTS, help="results folder (experiments/results)"
    )
    p.add_argument(
        "--overwrite",
        action="store_true",
        help="redo every task of this request in --out and replace its pairs.json",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p.parse_args(argv)


def _stem(text: str) -> str:
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", text):
        raise argparse.ArgumentTypeError(f"must be a plain file name, got {text!r}")
    return text


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parse_args(argv)

    from navstack.errors import NavstackError

    try:
        return _run(args, argv)
    except NavstackError as e:
        print(f"nav_benchmark: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(
            "nav_benchmark: interrupted; finished tasks are kept, rerun the same command to resume",
            file=sys.stderr,
        )
        return 130


def _run(args: argparse.Namespace, argv: list[str]) -> int:
    from navstack.executor import executor_from_args
    from sims import benchmark as bm

    splits = bm.split_list(args.split)
    stem = "nav_benchmark" if splits == bm.DEFAULT_SPLITS else "nav_benchmark_" + "_".join(splits)
    if args.stem:
        stem = args.stem
    worlds = bm.parse_worlds(args.worlds) if args.worlds else bm.split_world_list(splits)
    configs = bm.select_configs(
        None if args.configs is None else [c.strip() for c in args.configs.split(",") if c.strip()],
        args.config,
    )
    settings = bm.Settings(
        seed=args.seed,
        pairs_per_world=args.pairs_per_world,
        min_distance=args.min_distance,
        time_limit=args.time_limit,
    )
    out = args.out if args.out is not None else Path("out") / stem
    t0 = time.perf_counter()
    run = bm.run_benchmark(
        configs,
        worlds,
        out,
        settings,
        executor=executor_from_args(args),
        overwrite=args.overwrite,
        progress=not args.quiet,
    )
    command = shlex.join(["python", "experiments/nav_benchmark.py", *argv])
    paths = bm.write_results(run, args.results, stem, command)
    doc = bm.results_document(run, command)
    print(bm.format_markdown(doc))
    if run.skipped:
        print(f"{run.skipped} of {run.skipped + run.ran} tasks were already finished in {out}")
    print(
        f"{len(run.records)} runs ({run.ran} tasks run) in {time.perf_counter() - t0:.0f} s; "
        f"tasks in {out / bm.TASKS_DIR}, pairs in {out / bm.PAIRS_FILE}"
    )
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

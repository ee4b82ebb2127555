"""Scaling: navigation benchmark tasks on 1 and 2 local workers and on a local Ray cluster.

Runs the same batch of navigation-benchmark tasks (``sims.benchmark``: one configuration in
one world, its pairs driven one after another, map exploration included) in this process,
in a local pool of 2 processes and on a local Ray instance with 2 CPUs, and prints each
one's throughput against the one-process baseline measured in the same run. It also
measures the per-task overhead of each executor with tasks that do nothing (scheduling,
pickling, the result's trip back), and from the task time T and the overhead o that the
driver pays for every task in turn predicts the efficiency at N workers as
``(T / N) / (T / N + o)``, stated as a prediction, not a measurement: it ignores the
cluster's network and the start-up paid once per batch (printed beside it).

    python benchmarks/bench_executor.py [--worlds bathroom:200,bedroom:200,...] [--pairs 2]
"""

from __future__ import annotations

import argparse
import os
import platform
import shlex
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING

from navstack.executor import ExecutorSpec, fan_out
from sims import benchmark as bm

if TYPE_CHECKING:
    from benchmarks.suite import Row


def _noop(shared, item):
    return item


def _overhead(spec: ExecutorSpec, n: int) -> tuple[float, float]:
    """(seconds per task, seconds per batch) of tasks that do nothing: the slope and the
    intercept of a batch's wall time between ``n // 10`` and ``n`` tasks (a local pool starts
    its processes once per batch, Ray its workers once per cluster)."""

    def wall(k: int) -> float:
        t0 = time.perf_counter()
        list(fan_out(_noop, range(k), spec=spec))
        return time.perf_counter() - t0

    small = max(n // 10, 2)
    wall(small)  # warm-up: imports, a Ray cluster's workers
    t_small, t_big = wall(small), wall(n)
    per_task = max((t_big - t_small) / (n - small), 0.0)
    return per_task, max(t_small - small * per_task, 0.0)


def _batch(spec: ExecutorSpec, worlds, pairs: int) -> tuple[float, int]:
    configs = bm.select_configs(["baseline"], [])
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        run = bm.run_benchmark(
            configs,
            worlds,
            Path(tmp),
            bm.Settings(pairs_per_world=pairs, time_limit=60.0),
            executor=spec,
            progress=False,
        )
        return time.perf_counter() - t0, len(run.records)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--worlds",
        default="bathroom:200,bathroom:300,bedroom:200,bedroom:300,kitchen:300,office:300",
    )
    ap.add_argument("--pairs", type=int, default=2)
    ap.add_argument("--noop-tasks", type=int, default=200)
    ap.add_argument(
        "--out",
        type=Path,
        default=Path(__file__).resolve().parent / "executor_scaling.md",
        help="also write the table here (default benchmarks/executor_scaling.md)",
    )
    args = ap.parse_args(argv)
    lines: list[str] = []

    def say(text: str = "") -> None:
        print(text)
        lines.append(text)

    worlds = bm.parse_worlds(args.worlds)
    specs = [
        ("1 process", ExecutorSpec(kind="local", workers=1)),
        ("local pool, 2 workers", ExecutorSpec(kind="local", workers=2)),
    ]
    try:
        import ray

        specs.append(("Ray, local, 2 CPUs", ExecutorSpec(kind="ray", workers=2)))
    except ImportError:
        ray = None
        print("(Ray not installed: pip install 'navstack[ray]')", file=sys.stderr)
    rows = []
    base = None
    for name, spec in specs:
        wall, runs = _batch(spec, worlds, args.pairs)
        parallel = spec.workers > 1 or spec.kind == "ray"
        over, start = _overhead(spec, args.noop_tasks) if parallel else (0.0, 0.0)
        tps = len(worlds) / wall
        base = base or tps
        rows.append((name, wall, runs, tps, tps / base, over, start))
    task_s = rows[0][1] / len(worlds)  # one task's time in one process
    say(f"batch: {len(worlds)} tasks (baseline config, {args.pairs} pairs each, map included)")
    say(
        f"{'executor':24s} {'wall s':>8s} {'tasks/s':>8s} {'x 1 process':>12s} "
        f"{'ms/task':>8s} {'s/batch':>8s}"
    )
    for name, wall, _, tps, ratio, over, start in rows:
        say(f"{name:24s} {wall:8.1f} {tps:8.3f} {ratio:12.2f} {1000 * over:8.2f} {start:8.2f}")
    run_s = rows[0][1] / rows[0][2]
    say(
        f"\none task: T = {task_s:.2f} s in one process; one run {run_s:.2f} s (map share included)"
    )
    for name, *_, over, _start in rows[1:]:
        say(f"overhead per task, {name}: {100 * over / run_s:.2f} % of one run")
    for name, *_, over, _start in rows[1:]:
        eff = [(task_s / n) / (task_s / n + over) for n in (8, 64, 512)]
        say(
            f"predicted efficiency, {name}: "
            + ", ".join(
                f"{n} workers {100 * e:.0f} %" for n, e in zip((8, 64, 512), eff, strict=True)
            )
            + f" (overhead {100 * over / task_s:.3f} % of a task)"
        )
    cpu = platform.processor() or platform.machine()
    args.out.write_text(
        "# Executor scaling\n\n`"
        + shlex.join(["python", "benchmarks/bench_executor.py", *(argv or sys.argv[1:])])
        + "`\n\n"
        f"Machine: {os.cpu_count()} CPUs ({cpu}); measured in one run.\n\n```\n"
        + "\n".join(lines)
        + "\n```\n"
    )
    if ray is not None:
        ray.shutdown()
    return 0


def suite(*, repeats: int, quick: bool) -> list[Row]:
    """Suite rows (only with ``--only executor``): tasks/s of one batch on a local pool of 2
    and on local Ray with 2 CPUs (when installed) against one process, median of ``repeats``
    batches each; quick: 2 small worlds, 1 pair each, else the script's 6 worlds, 2 pairs."""
    from benchmarks.suite import Row

    worlds = bm.parse_worlds(
        "bathroom:200,bedroom:200"
        if quick
        else "bathroom:200,bathroom:300,bedroom:200,bedroom:300,kitchen:300,office:300"
    )
    pairs = 1 if quick else 2
    specs = [
        ("1 process", ExecutorSpec(kind="local", workers=1)),
        ("local pool, 2 workers", ExecutorSpec(kind="local", workers=2)),
    ]
    try:
        import ray
    except ImportError:
        ray = None
    else:
        specs.append(("Ray, local, 2 CPUs", ExecutorSpec(kind="ray", workers=2)))
    rates = {}
    try:
        for name, spec in specs:
            walls = [_batch(spec, worlds, pairs)[0] for _ in range(max(1, repeats))]
            rates[name] = len(worlds) / statistics.median(walls)
    finally:
        if ray is not None and ray.is_initialized():
            ray.shutdown()
    what = f"{len(worlds)} benchmark tasks, {pairs} pair(s) each"
    base = rates["1 process"]
    return [
        Row(
            benchmark="executor",
            measure=f"{name}, {what}",
            value=rate,
            unit="tasks/s",
            baseline="1 process",
            baseline_value=base,
            better="higher",
        )
        for name, rate in rates.items()
        if name != "1 process"
    ]


if __name__ == "__main__":
    raise SystemExit(main())

"""Whole-process start-up: ``navstack segment`` on a 100 x 100 map, as a user runs it.

Times, each a fresh process (the median of ``--repeats``): ``navstack segment MAP --out OUT``
with its defaults on a map it has not seen (the bundled student runs, with numpy when the
probe says so: no torch), the same command again (the finished scores come from
``.navstack-cache/`` beside the map), ``--no-cache`` (every call segments), ``--runtime
torch``, and the plain implementation of the paper's method (``benchmarks/plain_segment.py``:
torch, the paper's network, 8 rotated maps). Baselines, measured in the same run: ``python -c
pass``, the floor any command pays, and that plain implementation. Targets (issue 10):
``navstack segment`` with defaults <= 0.6 s, and >= 8x faster than the plain implementation.

    python benchmarks/bench_cli.py [--repeats 3]
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

SIZE = 100


def make_map(folder: Path) -> Path:
    """A 100 x 100 map of the office world as the laser explored it (the CLI's input)."""
    from navstack.grid import GridInfo, OccupancyGrid
    from navstack.mapio import save_map
    from sims.robot import RobotSpec
    from sims.scenario import MapSpec, resolve_map
    from sims.worlds import generate_world

    grid = resolve_map(
        MapSpec(source="exploration", resolution=0.05, seed=0),
        generate_world("office", 0),
        RobotSpec(),
        Path("."),
    )
    data = np.full((SIZE, SIZE), np.nan, np.float32)
    part = grid.data[:SIZE, :SIZE]
    data[: part.shape[0], : part.shape[1]] = part
    path = folder / "map.yaml"
    save_map(OccupancyGrid(GridInfo(0.05, SIZE, SIZE, 0.0, 0.0, 0.0), data), path)
    return path


def _time(cmd: list[str]) -> float:
    # Python's default bytecode caching, as on a user's machine (this one's environment turns
    # it off, which makes every process compile navstack's modules again)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
    env["MPLBACKEND"] = "Agg"
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    return time.perf_counter() - t0


def measure(repeats: int) -> dict[str, float]:
    """Median seconds of each command, each a fresh process."""
    folder = Path(tempfile.mkdtemp(prefix="navstack-bench-cli-"))
    try:
        map_yaml = make_map(folder)
        seg = [sys.executable, "-m", "navstack.cli", "segment", str(map_yaml)]
        out = ["--out", str(folder / "out.yaml")]
        cache = folder / ".navstack-cache"
        plain = [sys.executable, str(Path(__file__).resolve().parent / "plain_segment.py")]
        keys = ("python", "first", "again", "no_cache", "torch", "plain")
        times: dict[str, list[float]] = {k: [] for k in keys}
        _time(seg + out + ["--no-cache"])  # warm-up: bytecode written, files in the page cache
        _time([*plain, str(map_yaml), str(folder / "plain.npy")])
        for _ in range(repeats):
            times["python"].append(_time([sys.executable, "-c", "pass"]))
            shutil.rmtree(cache, ignore_errors=True)
            times["first"].append(_time(seg + out))
            times["again"].append(_time(seg + out))
            times["no_cache"].append(_time([*seg, *out, "--no-cache"]))
            times["torch"].append(_time([*seg, *out, "--no-cache", "--runtime", "torch"]))
            times["plain"].append(_time([*plain, str(map_yaml), str(folder / "plain.npy")]))
        return {k: statistics.median(v) for k, v in times.items()}
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def suite(*, repeats: int, quick: bool):
    """Suite rows: each command's median of max(1, ``repeats``) fresh processes."""
    from benchmarks.suite import Row, Target

    t = measure(max(1, repeats))
    base = "python -c pass"
    target = Target("<=", 0.6)
    return [
        Row(
            "cli",
            f"navstack segment, {SIZE} x {SIZE} map segmented before (defaults: cache beside it)",
            t["again"],
            "s",
            base,
            t["python"],
            target=target,
        ),
        Row(
            "cli",
            f"navstack segment, {SIZE} x {SIZE} map never seen (defaults: the student, numpy)",
            t["first"],
            "s",
            base,
            t["python"],
            target=target,
        ),
        Row(
            "cli",
            f"navstack segment, {SIZE} x {SIZE} map never seen, against the paper's method",
            t["first"],
            "s",
            "plain implementation (torch, paper network, 8 rotated maps; plain_segment.py)",
            t["plain"],
            target=Target(">=", 8.0, "ratio"),
        ),
        Row(
            "cli",
            f"navstack segment --no-cache --runtime torch, {SIZE} x {SIZE} map",
            t["torch"],
            "s",
            "the same with the default runtime (numpy here)",
            t["no_cache"],
        ),
        Row(
            "cli",
            f"navstack segment --no-cache, {SIZE} x {SIZE} map",
            t["no_cache"],
            "s",
            "the same command, map segmented before",
            t["again"],
        ),
    ]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    t = measure(args.repeats)
    print(f"python -c pass: {t['python']:.3f} s (baseline, same run)")
    for key, what in (
        ("first", "navstack segment, map never seen"),
        ("again", "navstack segment, map segmented before"),
        ("no_cache", "navstack segment --no-cache"),
        ("torch", "navstack segment --no-cache --runtime torch"),
        ("plain", "plain implementation of the paper's method (plain_segment.py)"),
    ):
        print(f"{what}: {t[key]:.3f} s ({t[key] / t['python']:.1f}x python start-up)")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    raise SystemExit(main())

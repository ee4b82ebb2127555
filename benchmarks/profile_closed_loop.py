"""Where the closed loop's time goes: one Fig. 1 office run per config, time per component.

For configs/baseline.yaml and configs/learned.yaml, drives ``run_once`` on the explored Fig. 1
map (as ``bench_closed_loop.py`` does), pinned to one core, after one untimed warm-up run (caches;
the learned layer's segmentation of the map), and prints each component's share of the run's
wall time. Times are exclusive: a component's nested calls of another component (the planner
inside a behaviour-tree tick, the learned layer inside a costmap update) count only for the
inner one. Components: physics (``Simulator.step``), laser (``Laser.scan``), costmap update
(``LayeredCostmap.update`` and the layers' hooks, but the learned layer), learned layer (every
``LearnedLayer`` hook), planner (``GridPlanner.plan`` and the path-blocked check), DWA
controller, velocity smoother, behaviour tree (the tick, less the calls above), navigator (the
rest of ``Navigator.step``), other (the simulation loop, records, setup).

    python benchmarks/profile_closed_loop.py [--configs baseline learned] [--cprofile]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import cProfile  # noqa: E402
import functools  # noqa: E402
import pstats  # noqa: E402
import time  # noqa: E402
from collections import defaultdict  # noqa: E402
from collections.abc import Callable, Iterator  # noqa: E402
from contextlib import contextmanager  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

import py_trees  # noqa: E402

import navstack.navigator as navigator_mod  # noqa: E402
from navstack.config import load_config  # noqa: E402
from navstack.costmap import Layer, LayeredCostmap  # noqa: E402
from navstack.layers.learned import LearnedLayer  # noqa: E402
from navstack.navigator import Navigator  # noqa: E402
from navstack.planning.dijkstra import GridPlanner  # noqa: E402
from navstack.planning.dwa import DwaController  # noqa: E402
from navstack.planning.smoother import VelocitySmoother  # noqa: E402
from sims.laser import Laser  # noqa: E402
from sims.mapping import explore_world  # noqa: E402
from sims.physics import Simulator  # noqa: E402
from sims.scenario import load_scenario  # noqa: E402
from sims.worlds import generate_world  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "fig1_office.yaml"
CONFIGS = {
    "baseline": ROOT / "configs" / "baseline.yaml",
    "learned": ROOT / "configs" / "learned.yaml",
}
#: The layer hooks a navigator calls (costmap_2d names); timed on every layer class.
LAYER_HOOKS = (
    "on_pose",
    "on_scan",
    "on_bump",
    "on_map",
    "on_experience",
    "update_bounds",
    "update_costs",
    "poll_model",
    "relax",
)
PARTS = (
    "physics",
    "laser",
    "costmap update",
    "learned layer",
    "planner",
    "DWA controller",
    "velocity smoother",
    "behaviour tree",
    "navigator",
)

#: Exclusive wall seconds per component of the run being timed.
TIMES: dict[str, float] = defaultdict(float)
_STACK: list[list[float]] = []  # per open timed call: [seconds spent in nested timed calls]


def _timed(part: str, fn: Callable) -> Callable:
    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        _STACK.append([0.0])
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            total = time.perf_counter() - t0
            nested = _STACK.pop()[0]
            TIMES[part] += total - nested
            if _STACK:
                _STACK[-1][0] += total

    return wrapper


def _layer_types() -> list[type]:
    """Every Layer subclass imported so far (the configs' layers, once a run has built them)."""
    seen: list[type] = []
    todo = [Layer]
    while todo:
        for sub in todo.pop().__subclasses__():
            if sub not in seen:
                seen.append(sub)
                todo.append(sub)
    return seen


@contextmanager
def instrumented() -> Iterator[None]:
    """The components' calls timed (class attributes, so every instance) inside the block."""
    hooks = [
        (Simulator, "step", "physics"),
        (Laser, "scan", "laser"),
        (Navigator, "step", "navigator"),
        (LayeredCostmap, "update", "costmap update"),
        (GridPlanner, "plan", "planner"),
        (navigator_mod, "path_blocked", "planner"),
        (DwaController, "compute", "DWA controller"),
        (VelocitySmoother, "smooth", "velocity smoother"),
        (py_trees.behaviour.Behaviour, "tick_once", "behaviour tree"),
    ]
    for cls in _layer_types():
        part = "learned layer" if issubclass(cls, LearnedLayer) else "costmap update"
        # only hooks the class itself defines: an inherited one is wrapped on its base
        hooks += [(cls, hook, part) for hook in LAYER_HOOKS if hook in vars(cls)]
    saved = [(owner, attr, getattr(owner, attr)) for owner, attr, _ in hooks]
    for owner, attr, part in hooks:
        setattr(owner, attr, _timed(part, getattr(owner, attr)))
    try:
        yield
    finally:
        for owner, attr, fn in reversed(saved):
            setattr(owner, attr, fn)


def one_run(spec, world, occupancy, config) -> tuple[Any, float]:
    """One closed-loop run, as bench_closed_loop times it: its record and wall seconds."""
    try:
        from benchmarks.bench_closed_loop import closed_loop
    except ImportError:  # run as a script: benchmarks/ itself is on sys.path
        from bench_closed_loop import closed_loop

    return closed_loop(spec, world, occupancy, config)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--configs", nargs="+", choices=sorted(CONFIGS), default=list(CONFIGS))
    ap.add_argument("--cprofile", action="store_true", help="also print a cProfile of each run")
    args = ap.parse_args()
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover - torch is a base dependency
        pass

    spec, _ = load_scenario(SCENARIO)
    world = generate_world("fig1_office", 0)
    occupancy = explore_world(world, seed=spec.map.seed, resolution=spec.map.resolution)
    shares: dict[str, dict[str, float]] = {}
    for name in args.configs:
        config = load_config(CONFIGS[name])
        _, warm = one_run(spec, world, occupancy, config)  # caches, segmentation of the map
        TIMES.clear()
        prof = cProfile.Profile() if args.cprofile else None
        with instrumented():
            if prof is not None:
                prof.enable()
            rec, wall = one_run(spec, world, occupancy, config)
            if prof is not None:
                prof.disable()
        parts = {p: TIMES.get(p, 0.0) for p in PARTS}
        parts["other"] = wall - sum(parts.values())
        shares[name] = {p: t / wall for p, t in parts.items()}
        print(
            f"\n[{name}] Fig. 1 office: {rec.outcome}, {rec.time_s:.1f} sim s in {wall:.3f} wall s "
            f"({rec.time_s / wall:.0f}x real time; warm-up run {warm:.3f} s)"
        )
        for p, t in parts.items():
            print(f"  {p:<18} {t:7.3f} s  {100 * t / wall:5.1f}%")
        if prof is not None:
            pstats.Stats(prof).sort_stats("tottime").print_stats(15)
    if len(shares) > 1:
        names = list(shares)
        print("\n| part | " + " | ".join(names) + " |")
        print("|---|" + "---:|" * len(names))
        for p in (*PARTS, "other"):
            print(f"| {p} | " + " | ".join(f"{100 * shares[n][p]:.1f}%" for n in names) + " |")


if __name__ == "__main__":
    main()

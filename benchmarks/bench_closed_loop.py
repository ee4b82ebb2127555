"""Closed-loop speed: one Fig. 1 office run (simulator + navigator) on one core.

For the baseline and the bumper config, drives the demo's run (``sims.demo.drive_scenario``)
on the explored Fig. 1 map and prints simulated seconds, wall seconds and the real-time
factor (target >= 20x), with a breakdown of the wall time: physics (``Simulator.step``),
laser, and the navigator's ``step``, of which costmap updates, global planning (Dijkstra and
the path-blocked check), the DWA controller and the velocity smoother. The baseline,
measured in the same process: the same commands replayed open loop in a fresh simulator,
i.e. a bare physics-only run of the same simulated duration; the ratio says what the
navigation stack costs on top of the physics. Map exploration is done once beforehand and
reported apart.

    python benchmarks/bench_closed_loop.py [--repeats N] [--profile]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import cProfile  # noqa: E402
import functools  # noqa: E402
import pstats  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from collections import defaultdict  # noqa: E402
from collections.abc import Callable, Iterator  # noqa: E402
from contextlib import contextmanager  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import TYPE_CHECKING, Any  # noqa: E402

import navstack.navigator as navigator_mod  # noqa: E402
from navstack.config import StackConfig, load_config  # noqa: E402
from navstack.costmap import LayeredCostmap  # noqa: E402
from navstack.navigator import Navigator  # noqa: E402
from navstack.planning.dijkstra import GridPlanner  # noqa: E402
from navstack.planning.dwa import DwaController  # noqa: E402
from navstack.planning.smoother import VelocitySmoother  # noqa: E402
from sims.demo import drive_scenario  # noqa: E402
from sims.laser import Laser  # noqa: E402
from sims.mapping import explore_world  # noqa: E402
from sims.physics import Simulator  # noqa: E402
from sims.scenario import load_scenario  # noqa: E402
from sims.worlds import generate_world  # noqa: E402

if TYPE_CHECKING:
    from benchmarks.suite import Row

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "fig1_office.yaml"
CONFIGS = {
    "baseline": ROOT / "configs" / "baseline.yaml",
    "bumper": ROOT / "configs" / "bumper.yaml",
}
#: The suite also drives the learned-collision config (left out of this script's main).
SUITE_CONFIGS = {**CONFIGS, "learned": ROOT / "configs" / "learned.yaml"}
TARGET_RTF = 20.0
#: Issue 10's target for the learned config on one core.
TARGET_RTF_LEARNED = 50.0

#: Accumulated wall seconds and call counts per instrumented function.
TIMES: dict[str, float] = defaultdict(float)
CALLS: dict[str, int] = defaultdict(int)
#: (v, omega, duration) of every physics step of the last closed-loop run, for the replay.
COMMANDS: list[tuple[float, float, float]] = []


def _timed(name: str, fn: Callable, record: bool = False) -> Callable:
    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        if record:
            COMMANDS.append(tuple(args[1:4]))
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            TIMES[name] += time.perf_counter() - t0
            CALLS[name] += 1

    return wrapper


_HOOKS = (
    (Simulator, "step", "physics", True),
    (Laser, "scan", "laser", False),
    (Navigator, "step", "navigator", False),
    (LayeredCostmap, "update", "costmap", False),
    (GridPlanner, "plan", "planner", False),
    (navigator_mod, "path_blocked", "path_blocked", False),
    (DwaController, "compute", "controller", False),
    (VelocitySmoother, "smooth", "smoother", False),
)


def instrument() -> Callable[[], None]:
    """Wrap the hot calls with timers (class attributes, so every instance is timed); returns
    the function that puts the originals back."""
    saved = [(owner, attr, getattr(owner, attr)) for owner, attr, _, _ in _HOOKS]
    for owner, attr, name, record in _HOOKS:
        setattr(owner, attr, _timed(name, getattr(owner, attr), record=record))

    def restore() -> None:
        for owner, attr, fn in saved:
            setattr(owner, attr, fn)

    return restore


@contextmanager
def instrumented() -> Iterator[None]:
    """The hot calls timed (:func:`instrument`) inside the block only."""
    restore = instrument()
    try:
        yield
    finally:
        restore()


def closed_loop(spec, world, occupancy, config: StackConfig) -> tuple[Any, float]:
    """One closed-loop run; returns its record and wall seconds."""
    TIMES.clear()
    CALLS.clear()
    COMMANDS.clear()
    t0 = time.perf_counter()
    rec, nav = drive_scenario(spec, world, occupancy, config)  # the demo's run
    wall = time.perf_counter() - t0
    nav.close()  # stops the layers' background work (the learned layer's fine-tuning)
    return rec, wall


def physics_only(spec, world, commands: list[tuple[float, float, float]]) -> float:
    """Wall seconds of replaying ``commands`` open loop in a fresh simulator (no navigator)."""
    step = Simulator.step.__wrapped__
    t0 = time.perf_counter()
    sim = Simulator(world=world, robot=spec.robot)
    sim.set_pose(*spec.start)
    for v, w, dt in commands:
        step(sim, v, w, dt)
    return time.perf_counter() - t0


def suite(*, repeats: int, quick: bool) -> list[Row]:
    """Suite rows: the Fig. 1 office run's real-time factor (simulated s / wall s) for the
    baseline, bumper and learned configs, pinned to one core, median of ``repeats`` runs
    after one warm-up run each. Baseline and bumper stand beside the physics-only replay of
    their commands; the learned config beside the baseline config measured in this run, and
    its warm-up run, which segments the map, is reported as a row of its own. The planner's
    compiled kernel is loaded first (numba's import and disk cache, once per process), so no
    config's first run pays for it."""
    from benchmarks.suite import Row, Target, one_core
    from navstack.planning.astar import warm_up

    warm_up()

    spec, _ = load_scenario(SCENARIO)
    world = generate_world("fig1_office", 0)
    rows = []
    with one_core():
        occupancy = explore_world(world, seed=spec.map.seed, resolution=spec.map.resolution)
    with one_core(), instrumented():
        rtf: dict[str, float] = {}
        first: dict[str, float] = {}
        for name, path in SUITE_CONFIGS.items():
            config = load_config(path)
            rec, wall = closed_loop(spec, world, occupancy, config)  # warm-up: caches, segmentation
            first[name] = rec.time_s / wall
            walls, phys = [], []
            for _ in range(max(1, repeats)):
                rec, wall = closed_loop(spec, world, occupancy, config)
                walls.append(wall)
                phys.append(physics_only(spec, world, list(COMMANDS)))
            rtf[name] = rec.time_s / statistics.median(walls)
            run = f"[{name}] Fig. 1 office, {rec.outcome}, {rec.time_s:.1f} sim s"
            if name == "learned":
                base, base_rtf = "baseline config, this run", rtf["baseline"]
            else:
                base, base_rtf = (
                    "physics-only replay of its commands",
                    rec.time_s / statistics.median(phys),
                )
            rows.append(
                Row(
                    benchmark="closed_loop",
                    measure=f"{run}, real-time factor",
                    value=rtf[name],
                    unit="x real time",
                    baseline=base,
                    baseline_value=base_rtf,
                    better="higher",
                    target=Target(">=", TARGET_RTF_LEARNED if "learned" in name else TARGET_RTF),
                )
            )
    rows.append(
        Row(
            benchmark="closed_loop",
            measure="[learned] first run, segmenting the map included, real-time factor",
            value=first["learned"],
            unit="x real time",
            baseline="baseline config, first run",
            baseline_value=first["baseline"],
            better="higher",
        )
    )
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=3, help="runs per config (median reported)")
    ap.add_argument("--profile", action="store_true", help="also print a cProfile of one run")
    ap.add_argument("--all-cores", action="store_true", help="do not pin to one core")
    args = ap.parse_args()
    if not args.all_cores and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})

    spec, _ = load_scenario(SCENARIO)
    world = generate_world("fig1_office", 0)
    t0 = time.perf_counter()
    occupancy = explore_world(world, seed=spec.map.seed, resolution=spec.map.resolution)
    explore_s = time.perf_counter() - t0
    print(f"fig1_office: exploration (once, not in the figures below) {explore_s:.2f} s")
    instrument()

    for name, path in CONFIGS.items():
        config = load_config(path)
        walls, phys_walls, breakdowns = [], [], []
        for _ in range(args.repeats):
            rec, wall = closed_loop(spec, world, occupancy, config)
            walls.append(wall)
            breakdowns.append((wall, dict(TIMES), dict(CALLS)))
            phys_walls.append(physics_only(spec, world, list(COMMANDS)))
        wall = statistics.median(walls)
        phys = statistics.median(phys_walls)
        wall_k, times, calls = min(breakdowns, key=lambda b: abs(b[0] - wall))
        sim_s = rec.time_s
        rtf = sim_s / wall
        verdict = "ok" if rtf >= TARGET_RTF else "BELOW TARGET"
        print(
            f"\n[{name}] {rec.outcome} ({rec.reason}), {rec.collisions} collisions, "
            f"{len(COMMANDS)} control cycles"
        )
        print(
            f"  closed loop : {sim_s:6.1f} sim s in {wall:6.3f} wall s -> real-time factor "
            f"{rtf:6.1f}x (target >= {TARGET_RTF:.0f}x: {verdict}; median of {args.repeats})"
        )
        print(
            f"  physics only: {sim_s:6.1f} sim s in {phys:6.3f} wall s -> real-time factor "
            f"{sim_s / phys:6.1f}x; closed loop / physics only = {wall / phys:.2f}"
        )
        print(f"  breakdown of one closed-loop run ({wall_k:.3f} s wall):")
        nav = times.get("navigator", 0.0)
        rows = [
            ("physics (Simulator.step)", "physics", wall_k),
            ("laser (Laser.scan)", "laser", wall_k),
            ("navigator (Navigator.step)", "navigator", wall_k),
            ("  costmap update", "costmap", nav),
            ("  global planner (Dijkstra)", "planner", nav),
            ("  path-blocked check", "path_blocked", nav),
            ("  controller (DWA)", "controller", nav),
            ("  velocity smoother", "smoother", nav),
        ]
        for label, key, whole in rows:
            t = times.get(key, 0.0)
            n = calls.get(key, 0)
            share = 100 * t / whole if whole > 0 else 0.0
            of = "of run" if whole is wall_k else "of nav"
            per = f"{1e3 * t / n:7.3f} ms/call" if n else " " * 15
            print(f"    {label:<28} {t:7.3f} s {share:5.1f}% {of}  {n:5d} calls {per}")
        measured = sum(times.get(k, 0.0) for k in ("physics", "laser", "navigator"))
        print(f"    {'other (setup, loop, records)':<28} {wall_k - measured:7.3f} s")

    if args.profile:
        config = load_config(CONFIGS["baseline"])
        prof = cProfile.Profile()
        prof.enable()
        closed_loop(spec, world, occupancy, config)
        prof.disable()
        print("\ncProfile of one baseline run (top 20 by cumulative time):")
        pstats.Stats(prof).sort_stats("cumulative").print_stats(20)


if __name__ == "__main__":
    main()

"""Cost of building the occupancy map of a 10 x 10 m furnished room on one core.

Target: ``sims.mapping.explore_world`` maps a 10 x 10 m furnished room in at most 10 s on one
core. The room is the procedural office recipe (``sims.worlds.generate_world("office", 0)``)
with its outer size fixed to exactly 10 x 10 m: the generator's office size range is patched
for the call and restored afterwards, so every other draw follows the office recipe.

Prints the best of ``--repeats`` end-to-end ``explore_world`` times and, as the baseline
measured in the same run on the same poses, the time of the laser scans alone (the part that
cannot be avoided); the ratio says what the rest (reachability, counting-model integration)
adds. BLAS/OpenMP threads are set to 1 and the process is pinned to one CPU where the OS
allows it.

    python benchmarks/bench_mapping.py [--seed 0] [--repeats 3]
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from contextlib import contextmanager  # noqa: E402
from typing import TYPE_CHECKING  # noqa: E402

import numpy as np  # noqa: E402

import sims.worlds as worlds  # noqa: E402
from sims.ground_truth import obstacle_cells, reachable_free, world_grid  # noqa: E402
from sims.laser import Laser  # noqa: E402
from sims.mapping import CountingMap, ExplorationParams, exploration_poses, explore_world  # noqa: E402
from sims.physics import Simulator  # noqa: E402
from sims.robot import RobotSpec  # noqa: E402
from sims.world import World  # noqa: E402

if TYPE_CHECKING:
    from benchmarks.suite import Row

TARGET_S = 10.0
SIZE_M = 10.0


@contextmanager
def _office_size(size: float):
    """Temporarily make the office recipe draw an exactly ``size`` x ``size`` m room."""
    old = worlds._ROOM_SIZE["office"]
    worlds._ROOM_SIZE["office"] = ((size, size), (size, size))
    try:
        yield
    finally:
        worlds._ROOM_SIZE["office"] = old


def ten_by_ten_office(seed: int) -> World:
    """A furnished office of exactly 10 x 10 m (office recipe, one partition, ~20 items)."""
    with _office_size(SIZE_M):
        return worlds.generate_world("office", seed)


def _pin_one_core() -> str:
    if hasattr(os, "sched_setaffinity"):
        cpu = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpu})
        return f"pinned to CPU {cpu}"
    return "not pinned (no sched_setaffinity)"


def scans_only(world: World, seed: int) -> tuple[float, float, int]:
    """(scan seconds, integration seconds, poses) on explore_world's own poses."""
    robot = RobotSpec()
    params = ExplorationParams()
    info = world_grid(world, 0.05)
    pose_rng, noise_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    reach = reachable_free(world, info, obstacle_cells(world, info, robot), robot)
    poses = exploration_poses(reach, info, pose_rng, params)
    sim = Simulator(world=world, robot=robot)
    laser = Laser(spec=robot.laser, rng=noise_rng)
    laser.geometry(sim.space)  # explore_world pays this too; keep it out of the scan time
    t0 = time.perf_counter()
    ranges = np.stack([laser.scan(sim.space, tuple(p)).ranges for p in poses])
    t_scan = time.perf_counter() - t0
    cmap = CountingMap(info, miss_margin=params.miss_margin)
    t0 = time.perf_counter()
    for i in range(0, len(poses), params.batch):
        cmap.integrate(
            poses[i : i + params.batch],
            laser.angles,
            ranges[i : i + params.batch],
            robot.laser.range_max,
        )
    t_int = time.perf_counter() - t0
    return t_scan, t_int, len(poses)


def suite(*, repeats: int, quick: bool) -> list[Row]:
    """Suite rows: ``explore_world`` end to end against the laser scans alone on the same
    poses, both pinned to one core, medians of ``repeats`` runs (quick: 1)."""
    from benchmarks.suite import Row, Target, one_core

    world = ten_by_ten_office(0)
    maps, scans = [], []
    n = 0
    with one_core():
        for _ in range(max(1, repeats)):
            t0 = time.perf_counter()
            grid = explore_world(world, seed=0)
            maps.append(time.perf_counter() - t0)
            t_scan, _t_int, n = scans_only(world, seed=0)
            scans.append(t_scan)
            assert grid.meta["exploration_poses"] == n
    return [
        Row(
            benchmark="mapping",
            measure=f"explore_world, {SIZE_M:g} x {SIZE_M:g} m office, one core ({n} scans)",
            value=statistics.median(maps),
            unit="s",
            baseline="laser scans alone, same poses",
            baseline_value=statistics.median(scans),
            target=Target("<=", TARGET_S),
        )
    ]


def main() -> None:
    p = argparse.ArgumentParser(description="occupancy mapping of a 10 x 10 m room, one core")
    p.add_argument("--seed", type=int, default=0, help="office seed of the room")
    p.add_argument("--repeats", type=int, default=3)
    args = p.parse_args()
    pinned = _pin_one_core()
    world = ten_by_ten_office(args.seed)
    n_vis = sum(part.laser_visible(0.30) for part in world.parts())
    print(
        f"room {world.name} patched to {world.width:g} x {world.height:g} m, "
        f"{len(world.items)} items, {n_vis} laser-visible parts; {pinned}"
    )
    best_map = float("inf")
    grid = None
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        grid = explore_world(world, seed=0)
        best_map = min(best_map, time.perf_counter() - t0)
    best_scan, best_int, n = float("inf"), float("inf"), 0
    for _ in range(args.repeats):
        t_scan, t_int, n = scans_only(world, seed=0)
        best_scan, best_int = min(best_scan, t_scan), min(best_int, t_int)
    assert grid is not None and grid.meta["exploration_poses"] == n
    ok = "ok" if best_map <= TARGET_S else "MISSED"
    print(f"explore_world (map, end to end): {best_map:6.2f} s   target <= {TARGET_S:g} s: {ok}")
    print(
        f"baseline, laser scans alone:     {best_scan:6.2f} s   ({n} scans, "
        f"{1e3 * best_scan / n:.2f} ms/scan)"
    )
    print(f"counting-model integration:      {best_int:6.2f} s")
    print(f"map / scans ratio:               {best_map / best_scan:6.2f}")


if __name__ == "__main__":
    main()

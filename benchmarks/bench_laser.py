"""Laser scan cost: vectorised numpy ray cast vs a pymunk segment_query_first loop.

Target (DESIGN.md / task): a 541-beam scan in a furnished room (~150 visible parts) costs at
most 5 ms. Prints ms per scan (median over poses and repeats) for the generated office and a
dense hand-built room, and the speed-up over the pymunk baseline measured in the same run.

    python benchmarks/bench_laser.py
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from sims.geometry import box, cylinder, transform
from sims.laser import Laser
from sims.physics import Simulator
from sims.robot import LaserSpec
from sims.world import Item, World

if TYPE_CHECKING:
    from benchmarks.suite import Row

TARGET_MS = 5.0


def dense_room(seed: int = 0, n_items: int = 45) -> World:
    """A 10 x 8 m room with tables (4 legs), cabinets and stools: ~150 laser-visible parts."""
    rng = np.random.default_rng(seed)
    w, h = 10.0, 8.0
    walls = [
        box("wall_s", w / 2, -0.05, w + 0.2, 0.1, 0.0, 2.5),
        box("wall_n", w / 2, h + 0.05, w + 0.2, 0.1, 0.0, 2.5),
        box("wall_w", -0.05, h / 2, 0.1, h, 0.0, 2.5),
        box("wall_e", w + 0.05, h / 2, 0.1, h, 0.0, 2.5),
    ]
    items = []
    for i in range(n_items):
        pose = (
            rng.uniform(0.5, w - 0.5),
            rng.uniform(0.5, h - 0.5),
            rng.uniform(-math.pi, math.pi),
        )
        if i % 3 == 0:
            local = [
                cylinder(f"t{i}/leg{j}", sx * 0.55, sy * 0.35, 0.02, 0.0, 0.72)
                for j, (sx, sy) in enumerate([(-1, -1), (1, -1), (1, 1), (-1, 1)])
            ]
            local.append(box(f"t{i}/top", 0, 0, 1.2, 0.8, 0.72, 0.75))
        elif i % 3 == 1:
            sx, sy = rng.uniform(0.2, 1.2, size=2)
            local = [
                box(f"c{i}", 0, 0, sx, sy, 0.0, 1.0),
                box(f"c{i}/h", sx / 2, 0, 0.05, 0.1, 0, 1),
            ]
        else:
            local = [
                cylinder(f"s{i}/leg{j}", 0.15 * math.cos(a), 0.15 * math.sin(a), 0.015, 0, 0.45)
                for j, a in enumerate(np.linspace(0, 2 * math.pi, 4, endpoint=False))
            ]
        items.append(Item("bench", pose, [transform(p, *pose) for p in local]))
    return World("dense", "office", seed, w, h, walls, items, (1.0, 1.0))


def per_scan_ms(laser: Laser, sim: Simulator, poses: list, repeats: int) -> float:
    laser.scan(sim, poses[0])  # builds the cached geometry outside the timing
    times = []
    for _ in range(repeats):
        for pose in poses:
            t0 = time.perf_counter()
            laser.scan(sim, pose)
            times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


@dataclass
class LaserTimes:
    """Median ms per scan of the numpy ray cast and of the pymunk loop in one world."""

    visible_parts: int
    beams: int
    numpy_ms: float
    pymunk_ms: float


def measure(world: World, repeats: int = 5) -> LaserTimes:
    """Both ray casts on the same 40 collision-free random poses (seeded), ``repeats`` times."""
    sim = Simulator(world=world)
    rng = np.random.default_rng(0)
    poses = []
    while len(poses) < 40:
        x, y = rng.uniform(0, world.width), rng.uniform(0, world.height)
        if not sim.pose_collides(x, y):
            poses.append((x, y, rng.uniform(-math.pi, math.pi)))
    spec = LaserSpec()
    fast = per_scan_ms(Laser(spec=spec, rng=np.random.default_rng(1)), sim, poses, repeats)
    slow = per_scan_ms(
        Laser(spec=spec, rng=np.random.default_rng(1), method="pymunk"), sim, poses, repeats
    )
    return LaserTimes(len(sim.visible_parts), spec.num_beams, fast, slow)


def bench(name: str, world: World, repeats: int = 5) -> None:
    t = measure(world, repeats)
    print(
        f"{name:<22} visible parts {t.visible_parts:>4}  beams {t.beams}  "
        f"numpy {t.numpy_ms:6.3f} ms/scan  pymunk loop {t.pymunk_ms:6.3f} ms/scan  "
        f"speed-up x{t.pymunk_ms / t.numpy_ms:5.1f}  "
        f"target <= {TARGET_MS:g} ms: {'ok' if t.numpy_ms <= TARGET_MS else 'MISSED'}"
    )


def worlds() -> list[tuple[str, World]]:
    """The two rooms the benchmark scans: the generated office and the dense hand-built room."""
    from sims.worlds import generate_world

    return [
        ("generate_world office 0", generate_world("office", 0)),
        ("dense hand-built room", dense_room()),
    ]


def suite(*, repeats: int, quick: bool) -> list[Row]:
    """Suite rows: ms per scan (median over 40 poses x ``repeats``) against the pymunk loop."""
    from benchmarks.suite import Row, Target

    rows = []
    for name, world in worlds():
        t = measure(world, repeats)
        rows.append(
            Row(
                benchmark="laser",
                measure=f"{t.beams}-beam scan, {name} ({t.visible_parts} visible parts)",
                value=t.numpy_ms,
                unit="ms",
                baseline="pymunk segment_query_first loop",
                baseline_value=t.pymunk_ms,
                target=Target("<=", TARGET_MS),
            )
        )
    return rows


def main() -> None:
    for name, world in worlds():
        bench(name, world)


if __name__ == "__main__":
    main()

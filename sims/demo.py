"""The Fig. 1 demo: the same office run on the laser's map alone and with the learned layer.

On the occupancy map the robot plans under a table whose top its laser never saw and hits
it; with the learned layer (the bundled model) the table footprints are predicted and the
path goes around. Prints collisions per run and writes a side-by-side picture.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from navstack.config import load_config
from navstack.layers.learned import LearnedLayer
from sims.robot import RobotSpec
from sims.scenario import (
    load_scenario,
    resolve_map,
    resolve_world,
    run_once,
    scenario_seeds,
)

REPO = Path(__file__).resolve().parent.parent


def run_demo(
    *,
    scenario: Path = REPO / "scenarios" / "fig1_office.yaml",
    configs: tuple[Path, Path] = (
        REPO / "configs" / "baseline.yaml",
        REPO / "configs" / "learned.yaml",
    ),
    out: Path = Path("out") / "fig1_demo",
) -> dict:
    """Run the scenario once per config; write ``fig1_demo.png`` and return the records."""
    spec, base = load_scenario(scenario)
    world = resolve_world(spec.world, base)
    robot = spec.robot
    occupancy = resolve_map(spec.map, world, robot, base)
    out.mkdir(parents=True, exist_ok=True)
    results = {}
    for path in configs:
        rec, nav = drive_scenario(spec, world, occupancy, load_config(path))
        learned = [layer for layer in nav.costmap.layers if isinstance(layer, LearnedLayer)]
        probs = learned[0].scores if learned else None
        nav.close()
        results[path.stem] = (rec, probs)
    head = f"{'config':<10} {'outcome':<9} {'reason':<22} {'collisions':>10} {'time_s':>7}"
    print(head)
    print("-" * len(head))
    for name, (rec, _) in results.items():
        print(
            f"{name:<10} {rec.outcome:<9} {rec.reason:<22} {rec.collisions:>10} {rec.time_s:>7.1f}"
        )
    render_demo(world, occupancy, results, out / "fig1_demo.png", robot)
    print(f"wrote {out / 'fig1_demo.png'}")
    return {name: rec for name, (rec, _) in results.items()}


def drive_scenario(spec, world, occupancy, config):
    """(record, open navigator) of the scenario's first run (its start, goal and first seed)
    with ``config``, with no memory; ``close()`` the navigator."""
    return run_once(
        world=world,
        occupancy=occupancy,
        config=config,
        robot=spec.robot,
        start=spec.start,
        goal=spec.goal,
        seed=scenario_seeds(spec.seed, 1)[1][0],
        run=0,
        time_limit=spec.time_limit,
        control_rate=spec.control_rate,
    )


def render_demo(world, occupancy, results: dict, path: Path, robot: RobotSpec) -> None:
    """Paper Fig. 1 style: one panel per config, paths and bumps over the map."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sims.render import draw_map, extent

    ext = extent(occupancy.info)
    fig, axes = plt.subplots(1, len(results), figsize=(6.5 * len(results), 5.6))
    axes = np.atleast_1d(axes)
    for ax, (name, (rec, probs)) in zip(axes, results.items(), strict=True):
        draw_map(ax, world, occupancy, robot)
        if probs is not None:
            ax.imshow(
                np.ma.masked_less(np.nan_to_num(probs, nan=0.0), 0.5),
                cmap="Reds",
                vmin=0,
                vmax=1.2,
                origin="lower",
                extent=ext,
                alpha=0.6,
                interpolation="nearest",
            )
        tr = rec.trajectory
        ax.plot(tr[:, 0], tr[:, 1], "-", color="#2ca02c", lw=2.2, label="driven")
        ax.plot(*rec.start[:2], "o", color="#2ca02c", ms=8)
        ax.plot(*rec.goal[:2], "*", color="#ff7f0e", ms=14)
        if rec.collision_points:
            pts = np.asarray(rec.collision_points)
            ax.plot(pts[:, 0], pts[:, 1], "x", color="#d62728", ms=11, mew=2.5, label="bumps")
        ax.set_xlim(ext[0], ext[1])
        ax.set_ylim(ext[2], ext[3])
        ax.set_title(f"{name}: {rec.collisions} collisions, {rec.outcome}")
        ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)

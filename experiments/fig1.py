"""Fig. 1 of the paper in one picture: the Fig. 1 office, the path planned on the occupancy map
and the path planned with the learned layer, what each robot then drove, and the bumps of each.

    python experiments/fig1.py [--config configs/learned.yaml] [--results DIR]

Both robots start from the scenario's start with no memory (``scenarios/fig1_office.yaml``):
the first plan of each (before any bump) is drawn dashed, the driven trajectory solid, bumps as
crosses; under them the occupancy map, the true footprints (the parts the laser misses in
red) and, shaded, the cells the learned layer scores 0.3 and above (its graded band; darker
towards its lethal threshold). Writes
experiments/results/fig1.{png,json,md}.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent


def first_plan(nav, start, goal) -> np.ndarray:
    """The path the navigator would plan from ``start`` before it has moved."""
    nav.set_goal(tuple(goal))
    nav.costmap.update(tuple(start))
    result = nav.planner.plan(nav.costmap.master, np.asarray(start[:2]), np.asarray(goal))
    return result.path if result.ok else np.zeros((0, 2))


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "fig1_office.yaml"))
    ap.add_argument("--baseline", default=str(ROOT / "configs" / "baseline.yaml"))
    ap.add_argument("--config", default=str(ROOT / "configs" / "learned.yaml"))
    ap.add_argument("--results", type=Path, default=ROOT / "experiments" / "results")
    args = ap.parse_args(argv)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from navstack.config import load_config
    from navstack.layers.learned import LearnedLayer
    from navstack.navigator import Navigator
    from navstack.planning.paths import path_length
    from sims.demo import drive_scenario
    from sims.render import draw_map, extent
    from sims.scenario import load_scenario, resolve_map, resolve_world

    spec, base = load_scenario(args.scenario)
    world = resolve_world(spec.world, base)
    robot = spec.robot
    occupancy = resolve_map(spec.map, world, robot, base)
    runs = {}
    scores = None
    for name, path in (("occupancy map", args.baseline), ("learned layer", args.config)):
        config = load_config(path)
        planner_nav = Navigator(config=config, occupancy=occupancy, world_name=world.name)
        plan = first_plan(planner_nav, spec.start, spec.goal)
        learned = [x for x in planner_nav.costmap.layers if isinstance(x, LearnedLayer)]
        if learned:
            scores = (learned[0].scores, learned[0].params.threshold)
        planner_nav.close()
        rec, nav = drive_scenario(spec, world, occupancy, config)
        nav.close()
        runs[name] = (Path(path), plan, rec)

    ext = extent(occupancy.info)
    fig, ax = plt.subplots(figsize=(8.5, 6.8))
    draw_map(ax, world, occupancy, robot)
    if scores is not None:
        s, threshold = scores
        s = np.nan_to_num(s, nan=0.0)
        ax.imshow(
            np.ma.masked_less(np.where(s >= 0.3, np.minimum(s / threshold, 1.0), 0.0), 0.3),
            cmap="Purples", vmin=0, vmax=1.3, origin="lower", extent=ext, alpha=0.55,
            interpolation="nearest",
        )  # fmt: skip
    colours = {"occupancy map": "#d62728", "learned layer": "#1f77b4"}
    doc = {}
    for name, (path, plan, rec) in runs.items():
        c = colours[name]
        if len(plan):
            ax.plot(plan[:, 0], plan[:, 1], "--", color=c, lw=1.6, label=f"{name}: first plan")
        tr = rec.trajectory
        ax.plot(tr[:, 0], tr[:, 1], "-", color=c, lw=2.2, alpha=0.8, label=f"{name}: driven")
        if rec.collision_points:
            p = np.asarray(rec.collision_points)
            ax.plot(p[:, 0], p[:, 1], "x", color=c, ms=11, mew=2.5,
                    label=f"{name}: {rec.collisions} bumps")  # fmt: skip
        doc[name] = {
            "config": str(path.relative_to(ROOT)) if path.is_relative_to(ROOT) else str(path),
            "outcome": rec.outcome,
            "reason": rec.reason,
            "collisions": rec.collisions,
            "time_s": rec.time_s,
            "first_plan_length_m": round(path_length(plan), 3) if len(plan) > 1 else None,
        }
    ax.plot(*spec.start[:2], "o", color="#2ca02c", ms=9)
    ax.plot(*spec.goal[:2], "*", color="#ff7f0e", ms=15)
    ax.set_xlim(ext[0], ext[1])
    ax.set_ylim(ext[2], ext[3])
    ax.set_title("Fig. 1: planned on the laser's map vs with the learned layer")
    ax.legend(loc="lower right", fontsize=7)
    fig.tight_layout()
    args.results.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.results / "fig1.png", dpi=90)
    plt.close(fig)

    command = shlex.join(["python", "experiments/fig1.py", *argv])
    (args.results / "fig1.json").write_text(json.dumps(doc, indent=1, sort_keys=True) + "\n")
    lines = [
        "# Fig. 1: the office, planned on the occupancy map and with the learned layer",
        "",
        "| planned on | first plan m | outcome | collisions | time s |",
        "|---|---:|---|---:|---:|",
    ]
    for name, d in doc.items():
        lines.append(
            f"| {name} (`{d['config']}`) | {d['first_plan_length_m']} | {d['outcome']} "
            f"({d['reason']}) | {d['collisions']} | {d['time_s']:.1f} |"
        )
    plans = [plan for _, plan, _ in runs.values()]
    same = (
        all(len(p) for p in plans)
        and len(plans[0]) == len(plans[1])
        and float(np.abs(plans[0] - plans[1]).max()) < 0.05
    )
    if same:
        lines += [
            "",
            "The two first plans are the same: the learned layer's costs do not make the robot "
            "plan around the table row; it goes round only after its bumps confirm it.",
        ]
    lines += ["", "![Fig. 1](fig1.png)", "", f"command: `{command}`"]
    (args.results / "fig1.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

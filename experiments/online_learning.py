"""Learning while operating: collisions per run and AP over repeated runs in a held-out world.

    python experiments/online_learning.py [--world fig1_office] [--runs 10] [--model DIR]
    python experiments/online_learning.py --weak          # the recorded experiment

The robot runs ``--runs`` navigations in a held-out world (by default the Fig. 1 office, in no
split, between its start and goal; or ``category:seed`` with seeded start/goal pairs), with
the learned layer in ``online: true`` (sync mode, so
the experiment is reproducible): every bump fine-tunes the network, which is swapped in and
re-segments the map; the model carries over from run to run. The bumper layer is NOT kept
between runs, so what carries over is what the network learned. The same pairs are run with
the model frozen (``online: false``) as the baseline. After each run the current network's
AP on that world (against its ground truth) is printed.

With the bundled model the robot rarely bumps in held-out worlds, so there is little to learn.
``--weak`` starts instead from a network trained only on bedrooms and bathrooms (20,000
examples, 2 epochs, collected and trained by this script in about two minutes): it has never
seen a table, like a robot moved to a new kind of room, and has to learn the office's tables
from its own bumps.

Writes experiments/results/online_learning.{json,md,png}.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np

from navstack.config import load_config
from navstack.layers.learned import PAPER_MODEL, LearnedLayer
from navstack.learning.checkpoint import load_checkpoint
from navstack.learning.segmentation import segment_map
from sims.evaluation import map_metrics
from sims.ground_truth import collision_labels
from sims.mapping import explore_world
from sims.robot import RobotSpec
from sims.scenario import SamplerSpec, run_once, sample_start_goal
from sims.worlds import generate_world

ROOT = Path(__file__).resolve().parent.parent


def world_ap(model, grid, gt) -> dict[str, float]:
    """The network's precision, recall and AP on this world's ground truth."""
    return map_metrics(segment_map(grid, model, float(grid.info.resolution)).data, gt)


def with_online(config, online: bool, model_dir: str):
    plugins = []
    for p in config.costmap.plugins:
        if p.type == "learned":
            params = dataclasses.replace(
                p.params, online=online, online_mode="sync", model=model_dir
            )
            p = dataclasses.replace(p, params=params)
        plugins.append(p)
    costmap = dataclasses.replace(config.costmap, plugins=tuple(plugins))
    return dataclasses.replace(config, costmap=costmap)


def series(world, grid, gt, config, pairs, *, label: str) -> list[dict]:
    robot = RobotSpec()
    memory = None
    rows = []
    for i, (start, goal) in enumerate(pairs):
        rec, nav = run_once(
            world=world,
            occupancy=grid,
            config=config,
            robot=robot,
            start=start,
            goal=goal,
            seed=1000 + i,
            run=i,
            time_limit=90.0,
            memory=memory,
        )
        layer = next(la for la in nav.costmap.layers if isinstance(la, LearnedLayer))
        # What carries over is what the network learned and the experience it learned from,
        # not the bumper layer's marks.
        memory = nav.snapshot().only([layer.name])
        metrics = world_ap(layer.model, grid, gt)
        nav.close()
        rows.append(
            {
                "run": i,
                "collisions": rec.collisions,
                "outcome": rec.outcome,
                "reason": rec.reason,
                **metrics,
            }
        )
        print(
            f"{label:>7} run {i:2d}: {rec.collisions:2d} collisions ({rec.outcome:9s}: "
            f"{rec.reason}) "
            f"AP {100 * metrics['ap']:5.1f}  recall {100 * metrics['recall']:5.1f}",
            flush=True,
        )
    return rows


def weak_model(out: Path) -> Path:
    """A network that has never seen a table: bedrooms and bathrooms of the training split."""
    from navstack.learning.dataset import load_dataset
    from navstack.learning.training import TrainParams, train_to_directory
    from sims.collection import collect
    from sims.worlds import split_worlds

    data = out / "weak_data"
    worlds = [(c, s) for c, s in split_worlds("train") if c in ("bedroom", "bathroom")]
    if not (data / "manifest.json").exists():
        collect(
            "train", data, 20_000, workers=2, seed=0, overwrite=True, worlds=worlds, progress=False
        )
    model_dir = out / "weak_model"
    if not (model_dir / "model.pkl").exists():
        train_to_directory(
            load_dataset(data), model_dir, params=TrainParams(epochs=2), progress=False
        )
    return model_dir


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--world", default="fig1_office", help="fig1_office or category:seed")
    ap.add_argument("--runs", type=int, default=10)
    ap.add_argument("--model", default=str(PAPER_MODEL))
    # the paper network's layer settings (threshold 0.5): online learning fine-tunes it
    ap.add_argument("--config", default=str(ROOT / "configs" / "learned_paper_network.yaml"))
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--out", default=str(ROOT / "experiments" / "results" / "online_learning"))
    ap.add_argument("--weak", action="store_true", help="start from a network without tables")
    ap.add_argument("--work", default="out/online_learning", help="folder for the weak model")
    args = ap.parse_args()
    if args.weak:
        args.model = str(weak_model(Path(args.work)))
    if args.world == "fig1_office":
        from sims.worlds import FIG1_GOAL, FIG1_START

        world = generate_world("fig1_office", 0)
        pairs = [(FIG1_START, FIG1_GOAL)] * args.runs
    else:
        cat, seed = args.world.split(":")
        world = generate_world(cat, int(seed))
        rng = np.random.default_rng(args.seed)
        pairs = [
            sample_start_goal(world, RobotSpec(), rng, SamplerSpec(min_distance=3.0))
            for _ in range(args.runs)
        ]
    grid = explore_world(world, seed=world.seed)
    gt = collision_labels(world, grid.info)
    base = load_config(args.config)
    model, _ = load_checkpoint(args.model)
    initial = world_ap(model, grid, gt)
    print(f"{world.name}: initial AP {100 * initial['ap']:.1f}")
    frozen = series(world, grid, gt, with_online(base, False, args.model), pairs, label="frozen")
    online = series(world, grid, gt, with_online(base, True, args.model), pairs, label="online")
    half = args.runs // 2
    summary = {
        "world": world.name,
        "runs": args.runs,
        "frozen": frozen,
        "online": online,
        "collisions_first_half": {
            "frozen": sum(r["collisions"] for r in frozen[:half]),
            "online": sum(r["collisions"] for r in online[:half]),
        },
        "collisions_second_half": {
            "frozen": sum(r["collisions"] for r in frozen[half:]),
            "online": sum(r["collisions"] for r in online[half:]),
        },
        "ap_initial": initial["ap"],
        "ap_first": online[0]["ap"],
        "ap_last": online[-1]["ap"],
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.with_suffix(".json").write_text(json.dumps(summary, indent=1) + "\n")
    lines = [
        f"# Learning while operating in {world.name}",
        "",
        f"AP of the starting network on {world.name}: {100 * initial['ap']:.1f}",
        "",
        "| run | collisions (frozen) | collisions (online) | AP online (after the run) |",
        "|---:|---:|---:|---:|",
    ]
    for f, o in zip(frozen, online, strict=True):
        lines.append(
            f"| {f['run']} | {f['collisions']} | {o['collisions']} | {100 * o['ap']:.1f} |"
        )
    lines.append("")
    lines.append(
        f"command: `python experiments/online_learning.py --world {args.world} --runs {args.runs}"
        + (" --weak`" if args.weak else "`")
    )
    out.with_suffix(".md").write_text("\n".join(lines) + "\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(10, 4))
    runs = [r["run"] for r in online]
    a.plot(runs, np.cumsum([r["collisions"] for r in frozen]), "o-", label="frozen model")
    a.plot(runs, np.cumsum([r["collisions"] for r in online]), "o-", label="online")
    a.set_xlabel("run")
    a.set_ylabel("cumulative collisions")
    a.legend()
    b.plot(runs, [100 * r["ap"] for r in online], "o-", color="#2ca02c")
    b.set_xlabel("run")
    b.set_ylabel(f"AP on {world.name} [%]")
    fig.tight_layout()
    fig.savefig(out.with_suffix(".png"), dpi=90)
    print(json.dumps({k: v for k, v in summary.items() if k not in ("frozen", "online")}))


if __name__ == "__main__":
    main()

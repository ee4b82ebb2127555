"""The paper's Fig. 8 and 9: learning a new office from its own bumps, retrained or online.

    python experiments/fig8.py                        # about 25 minutes on a 2-core machine
    python experiments/fig8.py --smoke --results /tmp/f8   # seconds (CI)

The robot, trained in simulation, is moved to the new-environment office (``--world``, in no
training split: ``office:300``) and collects ``--bumps`` (40) collision examples by driving
into its furniture (the collection drives: teleport, drive straight until a bump; bumps on
walls are not counted, only those more than 8 cm from every wall). Then, as
in the paper (Sec. IV-E), the first 0, 10, 20, 30 and 40 bumps are added ``--copies`` (100)
times to the training set and the network is retrained from scratch; and, as navstack's
learned layer does with ``online: true``, the network is fine-tuned after every bump on the
experience so far (the bumps and the collision-free driving that led to them), starting from
the same simulation-trained network and from the bundled model. Precision and recall at 0.5
and AP of the network on the office's map against its ground truth, beside occupancy only.
Reduced scale: the simulation-trained network is Table I's (``experiments/table1.py``, same
``--per-category/--examples/--epochs``: one cache); the paper retrained 10 epochs on
206,532 examples.

Writes experiments/results/fig8.{json,md,png} and fig9.png (the office's segmented maps after
0, 10 and 40 bumps, retrained).
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import common


def _world(text: str) -> tuple[str, int]:
    cat, _, seed = text.partition(":")
    if not seed.isdigit():
        raise argparse.ArgumentTypeError(f"--world: expected CATEGORY:SEED, got {text!r}")
    return cat, int(seed)


def furniture_bumps(ds, world, clearance: float = 0.08) -> np.ndarray:
    """Indices of the bumps of ``ds`` that hit furniture: impact points more than
    ``clearance`` metres from every wall (the paper drove its robot into the furniture)."""
    import scipy.ndimage as ndi

    from navstack.grid import sample_grid
    from sims.geometry import rasterize

    grid = ds.maps[ds.names[0]]
    info = grid.info
    walls = rasterize(list(world.walls), info)
    dist = ndi.distance_transform_edt(~walls) * info.resolution
    bumps = np.flatnonzero(ds.labels == 1)
    return bumps[sample_grid(dist, info, ds.poses[bumps, :2], outside=0.0) > clearance]


def as_experience(ds, indices: np.ndarray, world: str) -> list:
    """The examples ``indices`` of ``ds`` as the robot's experience records."""
    from navstack.experience import CollisionExample

    out = []
    for (x, y, th), label in zip(ds.poses[indices], ds.labels[indices], strict=True):
        d = (math.cos(th), math.sin(th))
        out.append(
            CollisionExample(
                time=0.0, pose=(x, y, th), point=(x, y), direction=d, label=int(label), world=world
            )
        )
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--world", type=_world, default=("office", 300))
    ap.add_argument("--bumps", type=int, default=40)
    ap.add_argument("--counts", type=int, nargs="+", default=[0, 10, 20, 30, 40])
    ap.add_argument("--copies", type=int, default=100)
    ap.add_argument("--per-category", type=int, default=common.Scale.per_category)
    ap.add_argument("--examples", type=int, default=common.Scale.examples)
    ap.add_argument("--epochs", type=int, default=common.Scale.epochs)
    ap.add_argument("--bundled", default=None, help="navstack's trained paper network (default)")
    ap.add_argument("--smoke", action="store_true", help="tiny data, n = 20, 4 bumps")
    ap.add_argument("--work", default=str(common.WORK))
    ap.add_argument("--results", default=str(common.RESULTS))
    args = ap.parse_args(argv)

    from navstack.layers.learned import PAPER_MODEL
    from navstack.learning.checkpoint import load_checkpoint
    from navstack.learning.online import OnlineParams, fine_tune
    from navstack.learning.segmentation import segment_map
    from navstack.learning.training import TrainParams
    from sims.evaluation import map_metrics

    scale = common.Scale(per_category=args.per_category, examples=args.examples, epochs=args.epochs)
    n, bumps, counts, copies = 60, args.bumps, sorted(set(args.counts)), args.copies
    if args.smoke:
        scale, n, bumps, counts, copies = common.SMOKE, 20, 4, [0, 2, 4], 10
    if max(counts) > bumps or min(counts) < 0:
        ap.error(f"--counts must lie in [0, --bumps = {bumps}]")
    work = Path(args.work)
    bf16 = common.probe_bf16()
    base, cfg, _ = common.base_model(work, scale, "dilated_fcn_lenet", n, bf16=bf16)
    train, train_key = common.training_set(work, scale)
    office = common.collected(
        work,
        "new",
        50 * bumps,
        worlds=[args.world],
        seed=1,
        approach_free=scale.approach_free,
        label="fig8_office",
    )
    name = office.names[0]
    grid, truth = office.maps[name], office.truths[name]
    from sims.worlds import generate_world

    positives = furniture_bumps(office, generate_world(*args.world))
    if len(positives) < bumps:
        raise SystemExit(f"fig8: {name} gave only {len(positives)} furniture bumps; lower --bumps")
    bump_at = positives[:bumps]
    # the robot's experience: its collision-free driving and the furniture bumps, in order
    experience = np.flatnonzero(office.labels == 0)
    experience = np.sort(np.concatenate([experience, bump_at]))
    res = float(cfg.resolution)

    def scores(model) -> dict:
        return map_metrics(segment_map(grid, model, res).data, truth)

    occupancy = map_metrics(grid.trinary(), truth)
    params = TrainParams(input_size=n, epochs=scale.epochs, seed=scale.seed, bf16=bf16)
    retrained, maps = [], {}
    for k in counts:
        if k == 0:
            model = base
        else:
            data = train.add_examples(office.subset(bump_at[:k]), copies=copies)
            model, _, _ = common.trained(
                work,
                data,
                f"{train_key}+{name}:{args.world}:{len(office)}:"
                f"{common.key(bumps=bump_at[:k].tolist())}x{copies}",
                params,
                label=f"fig8_k{k}",
            )
        seg = segment_map(grid, model, res).data
        maps[k] = seg
        retrained.append({"bumps": k, **map_metrics(seg, truth)})
        print(f"retrained with {k} bumps: {retrained[-1]}", flush=True)

    starts = [("simulation-trained (as retrained)", base, res)]
    if not args.smoke:
        bundled, cfg_b = load_checkpoint(args.bundled or PAPER_MODEL)
        starts.append(("bundled model", bundled, float(cfg_b.resolution)))
    online = {}
    for label, model, mres in starts:
        curve = [{"bumps": 0, **scores(model)}] if 0 in counts else []
        current = model
        for i in range(1, max(counts) + 1):
            seen = as_experience(office, experience[experience <= bump_at[i - 1]], name)
            current = fine_tune(current, seen, grid, OnlineParams(resolution=mres))
            if i in counts:
                curve.append({"bumps": i, **scores(current)})
                print(f"online from {label}, {i} bumps: {curve[-1]}", flush=True)
        online[label] = curve

    rows = [{"method": "retrained", **r} for r in retrained]
    rows += [{"method": f"online from {k}", **r} for k, curve in online.items() for r in curve]
    rows.append({"method": "occupancy only", "bumps": None, **occupancy})
    doc = {
        "rows": rows,
        "world": f"{args.world[0]}:{args.world[1]}",
        "occupancy": occupancy,
        "retrained": retrained,
        "online": online,
        "copies": copies,
        "bump_indices": bump_at.tolist(),
        "office_examples": len(office),
        "scale": {**vars(scale), "input_size": n, "smoke": args.smoke},
        "train_examples": len(train),
    }
    lines = [
        f"# Fig. 8: the new office ({name}) learned from its own bumps",
        "",
        f"Network precision / recall at 0.5 and AP on {name}'s map against its ground truth. "
        f"Retrained: the first k of {bumps} bumps added {copies} times to the training set "
        f"({scale.describe()}), trained from scratch. Online: fine-tuned after every bump on "
        "the experience so far (OnlineParams defaults), from the same start or from the bundled "
        "model.",
        "",
        "| bumps | retrained P / R / AP | "
        + " | ".join(f"online, {k} P / R / AP" for k in online)
        + " |",
        "|---:|---|" + "---|" * len(online),
    ]

    def pra(m: dict) -> str:
        return f"{common.pct(m['precision'])} / {common.pct(m['recall'])} / {common.pct(m['ap'])}"

    for i, r in enumerate(retrained):
        cells = [pra(online[k][i]) if i < len(online[k]) else "–" for k in online]
        lines.append(f"| {r['bumps']} | {pra(r)} | " + " | ".join(cells) + " |")
    lines.append(f"| occupancy only | {pra(occupancy)} | " + " | ".join("" for _ in online) + " |")
    first, last = retrained[0], retrained[-1]
    lines += [
        "",
        f"Retrained, 0 -> {last['bumps']} bumps: AP {common.pct(first['ap'])} -> "
        f"{common.pct(last['ap'])}, recall {common.pct(first['recall'])} -> "
        f"{common.pct(last['recall'])} (paper: recall rises with every batch of bumps, "
        "precision stays below occupancy only).",
        "",
        "command: `python experiments/fig8.py" + (" --smoke" if args.smoke else "") + "`",
    ]
    results = Path(args.results)
    common.write_results(results, "fig8", doc, lines)
    _plot(retrained, online, occupancy, results / "fig8.png")
    _fig9(
        grid,
        truth,
        office.poses[bump_at],
        maps,
        [c for c in (0, 10, 40) if c in maps] or sorted(maps),
        results / "fig9.png",
    )
    print("\n".join(lines))
    return 0


def _plot(retrained, online, occupancy, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for ax, m in zip(axes, ("precision", "recall", "ap"), strict=True):
        ks = [r["bumps"] for r in retrained]
        ax.plot(ks, [100 * r[m] for r in retrained], "o-", label="retrained (paper)")
        for j, (label, curve) in enumerate(online.items()):
            ax.plot(
                [r["bumps"] for r in curve],
                [100 * r[m] for r in curve],
                "s--",
                c=f"C{j + 1}",
                label=f"online, {label}",
            )
        ax.axhline(100 * occupancy[m], ls=":", c="k", label="occupancy only")
        ax.set_xlabel("integrated collision examples")
        ax.set_ylabel({"ap": "AP"}.get(m, m) + " [%]")
        ax.set_xticks([r["bumps"] for r in retrained])
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _fig9(grid, truth, bump_poses, maps: dict, show: list[int], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from navstack.learning.metrics import COLLISION, IGNORE

    info = grid.info
    ext = (
        info.origin_x,
        info.origin_x + info.width * info.resolution,
        info.origin_y,
        info.origin_y + info.height * info.resolution,
    )
    fig, axes = plt.subplots(1, 2 + len(show), figsize=(3.6 * (2 + len(show)), 3.6))
    axes[0].imshow(grid.trinary(), cmap="gray_r", origin="lower", extent=ext, vmin=0, vmax=1)
    axes[0].plot(bump_poses[:, 0], bump_poses[:, 1], "r.", ms=5)
    axes[0].set_title(f"occupancy map, {len(bump_poses)} bumps")
    gt = np.where(truth == COLLISION, 1.0, np.where(truth == IGNORE, 0.5, 0.0))
    axes[1].imshow(gt, cmap="gray_r", origin="lower", extent=ext, vmin=0, vmax=1)
    axes[1].set_title("ground truth collision map")
    for ax, k in zip(axes[2:], show, strict=True):
        ax.imshow(maps[k], cmap="magma", origin="lower", extent=ext, vmin=0, vmax=1)
        ax.set_title(f"retrained with {k} bumps")
    for ax in axes:
        ax.set_xticks([])
        ax.set_yticks([])
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


if __name__ == "__main__":
    raise SystemExit(main())

"""The ``navstack`` command: worlds, scenario runs and the learning pipeline.

This is the one navstack module that may import ``sims``: it is the application shell that
puts the stack in the simulator. Bad input ends with one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from navstack.argtypes import bounded_float, orientations, positive_int, seed_int
from navstack.errors import NavstackError
from navstack.executor import add_executor_arguments

Handler = Callable[[argparse.Namespace], int]


def _cmd_world(args: argparse.Namespace) -> int:
    from navstack.mapio import save_map
    from sims.ground_truth import collision_labels, labels_to_grid
    from sims.mapping import explore_world
    from sims.render import missed_cells, render_world
    from sims.worlds import generate_world

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    world = generate_world(args.category, args.seed)
    world.save(out / "world.json")
    occupancy = explore_world(world, seed=args.seed, resolution=args.resolution)
    labels = collision_labels(world, occupancy.info)
    save_map(occupancy.classified(), out / "occupancy.yaml")
    save_map(labels_to_grid(labels, occupancy.info), out / "collision.yaml")
    render_world(world, occupancy, labels, out / "world.png")
    n_coll = int((labels == 1).sum())
    missed = int(missed_cells(labels, occupancy).sum())
    print(
        f"{world.name}: {world.width:.2f} x {world.height:.2f} m, {len(world.items)} items; "
        f"{missed}/{n_coll} collision cells ({100 * missed / max(n_coll, 1):.1f}%) "
        f"are free or unknown in the occupancy map"
    )
    print(f"wrote {out}/world.json, occupancy.yaml/.pgm, collision.yaml/.pgm, world.png")
    return 0


def _add_world(sub, full: bool = True) -> None:
    p = sub.add_parser(
        "world",
        help="generate a furnished room, its occupancy map and ground truth",
        description="Generate a procedural room, explore it with the 2D laser and write "
        "world.json, occupancy.yaml/.pgm, collision.yaml/.pgm and world.png.",
    )
    if not full:  # another command runs: its choices would import the simulator
        return
    from sims.worlds import CATEGORIES, NAMED_WORLDS

    p.add_argument("--category", default="office", choices=CATEGORIES + NAMED_WORLDS)
    p.add_argument("--seed", type=seed_int, default=0)
    p.add_argument(
        "--resolution",
        type=bounded_float(0.01, 1.0),
        default=0.05,
        help="map resolution [m/cell], 0.01 to 1",
    )
    p.add_argument("--out", default="out/world", help="output directory")
    p.set_defaults(handler=_cmd_world)


def _cmd_run(args: argparse.Namespace) -> int:
    import dataclasses

    from navstack.config import load_config
    from navstack.executor import executor_from_args
    from sims.scenario import format_table, load_scenario, run_scenario

    spec, base = load_scenario(args.scenario)
    if args.memory:
        memory = dataclasses.replace(spec.memory, load=str(Path(args.memory).resolve()))
        spec = dataclasses.replace(spec, memory=memory)
    config = load_config(args.config) if args.config else None
    out = Path(args.out) if args.out else Path("out") / spec.name
    result = run_scenario(
        spec,
        base=base,
        config=config,
        runs=args.runs,
        seed=args.seed,
        out=out,
        animate=args.animate,
        progress=not args.quiet,
        resume=args.resume,
        overwrite=args.overwrite,
        source=str(args.scenario),
        executor=executor_from_args(args),
    )
    print(format_table(result.records, result.summary))
    memory = ", memory.npz" if spec.memory.across_runs else ""
    pictures = "run_*.png and run_*.gif" if args.animate else "run_*.png"
    print(f"wrote {out}/runs.jsonl, summary.json, timings.json{memory} and {pictures}")
    return 0


def _add_run(sub) -> None:
    p = sub.add_parser(
        "run",
        help="run a navigation scenario in the simulator and count collisions",
        description="Drive the stack through a scenario in the pymunk simulator. Writes "
        "runs.jsonl and summary.json (simulated time and distance only, reproducible), "
        "timings.json (wall clock) and a PNG per run.",
    )
    p.add_argument("scenario", help="scenario YAML, e.g. scenarios/fig1_office.yaml")
    p.add_argument("--config", help="stack config YAML (default: the scenario's 'config')")
    p.add_argument("--runs", type=positive_int, help="number of runs (default: the scenario's)")
    p.add_argument("--seed", type=seed_int, help="scenario seed (default: the scenario's)")
    add_executor_arguments(
        p,
        workers=1,
        workers_help="runs at once when they share no memory (memory.across_runs: false); local: "
        "processes (default 1), ray: runs in flight (0 = as many as the cluster takes)",
        executor_help="where such runs go: a local process pool (default) or Ray (navstack[ray])",
    )
    p.add_argument("--out", help="output directory (default: out/<scenario name>)")
    p.add_argument(
        "--memory",
        help="start from the robot's memory saved by an earlier run (OUT/memory.npz)",
    )
    p.add_argument("--animate", action="store_true", help="also write a GIF per run")
    again = p.add_mutually_exclusive_group()
    again.add_argument(
        "--resume",
        action="store_true",
        help="continue the interrupted set of runs in --out (same files as an uninterrupted "
        "set; more --runs extend it)",
    )
    again.add_argument(
        "--overwrite",
        action="store_true",
        help="start afresh in an --out that holds earlier outputs (its experience.jsonl is "
        "kept aside as experience-K.jsonl)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(handler=_cmd_run)


def _cmd_tree(args: argparse.Namespace) -> int:
    from navstack.behavior import build_tree, render_tree

    print(render_tree(build_tree(None)))  # type: ignore[arg-type]
    return 0


def _add_tree(sub) -> None:
    p = sub.add_parser("tree", help="print the navigation behaviour tree")
    p.set_defaults(handler=_cmd_tree)


def _add_collect(sub, full: bool = True) -> None:
    p = sub.add_parser(
        "collect",
        help="collect bump examples by teleport-and-drive in a world split",
        description="Teleport the robot to random free poses and drive forward until it bumps: "
        "bumps are collision examples, every second of free driving gives free examples. "
        "Writes per-world occupancy maps and an example table.",
    )
    if not full:  # another command runs: its arguments would import the simulator
        return
    from sims.collect_cli import add_collect_arguments

    add_collect_arguments(p)


def _cmd_train(args: argparse.Namespace) -> int:
    import numpy as np

    from navstack.learning.dataset import load_dataset
    from navstack.learning.training import TrainParams, train_to_directory

    ds = load_dataset(args.data)
    if args.examples and args.examples < len(ds):
        idx = np.sort(np.random.default_rng(args.seed).permutation(len(ds))[: args.examples])
        ds = ds.subset(idx)
    val = load_dataset(args.val) if args.val else None
    params = TrainParams(
        input_size=args.patch,
        model_type=args.model,
        epochs=args.epochs,
        batch_size=args.batch_size,
        lr=args.lr,
        seed=args.seed,
        bf16=args.bf16,
        patience=args.patience,
    )
    out = train_to_directory(
        ds,
        args.out,
        params=params,
        val_set=val,
        progress=not args.quiet,
        calibrate=args.calibrate,
    )
    print(f"wrote {out}/config.yml, model.pkl, train_log.json, training_curves.png")
    return 0


def _add_train(sub) -> None:
    p = sub.add_parser(
        "train",
        help="train a collision network on a collected dataset",
        description="Train on bump examples with the paper's settings (weighted cross-entropy "
        "w=2, SGD lr 0.025 halved each epoch, 10 epochs, batch 32). With a --val dataset whose "
        "worlds have ground-truth maps (collected ones do), each epoch is also scored on those "
        "maps as the learned layer sees them, --patience stops on that score, and the network's "
        "output is calibrated on them and the calibration stored in config.yml.",
    )
    p.add_argument("data", help="dataset directory from `navstack collect`")
    p.add_argument("--patch", type=int, default=60, help="input size n (divisible by 4)")
    p.add_argument(
        "--model", default="dilated_fcn_lenet", help="dilated_fcn_lenet, lenet or fcn_lenet"
    )
    p.add_argument("--out", required=True, help="checkpoint directory to write")
    p.add_argument("--val", help="validation dataset (AP after each epoch)")
    p.add_argument("--epochs", type=positive_int, default=10)
    p.add_argument("--batch-size", type=positive_int, default=32)
    p.add_argument("--lr", type=bounded_float(1e-12, 1e3), default=0.025)
    p.add_argument(
        "--patience",
        type=int,
        default=0,
        help="stop after this many epochs without a better validation AP, keeping the best "
        "(0 = train every epoch, the paper's way)",
    )
    p.add_argument(
        "--calibrate",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="calibrate on the validation maps (default on when they have ground truth)",
    )
    p.add_argument("--examples", type=int, default=0, help="seeded subset size (0 = all)")
    p.add_argument("--seed", type=seed_int, default=0)
    p.add_argument(
        "--bf16",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="bf16 autocast on or off (default: whichever a quick probe finds faster here)",
    )
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(handler=_cmd_train)


def _cmd_segment(args: argparse.Namespace) -> int:
    import numpy as np

    from navstack.grid import OccupancyGrid
    from navstack.learning import BUNDLED_MODEL, segcache
    from navstack.mapio import load_map, save_map

    out = Path(args.out)
    if out.suffix not in (".yaml", ".yml"):
        out = out.with_suffix(".yaml")
    grid = load_map(args.map)
    outputs = [out, out.with_suffix(".png"), out.with_suffix(".npy")]
    if args.heatmap:
        outputs.append(out.with_suffix(".heatmap.png"))
    inputs = {Path(args.map).resolve(), Path(grid.meta["image"]).resolve()}
    for path in outputs:
        if path.resolve() in inputs:
            raise NavstackError(
                f"{args.map}: --out {args.out} would overwrite the input map ({path}); "
                "choose another --out"
            )
    checkpoint = args.model or BUNDLED_MODEL
    # a map segmented before is answered from the disk cache: no torch, no network
    key = (
        segcache.output_key(grid, checkpoint, orientations=args.orientations, raw=args.raw)
        if args.cache
        else None
    )
    scores = None if key is None else segcache.read_output(grid, key)
    if scores is None:
        from navstack.learning.scoring import score_map

        model, cfg = _segment_model(checkpoint, args.runtime, grid)
        scores = score_map(
            grid,
            model,
            cfg.resolution,
            calibration=cfg.calibration,
            orientations=args.orientations,
            raw=args.raw,
            disk=args.cache,
        )
        # the checkpoint's files may have changed while they loaded: keep only what they
        # still say
        if key is not None and key == segcache.output_key(
            grid, checkpoint, orientations=args.orientations, raw=args.raw
        ):
            segcache.write_output(grid, key, scores)
    out.parent.mkdir(parents=True, exist_ok=True)
    save_map(
        OccupancyGrid(info=grid.info, data=scores, occupied_thresh=1.0, free_thresh=0.0),
        out,
        mode="scale",
        image_format="png",
    )
    np.save(out.with_suffix(".npy"), scores)
    if args.heatmap:
        _heatmap(grid, scores, out.with_suffix(".heatmap.png"))
    known = ~np.isnan(scores)
    print(
        f"{args.map}: {int((scores[known] > 0.5).sum())} of {int(known.sum())} known cells "
        f"scored above 0.5; wrote {', '.join(str(p) for p in outputs)}"
    )
    return 0


def _segment_model(checkpoint, runtime: str, grid):
    """(network, config) for ``navstack segment``: a student checkpoint runs with numpy when
    ``runtime`` says so, or (``auto``) when torch is not loaded yet, numpy can read the
    checkpoint and a probe finds numpy done before torch would have started; anything else
    with torch."""
    import math

    from navstack.learning.checkpoint import load_checkpoint, read_checkpoint

    cfg, _ = read_checkpoint(checkpoint)  # a broken config fails here, without torch
    if runtime == "numpy" and cfg.model_type != "student":
        raise NavstackError(
            f"{checkpoint}: --runtime numpy runs a student network only; this checkpoint "
            f"holds a {cfg.model_type} (use --runtime torch or auto)"
        )
    if runtime == "numpy" or (
        runtime == "auto" and cfg.model_type == "student" and "torch" not in sys.modules
    ):
        from navstack.errors import CheckpointError
        from navstack.learning import numpy_student

        try:
            net, cfg = numpy_student.load(checkpoint)
        except CheckpointError:
            if runtime == "numpy":
                raise
            net = None  # a checkpoint only torch reads (bf16, an old format): torch runs it
        if net is not None:
            scale = grid.info.resolution / cfg.resolution  # the map as the network reads it
            rows, cols = (math.ceil(n * scale) for n in grid.info.shape)
            if runtime == "numpy" or numpy_student.faster_than_torch(net, rows, cols):
                return net, cfg
    return load_checkpoint(checkpoint)


def _heatmap(grid, probs, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from matplotlib.transforms import Affine2D

    info = grid.info
    w, h = info.size_m
    ox, oy = info.origin_x, info.origin_y
    ext = (ox, ox + w, oy, oy + h)
    # the map frame is rotated by the origin's yaw about the origin (ROS map semantics)
    corners = info.cell_to_world(
        np.array(
            [
                [-0.5, -0.5],
                [-0.5, info.width - 0.5],
                [info.height - 0.5, -0.5],
                [info.height - 0.5, info.width - 0.5],
            ]
        )
    )
    (x0, y0), (x1, y1) = corners.min(axis=0), corners.max(axis=0)
    bw, bh = x1 - x0, y1 - y0
    fig, ax = plt.subplots(figsize=(7, 7 * bh / max(bw, 1e-9) + 0.5))
    rotate = Affine2D().rotate_around(ox, oy, info.origin_yaw) + ax.transData
    ax.imshow(
        np.where(grid.occupied, 0.0, 1.0),
        cmap="gray",
        origin="lower",
        extent=ext,
        vmin=0,
        vmax=1,
        interpolation="nearest",
        transform=rotate,
    )
    im = ax.imshow(
        np.ma.masked_invalid(probs),
        cmap="magma_r",
        origin="lower",
        extent=ext,
        vmin=0,
        vmax=1,
        alpha=0.75,
        interpolation="nearest",
        transform=rotate,
    )
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    fig.colorbar(im, ax=ax, label="collision probability")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _add_segment(sub) -> None:
    p = sub.add_parser(
        "segment",
        help="segment a ROS map into collision probabilities with a collision network",
        description="Pad, run the network at K orientations, rotate back, take the per-cell "
        "max; unknown cells stay unknown. A map at another resolution than the model's is "
        "resampled to it and back. The score written is the one the learned layer uses: the "
        "network's probability, calibrated by the checkpoint, and 1 on the map's occupied "
        "cells (--raw: the network's own probability). Writes OUT.yaml/.png (scale mode), "
        "OUT.npy (float32, NaN = unknown, indexed like the map's grid) and, with --heatmap, "
        "OUT.heatmap.png. The network's segmentation and the written scores are cached "
        "beside the input map (.navstack-cache/, keyed by the map, the checkpoint's files, "
        "the settings and navstack's code): a map segmented before is answered without "
        "loading the network (--no-cache: not read or written).",
    )
    p.add_argument("map", help="ROS map yaml")
    p.add_argument("--model", help="checkpoint directory (default: the bundled model)")
    p.add_argument("--out", required=True, help="output yaml path")
    p.add_argument("--orientations", type=orientations, default=8, help="1 to 64 (default 8)")
    p.add_argument(
        "--raw", action="store_true", help="the network's probability, uncalibrated and unfused"
    )
    p.add_argument(
        "--heatmap", action="store_true", help="also draw OUT.heatmap.png (scores over the map)"
    )
    p.add_argument(
        "--cache",
        action=argparse.BooleanOptionalAction,
        default=True,
        help="reuse and keep the segmentation in .navstack-cache/ beside the map (default on)",
    )
    p.add_argument(
        "--runtime",
        choices=("auto", "torch", "numpy"),
        default="auto",
        help="run a student network with numpy (no torch to import) or torch; auto: numpy "
        "when a quick probe finds it done before torch would have started (default)",
    )
    p.set_defaults(handler=_cmd_segment)


def _cmd_evaluate(args: argparse.Namespace) -> int:
    import json

    from navstack.config import load_config
    from navstack.layers.learned import BUNDLED_MODEL
    from navstack.learning.checkpoint import load_checkpoint
    from sims.evaluation import evaluate_cases, evaluate_split, file_case, format_scores

    model = args.model or BUNDLED_MODEL
    _, cfg = load_checkpoint(model)  # a broken checkpoint fails here, in one line
    config = load_config(args.config) if args.config else None
    if args.map or args.truth:
        if not (args.map and args.truth):
            raise NavstackError("evaluate: give both --map and --truth (or neither, for --split)")
        case = file_case(args.map, args.truth, args.hidden)
        result = evaluate_cases(
            [case], model, config=config, label=case.name, progress=not args.quiet
        )
    else:
        result = evaluate_split(
            model,
            args.split,
            config=config,
            resolution=cfg.resolution,
            progress=not args.quiet,
        )
    print(format_scores(result))
    if args.out:
        from navstack.fileio import atomic_write

        atomic_write(Path(args.out), json.dumps(result, indent=1) + "\n")
        print(f"wrote {args.out}")
    return 0


def _add_evaluate(sub) -> None:
    p = sub.add_parser(
        "evaluate",
        help="how good a collision model is: Table I metrics, calibration, floor forbidden",
        description="Run the model as the learned costmap layer of --config (default: static, "
        "learned, inflation) on every world of --split (maps explored as `navstack world` "
        "does), or on one ROS --map with its --truth map (COLLISION occupied, FREE free, "
        "IGNORE unknown; --hidden: the collidable cells the laser cannot see). Prints, for "
        "occupancy only, the network's own probability and the learned layer's score: "
        "precision and recall at 0.5 and at the layer's threshold, AP, calibration error and "
        "recall of hidden cells; and the share of truly reachable floor each costmap forbids.",
    )
    p.add_argument("--model", help="checkpoint directory (default: the bundled model)")
    p.add_argument("--config", help="stack config whose learned layer settings to use")
    p.add_argument("--split", default="test", choices=["train", "val", "test", "new"])
    p.add_argument("--map", help="a ROS map yaml to evaluate on instead of a split")
    p.add_argument("--truth", help="its ground-truth collision map yaml")
    p.add_argument("--hidden", help="optional: a map yaml of the cells hidden from the laser")
    p.add_argument("--out", help="also write the metrics as JSON")
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(handler=_cmd_evaluate)


def _cmd_retrain(args: argparse.Namespace) -> int:
    import dataclasses

    from navstack.experience import read_examples
    from navstack.learning.dataset import load_dataset
    from navstack.learning.training import TrainParams, train_to_directory
    from navstack.mapio import load_map

    base = load_dataset(args.data)
    examples = [e for e in read_examples(args.experience) if args.all_labels or e.label == 1]
    maps = {}
    if args.map:
        grid = load_map(args.map)
        for name in {e.world for e in examples} or {"robot"}:
            maps[name or "robot"] = grid
        examples = [e if e.world else dataclasses.replace(e, world="robot") for e in examples]
    data = base.add_examples(examples, copies=args.copies, maps=maps)
    val = load_dataset(args.val) if args.val else None
    params = TrainParams(epochs=args.epochs, seed=args.seed, bf16=args.bf16)
    out = train_to_directory(
        data,
        args.out,
        params=params,
        val_set=val,
        progress=not args.quiet,
        extra={
            "retrained_with": str(args.experience),
            "new_examples": len(examples),
            "copies": args.copies,
        },
    )
    print(
        f"retrained from scratch on {len(base)} + {len(examples)} x {args.copies} examples; "
        f"wrote {out}"
    )
    return 0


def _add_retrain(sub) -> None:
    p = sub.add_parser(
        "retrain",
        help="retrain from scratch with the robot's own bumps added (the paper's way)",
        description="Add the collision examples of an experience store, each 100 times, to a "
        "dataset and retrain from scratch with the paper's settings (Sec. IV-E).",
    )
    p.add_argument("data", help="base dataset directory from `navstack collect`")
    p.add_argument("--experience", required=True, help="experience.jsonl of a robot's runs")
    p.add_argument("--map", help="the robot's map yaml (when the dataset has no map of its world)")
    p.add_argument("--out", required=True, help="checkpoint directory to write")
    p.add_argument("--copies", type=positive_int, default=100)
    p.add_argument(
        "--all-labels",
        action="store_true",
        help="also add the free examples recorded while driving",
    )
    p.add_argument("--val", help="validation dataset")
    p.add_argument("--epochs", type=positive_int, default=10)
    p.add_argument("--seed", type=seed_int, default=0)
    p.add_argument(
        "--bf16",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="bf16 autocast on or off (default: whichever a quick probe finds faster here)",
    )
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(handler=_cmd_retrain)


def _cmd_demo(args: argparse.Namespace) -> int:
    from sims.demo import run_demo

    run_demo(out=Path(args.out))
    return 0


def _add_demo(sub) -> None:
    p = sub.add_parser(
        "demo",
        help="the Fig. 1 office with and without the learned layer (bundled model)",
        description="Run scenarios/fig1_office.yaml with configs/baseline.yaml and "
        "configs/learned.yaml, print collisions per run and write fig1_demo.png.",
    )
    p.add_argument("--out", default="out/fig1_demo", help="output directory")
    p.set_defaults(handler=_cmd_demo)


_COMMANDS: list[Callable] = [
    _add_demo,
    _add_world,
    _add_run,
    _add_tree,
    _add_collect,
    _add_train,
    _add_segment,
    _add_evaluate,
    _add_retrain,
]


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line too (exit status 2)."""

    def error(self, message: str):  # type: ignore[override]
        print(f"{self.prog}: error: {message.splitlines()[0][:300]}", file=sys.stderr)
        raise SystemExit(2)


#: Commands whose arguments import the simulator: built whole only when they run (or for help).
_HEAVY = {"world": _add_world, "collect": _add_collect}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The ``navstack`` parser; given the ``command`` about to run, the other commands whose
    arguments import the simulator get their name and help only."""
    parser = _Parser(
        prog="navstack",
        description="2D navigation with a learned-collision costmap layer, and its simulator.",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for add in _COMMANDS:
        name = next((k for k, f in _HEAVY.items() if f is add), None)
        if name is None:
            add(sub)
        else:
            add(sub, full=command is None or command == name)
    return parser


def _command(argv: Sequence[str]) -> str | None:
    """The subcommand ``argv`` names (its first word), or None (options only: help)."""
    return next((a for a in argv if not a.startswith("-")), None)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``navstack`` console script."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(_command(argv))
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args) or 0)
    except NavstackError as e:
        print(f"navstack: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("navstack: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into `head` and the like
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
